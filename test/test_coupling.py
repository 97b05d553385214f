"""The deviation coupling acts: in each controller's reference, not against its observer.

The batch case (``tools.ablation``): bench_loaded at half travel, the left valve 30 % weaker
while lifting. Each side's ESO learns its own valve within ≈ 0.2 s, but the position lag
built meanwhile decays only with the tuned surface's slow pole (c1/c2 ≈ 0.15 s⁻¹), so
the cylinders drift apart by ≈ 0.6 mm. The shipped coupling current is mostly cancelled by
the ESOs (−10 %); in the references it halves the sync error at least (measured ≈ 3×).
"""
from __future__ import annotations

import numpy as np
import pytest

from segment_lift_ros.core import methods
from segment_lift_ros.core.stages import ControllerStage
from segment_lift_ros.core.synchronisation import ReferenceCoupling, SingleNeuronPID
from segment_lift_ros.tools.ablation import run_case


def _coupling(gain=5.0):
    neuron = SingleNeuronPID(gain=gain * 1e-3, learning=(0.01, 0.0, 0.0),
                             initial_weights=(1.0, 0.0, 0.0), output_limit=0.002)
    return ReferenceCoupling(neuron, period=0.01, offset_limit=0.002, release=1.0)


def test_the_lagging_side_speeds_up_the_leading_side_slows_and_the_mean_is_kept():
    left, right = _coupling(), _coupling()
    y = np.array([0.0999, 0.1001])                       # left lags by 0.2 mm
    e = 0.1 - y
    dl, rl = left.update(e[0], e[1])
    dr, rr = right.update(e[1], e[0])
    assert rl == pytest.approx(5e-3 * 0.2) and rl > 0 and rr == pytest.approx(-rl)
    assert dl == pytest.approx(-dr) and dl > 0


def test_at_rest_the_offset_returns_to_zero():
    c = _coupling()
    for _ in range(100):
        c.update(2e-4, 0.0)
    start = c.offset
    assert start > 1e-4
    for _ in range(500):                                 # 5 s at rest, τ = 1 s
        c.update(2e-4, 0.0, moving=False)
    assert 0 <= c.offset < 0.01 * start                  # e^-5 of it


def test_reference_mode_moves_the_coupling_out_of_the_synchroniser():
    params = {'method': 'proposed_dz', 'sync_mode': 'reference'}
    assert methods.build_mixer(params).coupling is None
    assert methods.build_reference_coupling(params, 'left') is not None
    assert methods.build_reference_coupling({'method': 'proposed_dz'}, 'left') is None
    assert methods.build_reference_coupling({**params, 'method': 'smc'}, 'left') is None


def test_without_both_sides_or_in_current_mode_the_stage_tracks_its_own_reference():
    pair = (np.array([0.0999, 0.1001]), np.array([0.1, 0.1]))
    ref = (0.1, 0.007, 0.0)
    plain, given = (ControllerStage({'method': 'proposed_dz'}, 'left') for _ in range(2))
    coupled, alone = (ControllerStage({'method': 'proposed_dz', 'sync_mode': 'reference'},
                                      'left') for _ in range(2))
    for _ in range(20):
        a = plain.step(0.0999, 0.007, ref)
        assert given.step(0.0999, 0.007, ref, pair=pair) == a     # current mode: pair unused
        assert alone.step(0.0999, 0.007, ref) == a                # reference mode, no pair
        b = coupled.step(0.0999, 0.007, ref, pair=pair)
    assert b > a                                                  # the lagging left pushes


def test_reference_coupling_cuts_the_sync_error_of_a_weaker_valve_the_current_one_does_not():
    sync = {v: run_case('weak_valve', v, seed=1)['summary']['sync_moving']
            for v in ('none', 'current', 'reference')}
    assert sync['none'] > 4e-4                                    # ≈ 0.6 mm apart
    assert sync['current'] > 0.8 * sync['none']                   # cancelled by the ESOs
    assert sync['reference'] < 0.5 * sync['none']                 # measured ≈ 1/3
