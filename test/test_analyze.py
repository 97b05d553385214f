"""``segment-lift analyze`` on synthetic bags with known errors (rosbags Writer, no ROS)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from segment_lift_ros import bagio, names
from segment_lift_ros.bagio import BagDataError
from segment_lift_ros.tools import analyze

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
JOINTS = list(names.JOINT_NAMES)
# rod right, cap left, cap right, rod left: the reader must match pressures by joint name
SHUFFLED_PRESSURE_JOINTS = [names.PRESSURE_JOINTS[i] for i in (3, 0, 2, 1)]
T0_NS = 1_000 * 1_000_000_000        # first stamp: 1000 s of sim time
DT_NS = 100_000_000                  # 0.1 s
N = 45
V = 0.01                             # m/s
PNG = b'\x89PNG\r\n\x1a\n'
EXACT = 1e-9


def profile(scale: float = 1.0):
    """Reference and errors like test_metrics.ramp_case, errors scaled by ``scale``.

    k 0-2: disabled reference; 3-4: enabled hold at 0 (pre-roll); 5-24 ramp; 25-44 hold.
    """
    k = np.arange(N)
    r1 = np.where(k < 5, 0.0, np.where(k < 25, V * (k - 5) * 0.1, V * 2.0))
    r = np.column_stack([r1, r1])
    r_dot = np.zeros((N, 2))
    r_dot[5:25] = V
    e = np.zeros((N, 2))
    e[5:10, 0], e[10:25, 0], e[25, 0] = 0.010, 0.0015, 0.0018
    e[26:39, 0], e[39, 0], e[40:45, 0] = 0.0005, 0.0008, 0.0002
    e[5:15, 1], e[15:45, 1], e[20, 1] = -0.004, -0.001, 0.0019
    return r, r_dot, e * scale


def stamp(k: int, offset_ns: int = 0):
    ns = T0_NS + k * DT_NS + offset_ns
    return T['builtin_interfaces/msg/Time'](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def header(k: int, offset_ns: int = 0):
    return T['std_msgs/msg/Header'](stamp=stamp(k, offset_ns), frame_id='')


def joint_state(k, names, position=(), velocity=(), effort=()):
    arr = lambda v: np.ascontiguousarray(v, dtype=np.float64)  # noqa: E731
    return T['sensor_msgs/msg/JointState'](header=header(k), name=list(names),
                                           position=arr(position), velocity=arr(velocity),
                                           effort=arr(effort))


def reference(k, pos=None, vel=None, offset_ns=0, joints=JOINTS):
    points = []
    if pos is not None:
        points = [T['trajectory_msgs/msg/JointTrajectoryPoint'](
            positions=np.asarray(pos, float), velocities=np.asarray(vel, float),
            accelerations=np.zeros(2), effort=np.zeros(0),
            time_from_start=T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))]
    return T['trajectory_msgs/msg/JointTrajectory'](header=header(k, offset_ns),
                                                    joint_names=list(joints), points=points)


def write_bag(path: Path, *, scale: float = 1.0, method: str | None = 'proposed',
              optional: bool = True, namespace: str = '/lift', ref_offset_ns: int = 0,
              malformed: bool = False) -> Path:
    """A rosbag2/MCAP bag with the known profile.

    true_displacement = r - e (joint order reversed in the message, to test name matching);
    raw displacement = true + 0.2 mm on both cylinders. Optional topics: valve_command
    (left saturated at +rated k 5-9, latency 2 ms, one 10 ms), pressures (shuffled names).
    ``ref_offset_ns`` shifts the reference stamps (a timer-stamped real-time reference);
    ``malformed`` adds a displacement with unknown joint names and a one-joint reference.
    """
    r, r_dot, e = profile(scale)
    y = r - e
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        w.set_custom_data('scenario', 'ramp_test')
        if method:
            w.set_custom_data('method', method)
        conn = {}
        topics = [(names.REFERENCE, 'trajectory_msgs/msg/JointTrajectory'),
                  (names.PLANT_DISPLACEMENT, 'sensor_msgs/msg/JointState')]
        if optional:
            topics += [(names.PLANT_TRUE_DISPLACEMENT, 'sensor_msgs/msg/JointState'),
                       (names.PLANT_PRESSURES, 'sensor_msgs/msg/JointState'),
                       (names.VALVE_COMMAND, 'sensor_msgs/msg/JointState')]
        for name, msgtype in topics:
            conn[name] = w.add_connection(names.topic_name(namespace, name), msgtype,
                                          typestore=TS)

        def put(name, k, msg, delay_ns=0):
            if name in conn:
                data = TS.serialize_cdr(msg, msg.__msgtype__)
                w.write(conn[name], T0_NS + k * DT_NS + delay_ns, data)

        for k in range(N):
            put(names.PLANT_DISPLACEMENT, k, joint_state(k, JOINTS, y[k] + 0.0002,
                                                         effort=[1e4, 2e4]))
            put(names.PLANT_TRUE_DISPLACEMENT, k,
                joint_state(k, JOINTS[::-1], y[k, ::-1], velocity=r_dot[k, ::-1]))
            put(names.PLANT_PRESSURES, k, joint_state(k, SHUFFLED_PRESSURE_JOINTS,
                                                      [4e6, 1e7, 3e6, 2e6]))
            put(names.REFERENCE, k, reference(k, offset_ns=ref_offset_ns) if k < 3 else
                reference(k, r[k], r_dot[k], offset_ns=ref_offset_ns), delay_ns=500_000)
            if malformed and k == 20:
                put(names.PLANT_DISPLACEMENT, k, joint_state(k, ['a', 'b'], [1.0, 1.0]), 1)
                put(names.REFERENCE, k, reference(k, [1.0], [0.0], joints=JOINTS[:1]),
                    600_000)
            u = [0.04 if 5 <= k < 10 else 0.01, -0.02]
            put(names.VALVE_COMMAND, k, joint_state(k, JOINTS, effort=u),
                delay_ns=10_000_000 if k == 30 else 2_000_000)
    return path


@pytest.fixture
def bag(tmp_path):
    return write_bag(tmp_path / 'run_a')


def test_load_run_joins_topics_by_stamp_and_joint_name(bag):
    run = bagio.load_run(bag)
    r, r_dot, e = profile()
    assert run.namespace == '/lift' and run.signal == 'true' and run.join == 'exact'
    assert run.label == 'ramp_test / proposed'
    assert len(run) == N and run.t0_ns == T0_NS
    np.testing.assert_allclose(run.t, np.arange(N) * 0.1, atol=EXACT)
    assert not run.enabled[:3].any() and run.enabled[3:].all()
    assert np.isnan(run.r[:3]).all()
    np.testing.assert_allclose(run.y, r - e, atol=EXACT)       # reversed joints re-ordered
    np.testing.assert_allclose(run.v_true[3:], r_dot[3:], atol=EXACT)
    np.testing.assert_allclose(run.y_raw - run.y, 0.0002, atol=EXACT)
    np.testing.assert_allclose(run.force, np.tile([1e4, 2e4], (N, 1)))
    np.testing.assert_allclose(run.p_cap, np.tile([1e7, 3e6], (N, 1)))
    np.testing.assert_allclose(run.p_rod, np.tile([2e6, 4e6], (N, 1)))
    assert run.y_filtered is None and run.warnings == {}
    assert set(run.series) == {names.REFERENCE, names.PLANT_DISPLACEMENT, names.VALVE_COMMAND,
                               names.PLANT_TRUE_DISPLACEMENT, names.PLANT_PRESSURES}
    np.testing.assert_allclose(run.series[names.VALVE_COMMAND].effort[:, 1], -0.02)


def test_the_namespace_is_that_of_the_single_displacement_or_reference_topic():
    from segment_lift_ros.bagio.messages import detect_namespace
    lift = names.topic_name('/lift', names.PLANT_DISPLACEMENT)
    crane = names.topic_name('/crane', names.PLANT_DISPLACEMENT)
    assert detect_namespace([lift, names.CLOCK]) == '/lift'
    assert detect_namespace([names.topic_name('/crane', names.REFERENCE)]) == '/crane'
    assert detect_namespace([names.topic_name('/', names.REFERENCE)]) == ''
    with pytest.raises(BagDataError, match='several namespaces'):
        detect_namespace([lift, crane])
    with pytest.raises(BagDataError, match='no '):
        detect_namespace([lift], anchors=(names.FILTERED_DISPLACEMENT,))


def test_analyze_bags_returns_the_known_metrics(bag):
    (res,) = analyze.analyze_bags([bag])
    assert res['signal'] == 'true' and len(res['motions']) == 1
    mo = res['motions'][0]
    assert mo['t_start'] == pytest.approx(0.5, abs=EXACT)
    assert mo['t_stop'] == pytest.approx(2.5, abs=EXACT)
    np.testing.assert_allclose(mo['settling_time'], [0.5, 1.0], atol=EXACT)
    np.testing.assert_allclose(mo['steady_state_error'], [0.0018, 0.0019], atol=EXACT)
    np.testing.assert_allclose(mo['peak_error'], [0.010, 0.004], atol=EXACT)
    np.testing.assert_allclose(mo['final_error'], [(0.0008 + 5 * 0.0002) / 6, 0.001],
                               atol=EXACT)
    assert mo['sync_max'] == pytest.approx(0.014, abs=EXACT)
    segments = [(-0.014, 5), (-0.0055, 5), (-0.0025, 9), (0.0004, 1), (-0.0028, 1),
                (-0.0015, 13), (-0.0018, 1), (-0.0012, 5)]
    rms = math.sqrt(sum(v * v * c for v, c in segments) / 40)
    assert mo['sync_rms'] == pytest.approx(rms, abs=EXACT)
    assert mo['sync_rel_max'] == pytest.approx(0.014, abs=EXACT)
    # valve: left at +rated on k 5-9 -> 0.5 s (run and motion), right never
    np.testing.assert_allclose(res['valve_saturation_time'], [0.5, 0.0], atol=EXACT)
    np.testing.assert_allclose(mo['valve_saturation_time'], [0.5, 0.0], atol=EXACT)
    lat = res['command_latency']
    assert lat['median'] == pytest.approx(0.002, abs=EXACT)
    assert lat['max'] == pytest.approx(0.010, abs=EXACT) and lat['count'] == N
    assert res['summary']['unsettled'] == 0


def test_signal_option_selects_the_raw_displacement(bag):
    (res,) = analyze.analyze_bags([bag], signal='raw')
    mo = res['motions'][0]
    # raw = true + 0.2 mm, so e_raw = e - 0.2 mm; final window left: e = 0.8, 0.2 x5 mm
    np.testing.assert_allclose(mo['final_error'], [0.0006 / 6, 0.0012], atol=EXACT)
    np.testing.assert_allclose(mo['peak_error'], [0.0098, 0.0042], atol=EXACT)
    assert mo['sync_max'] == pytest.approx(0.014, abs=EXACT)   # common offset cancels
    with pytest.raises(BagDataError, match='filtered'):
        analyze.analyze_bags([bag], signal='filtered')


def test_missing_optional_topics_still_analyse(tmp_path):
    path = write_bag(tmp_path / 'bare', optional=False, method=None, namespace='/crane')
    (res,) = analyze.analyze_bags([path], plots_dir=tmp_path / 'plots')
    assert res['namespace'] == '/crane' and res['signal'] == 'raw'
    assert res['label'] == 'ramp_test'
    mo = res['motions'][0]
    np.testing.assert_allclose(mo['final_error'], [0.0006 / 6, 0.0012], atol=EXACT)
    assert all(math.isnan(v) for v in res['valve_saturation_time'])
    assert res['command_latency']['count'] == 0
    kinds = sorted(Path(p).stem.split('_')[-1] for p in res['plots'])
    assert kinds == ['displacement', 'error', 'sync']       # no valve, no pressure figure


def test_malformed_messages_are_skipped_and_counted(tmp_path):
    path = write_bag(tmp_path / 'bad_msgs', optional=False, malformed=True)
    (res,) = analyze.analyze_bags([path])
    assert sorted(res['warnings'].values()) == [1, 1]
    assert any('joint names' in w for w in res['warnings'])
    np.testing.assert_allclose(res['motions'][0]['final_error'], [0.0006 / 6, 0.0012],
                               atol=EXACT)


def test_timer_stamped_reference_is_joined_to_the_previous_measurement(tmp_path):
    path = write_bag(tmp_path / 'rt', ref_offset_ns=-1_000_000)   # stamped 1 ms earlier
    (res,) = analyze.analyze_bags([path])
    assert res['join'] == 'previous'
    np.testing.assert_allclose(res['motions'][0]['steady_state_error'], [0.0018, 0.0019],
                               atol=EXACT)
    with pytest.raises(BagDataError, match='matches a reference'):
        analyze.analyze_bags([path], join='exact')


def test_cli_prints_table_and_writes_json_and_plots(bag, tmp_path, capsys):
    out_json, plots_dir = tmp_path / 'out' / 'm.json', tmp_path / 'plots'
    rc = analyze.main([str(bag), '--json', str(out_json), '--plots', str(plots_dir),
                       '--label', 'A'])
    out = capsys.readouterr().out
    assert rc == 0
    assert 'e_ss L mm' in out and 'sync max mm' in out
    row = next(line for line in out.splitlines() if line.startswith('A '))
    cells = row.split()
    assert cells[3:5] == ['1.800', '1.900'] and cells[5] == '14.000'
    assert cells[7:9] == ['0.50', '1.00'] and cells[9:11] == ['0.300', '1.000']
    doc = json.loads(out_json.read_text())
    assert doc['metrics_version'] == analyze.M.METRICS_VERSION
    assert 'steady_state_error' in doc['definitions']
    run = doc['runs'][0]
    assert run['label'] == 'A'
    assert run['motions'][0]['steady_state_error'] == pytest.approx([0.0018, 0.0019], abs=EXACT)
    assert run['motions'][0]['t_stop'] == pytest.approx(2.5)
    pngs = sorted(plots_dir.glob('*.png'))
    assert [p.name for p in pngs] == ['A_displacement.png', 'A_error.png', 'A_pressure.png',
                                      'A_sync.png', 'A_valve.png']
    for p in pngs:
        assert p.read_bytes()[:8] == PNG and p.stat().st_size > 5_000


def test_several_bags_give_overlay_figures(tmp_path):
    a = write_bag(tmp_path / 'a', method='proposed')
    b = write_bag(tmp_path / 'b', method='pid', scale=2.0)
    res = analyze.analyze_bags([a, b], plots_dir=tmp_path / 'plots')
    assert [r['label'] for r in res] == ['ramp_test / proposed', 'ramp_test / pid']
    assert res[1]['motions'][0]['sync_max'] == pytest.approx(0.028, abs=EXACT)
    overlay = res[0]['overlay_plots']
    assert sorted(Path(p).name for p in overlay) == ['overlay_sync.png', 'overlay_tracking.png']
    for p in overlay:
        data = Path(p).read_bytes()
        assert data[:8] == PNG and len(data) > 5_000


def test_bad_input_is_refused_and_writes_nothing(tmp_path, bag, capsys):
    empty = tmp_path / 'not_a_bag'
    empty.mkdir()
    out_json = tmp_path / 'm.json'
    assert analyze.main([str(bag), str(empty), '--json', str(out_json)]) == 1
    assert 'no metadata.yaml' in capsys.readouterr().err and not out_json.exists()
    with pytest.raises(BagDataError, match='labels'):
        analyze.analyze_bags([bag], labels=['a', 'b'])
    with pytest.raises(BagDataError, match='band'):
        analyze.analyze_bags([bag], band=-1.0)
