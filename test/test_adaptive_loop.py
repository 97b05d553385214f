"""Online identification in the loop: the controllers switch to identified models and the
loaded lift still meets the paper's requirement (issue: identification)."""
from __future__ import annotations

import numpy as np
import pytest

from segment_lift_ros.core.smc import NominalModel, adapt_velocity_gain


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
    from segment_lift_ros.tools.scenario import load_scenario, node_params

    # The plant paces itself on the identifier too (identification/progress): without it a
    # fast lockstep loop left the identifier seconds of sim time behind (its first model at
    # 31-36 s, the controllers switching at 35-46 s or, in 2 of 7 runs, never by the end at 46
    # s). Paced, but reading with LOOP_QOS's depth 10, it still lost samples in a backlog
    # (first model 26.2-31.2 s); with its deeper reader history: 26.19 s in 4 of 4 runs.
    bag = tmp_path / 'adaptive'
    suite, orchestrator = run(RunConfig(scenario=load_scenario('adaptive_loaded'),
                                        single_process=True, bag_dir=bag, seed=2))
    plant = node_params(suite.params, 'plant')
    assert plant['extra_pace_topics'] == ['identification/progress']
    assert not orchestrator.refusals
    switched, models = {'left': [], 'right': []}, {'left': 0, 'right': 0}
    switched_at: dict[str, float] = {}          # sim time (s) of each side's first switch
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, log_time, raw in reader.messages():
            if connection.topic == '/rosout':
                log = reader.deserialize(raw, connection.msgtype)
                for side in switched:
                    if log.name == f'lift.smc_{side}' and 'switched to identified' in log.msg:
                        switched[side].append(float(log.msg.split('velocity gain ')[1].split()[0]))
                        switched_at.setdefault(side, log_time * 1e-9)
            for side in models:
                if connection.topic == f'/lift/{side}/model':
                    models[side] += 1
    for side in ('left', 'right'):
        assert models[side] > 0, f'the identifier never published a {side} model'
        assert switched[side], f'smc_{side} never switched to an identified model'
        assert switched_at[side] < 30.0, f'smc_{side} switched only at {switched_at[side]} s'
        # identified K_v (effective current) within 30 % of the physical one: Q/A/(1-dz)
        assert switched[side][-1] == pytest.approx(8.8, rel=0.3)
    motion = analyze_bags([str(bag)])[0]['motions'][-1]
    assert max(motion['steady_state_error']) < 4e-3
    assert motion['sync_max'] < 2e-3
    assert np.isfinite(motion['settling_time']).all()
