"""Online identification in the loop: the controllers switch to identified models and the
loaded lift still meets the paper's requirement (issue: identification)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from segment_lift_ros.core.smc import NominalModel, adapt_velocity_gain

HOLD_EXTRA = 20.0      # s: the loop test's scenario ends this much later (a longer last hold)


def test_gain_adaptation_keeps_the_nominal_poles_and_takes_the_identified_gain():
    nominal = NominalModel.valve_cylinder(8.8, 60.0, 0.8)
    identified = NominalModel.valve_cylinder(7.0, 15.0, 0.1)
    adapted = adapt_velocity_gain(nominal, identified)
    assert (adapted.aa0, adapted.aa1, adapted.aa2) == (nominal.aa0, nominal.aa1, nominal.aa2)
    assert adapted.bb0 / adapted.aa1 == pytest.approx(7.0)


@pytest.mark.slow
@pytest.mark.ros
def test_adaptive_controllers_switch_to_identified_models_and_meet_the_bounds(ros_env, tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from segment_lift_ros.tools.analyze import analyze_bags
    from segment_lift_ros.tools.launcher import RunConfig, run
    from segment_lift_ros.tools.scenario import load_scenario

    # The identifier is not in the lockstep loop: beside a fast loop it lags it by seconds
    # of sim time: its first model reached the bag at 33-36 s, after the excitation (1-20 s), so the
    # controllers' guard accepted one only at 39-46 s; in 2 of 7 clean-clone runs one side
    # had none by the scenario's end at 46 s. The hold after the move lasts 20 s more.
    scenario = load_scenario('adaptive_loaded')
    scenario = dataclasses.replace(
        scenario, duration=scenario.duration + HOLD_EXTRA,
        script=[dict(step, at=step['at'] + HOLD_EXTRA) if step['action'] == 'end' else step
                for step in scenario.script])
    bag = tmp_path / 'adaptive'
    suite, orchestrator = run(RunConfig(scenario=scenario, single_process=True, bag_dir=bag,
                                        seed=2))
    assert not orchestrator.refusals
    switched, models = {'left': [], 'right': []}, {'left': 0, 'right': 0}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, _, raw in reader.messages():
            if connection.topic == '/rosout':
                log = reader.deserialize(raw, connection.msgtype)
                for side in switched:
                    if log.name == f'lift.smc_{side}' and 'switched to identified' in log.msg:
                        switched[side].append(float(log.msg.split('velocity gain ')[1].split()[0]))
            for side in models:
                if connection.topic == f'/lift/{side}/model':
                    models[side] += 1
    for side in ('left', 'right'):
        assert models[side] > 0, f'the identifier never published a {side} model'
        assert switched[side], f'smc_{side} never switched to an identified model'
        # identified K_v (effective current) within 30 % of the physical one: Q/A/(1-dz)
        assert switched[side][-1] == pytest.approx(8.8, rel=0.3)
    motion = analyze_bags([str(bag)])[0]['motions'][-1]
    assert max(motion['steady_state_error']) < 4e-3
    assert motion['sync_max'] < 2e-3
    assert np.isfinite(motion['settling_time']).all()
