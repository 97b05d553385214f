"""The identifier stage's live settings and status content (what the node publishes)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from segment_lift_ros.core.stages.identifier import (LIVE_KEYS, PUBLISH_PARAMETERS, live_settings,
                                                    side_status, stage_from_parameters)

PUBLISH = {p.name: p.default for p in PUBLISH_PARAMETERS}


def test_an_unknown_method_is_refused_with_the_choices():
    with pytest.raises(ValueError, match="method must be one of .*got 'lms'"):
        stage_from_parameters({'method': 'lms'}, {})


def test_live_settings_give_dead_zones_and_rules_and_refuse_non_finite_values():
    live = {k: 0.0 for k in LIVE_KEYS}
    dead_zones, rules = live_settings(dict(live, dead_zone_left=0.03, dead_zone_retract_left=-1.0),
                                      dict(PUBLISH, min_samples=7))
    assert dead_zones['dead_zone_left'] == 0.03
    assert 'dead_zone_retract_left' not in dead_zones      # negative: the extend width
    assert rules.min_samples == 7
    with pytest.raises(ValueError, match='dead zones and flow gains must be finite'):
        live_settings(dict(live, dead_zone_right=math.nan), PUBLISH)
    with pytest.raises(ValueError, match='publishing parameters must be finite'):
        live_settings(live, dict(PUBLISH, min_fit=math.inf))


def test_side_status_of_an_rls_side_before_enough_samples_warns_with_the_reason():
    stage = stage_from_parameters({'method': 'rls'}, {'min_samples': 50})
    for k in range(30):
        stage.measurement(k * 10_000_000, np.array([0.001 * k, 0.001 * k]))
        stage.command(k * 10_000_000, np.full(2, 0.01 * (-1) ** (k // 3)))
    verdict = stage.check()[0]
    level, message, values = side_status(stage, verdict, {'learnt': 3}, 'gap: x')
    assert (level, message) == (1, verdict.reason)
    assert 'of 50 samples learnt' in message
    assert values['method'] == 'rls' and values['valid'] == 'false'
    assert values['learnt'] == '3' and values['last_problem'] == 'gap: x'
    assert set(values) >= {'innovation_rms', 'sigma2', 'trace_p', 'excitation', 'fit', 'a1', 'd'}
    assert list(values)[:4] == ['method', 'valid', 'reason', 'published']


def test_side_status_of_a_motion_side_reports_the_gain_figures():
    stage = stage_from_parameters({}, {})
    level, message, values = side_status(stage, stage.check()[1], {}, '')
    assert level == 1 and values['method'] == 'motion'
    assert set(values) >= {'samples', 'steady', 'dead_zone_samples', 'direction',
                           'velocity_gain', 'basis', 'delay', 'order'}
