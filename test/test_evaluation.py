"""core.evaluation: the worst-case rule and the divergence check that tune, compare and sweep
share (no ROS, no simulation)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from segment_lift_ros.core import evaluation as E
from segment_lift_ros.tools import compare, sweep, tune

NAN = math.nan


def result(peak=(0.004, 0.003), sync=0.002, e_ss=(0.001, 0.0015), settling=(1.0, 2.0),
           final=(0.0002, 0.0003), motions=1, t_len=10.0) -> dict:
    """An analysis result (SI units) as analyze_run / batch_metrics return it."""
    summary = {'peak_error': list(peak), 'sync_max': sync, 'sync_rms': sync,
               'steady_state_error': list(e_ss), 'settling_time': list(settling),
               'final_error': list(final), 'motions': motions, 'unsettled': 0}
    return {'summary': summary,
            'motions': [{'t_start': 0.0, 't_end': t_len}] * motions}


def test_the_lift_manager_fault_limits_are_the_divergence_limits():
    assert E.DIVERGED_ERROR == pytest.approx(0.030)   # tracking_fault_limit, m
    assert E.DIVERGED_SYNC == pytest.approx(0.010)    # sync_fault_limit, m
    assert not E.diverged([0.029, 0.001], 0.0099)
    assert E.diverged([0.001, 0.031], 0.001)
    assert E.diverged([0.001, 0.001], 0.011)


@pytest.mark.parametrize('peak', [(NAN, 0.001), (0.001, NAN), (NAN, NAN), (None, 0.001),
                                  (math.inf, 0.001)])
def test_a_peak_that_is_not_a_finite_number_counts_as_diverged(peak):
    """A NaN peak means the displacement blew up (or there is no figure): diverged, even
    when the other cylinder's peak and the sync are small."""
    assert E.diverged(peak, 0.001)
    assert E.worst_case(result(peak=peak))['diverged']


@pytest.mark.parametrize('sync', [NAN, None, math.inf])
def test_a_sync_that_is_not_a_finite_number_counts_as_diverged(sync):
    assert E.diverged([0.001, 0.001], sync)
    assert E.worst_case(result(sync=sync))['diverged']


def test_diverged_takes_arrays_and_scalars():
    assert not E.diverged(np.array([0.001, 0.002]), np.float64(0.001))
    assert E.diverged(np.array([0.001, np.nan]), 0.001)
    assert E.diverged(NAN, 0.001) and E.diverged([], 0.001)
    assert not E.diverged(np.float32(0.001), 0.001)


def test_tune_compare_and_sweep_agree_that_a_nan_peak_diverged():
    run = result(peak=(NAN, 0.002))
    _, parts = tune.cost(run)
    assert parts['diverged']
    assert compare._row(run)['diverged']
    assert sweep._draw_metrics(run)['diverged']
    fine = result()
    assert not tune.cost(fine)[1]['diverged'] and not compare._row(fine)['diverged']
    assert not sweep._draw_metrics(fine)['diverged']


def test_unsettled_and_holdless_cylinders_count_their_peak_error():
    w = E.worst_case(result(peak=(0.004, 0.003), e_ss=(NAN, 0.001), settling=(NAN, 2.0),
                            final=(0.0002, NAN), t_len=12.5))
    assert w['unsettled'] and not w['diverged'] and w['motions'] == 1
    assert w['e_ss'] == [0.004, 0.001]             # unsettled left: its peak
    assert w['settling'] == [12.5, 2.0]            # unsettled left: the motion's length
    assert w['final'] == [0.0002, 0.003]           # no final on the right: its peak


def test_a_run_without_motions_has_infinite_figures_and_diverged():
    w = E.worst_case(result(peak=(NAN, NAN), sync=NAN, motions=0))
    assert w['diverged'] and w['unsettled'] and w['motions'] == 0
    assert w['peak'] == [math.inf, math.inf] and w['sync'] == math.inf
