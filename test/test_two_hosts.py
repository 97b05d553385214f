"""The suite split over two hosts: the loop on the control cabinet, the orchestrator,
recorder and identifier on the operator station, DDS over one link between them.

Two network namespaces joined by a veth pair stand in for the two computers
(``tools.two_hosts``; needs root for ``ip netns``). The station lifts a segment; then, during
a second lift, the link is pulled for 8 s: the cabinet must finish the move and hold on its
own (never beyond the goal), the station's bag must show the gap and its link watch must
mark it, and after the link is back the station must see the lift again.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from segment_lift_ros.tools import two_hosts

pytestmark = [pytest.mark.ros, pytest.mark.slow]

GOALS = (0.05, 0.10)          # m: first lift, then the lift the link fails in
DOWN_AFTER = 1.5              # s after the second move command
DOWN_FOR = 8.0                # s: longer than the rest of the move (50 mm at 7 mm/s)
UP = [sys.executable, '-m', 'segment_lift_ros.tools.cli', 'up', '--mode', 'realtime']
# bench_loaded's segment (3.3 t, uneven); the lift manager's output liveness measures stamp
# distance, so a stall of this shared machine (a missed plant period) would fault the lift:
# this test is about the link, so the liveness gets 0.2 s instead of 0.03 s.
SCENARIO = '''name: two_hosts
description: bench_loaded's segment, lifted from the station
duration: 120.0
params:
  plant: {hydraulics: {segment_mass: 3300.0, com_offset: 0.15}}
  lift_manager: {default_speed: 0.007, output_timeout_periods: 20}
script:
  - {at: 120.0, action: end}
'''


def _events(log: Path) -> list[dict]:
    text = log.read_text(errors='replace') if log.exists() else ''
    return [json.loads(line[6:]) for line in text.splitlines() if line.startswith('EVENT ')]


def _wait_event(log: Path, proc, predicate, timeout: float) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for event in _events(log):
            if predicate(event):
                return event
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    raise AssertionError(f'event not seen within {timeout} s:\n'
                         + log.read_text(errors='replace')[-3000:])


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_station_lifts_over_the_link_and_the_cabinet_holds_safely_while_it_is_down(tmp_path):
    reason = two_hosts.unavailable()
    if reason:
        pytest.skip(f'two hosts need network namespaces (ip netns as root): {reason}')
    from conftest import fresh_domain_id

    from segment_lift_ros.bagio import read_topic_messages
    from segment_lift_ros.tools.analyze import analyze_bags

    cabinet_bag, station_bag = tmp_path / 'cabinet_bag', tmp_path / 'station_bag'
    logs = {name: tmp_path / f'{name}.log' for name in ('cabinet', 'station', 'client')}
    scenario = tmp_path / 'two_hosts.yaml'
    scenario.write_text(SCENARIO)
    up = UP + ['--scenario', str(scenario)]
    with two_hosts.TwoHosts(fresh_domain_id()) as net:
        cabinet = net.spawn('cabinet', up + ['--host', 'cabinet', '--composed',
                                             '--bag', str(cabinet_bag)], logs['cabinet'])
        station = net.spawn('station', up + ['--host', 'station', '--identifier',
                                             '--bag', str(station_bag)], logs['station'])
        two_hosts.wait_for_line(logs['cabinet'], 'suite up', 60.0, cabinet)
        two_hosts.wait_for_line(logs['station'], 'suite up', 60.0, station)
        client = net.spawn('station', [sys.executable, '-m', 'segment_lift_ros.tools.cli',
                                       'bench', 'probe', '--goals', ','.join(map(str, GOALS)),
                                       '--settle', '30', '--duration', str(DOWN_AFTER + DOWN_FOR
                                                                          + 6.0),
                                       '--json', str(tmp_path / 'client.json')],
                           logs['client'])
        arrived = _wait_event(logs['client'], client,
                              lambda e: e['event'] in ('in_position', 'not_in_position')
                              and e.get('index') == 0, 60.0)
        assert arrived['event'] == 'in_position', arrived
        move = _wait_event(logs['client'], client,
                           lambda e: e['event'] == 'move' and e['index'] == 1, 10.0)
        time.sleep(max(0.0, move['wall_ns'] * 1e-9 + DOWN_AFTER - time.time()))
        down_ns = time.time_ns()
        net.set_link(False)
        time.sleep(DOWN_FOR)
        up_ns = time.time_ns()
        net.set_link(True)
        client.wait(60.0)
        for proc in (station, cabinet):
            assert net.stop(proc) == 0, logs['cabinet' if proc is cabinet else 'station'] \
                .read_text()[-3000:]
    result = json.loads((tmp_path / 'client.json').read_text())
    assert 'error' not in result, result

    # -- the station's lift meets the control targets over the link ------------------------
    motion = analyze_bags([str(station_bag)])[0]['motions'][0]
    assert motion['r_end'] == pytest.approx([GOALS[0]] * 2, abs=1e-6)
    assert max(motion['steady_state_error']) < 1e-3
    assert motion['sync_max'] < 1e-3

    # -- link down: the cabinet completes the move and holds, never beyond the goal -------
    cab = read_topic_messages(cabinet_bag, ['plant/true_displacement', 'status',
                                            'valve_command'])
    truth = [(_stamp(m), np.array(m.position)) for _, m in cab.records['plant/true_displacement']]
    stamps = np.array([s for s, _ in truth])
    y = np.array([p for _, p in truth])
    offline = (stamps >= down_ns) & (stamps <= up_ns)
    assert offline.sum() > 0.9 * DOWN_FOR * 100               # the cabinet ran at 100 Hz alone
    assert y[stamps >= move['wall_ns']].max() <= GOALS[1] + 1e-3
    holding = (stamps >= up_ns - 1e9) & (stamps <= up_ns)
    assert np.abs(y[holding] - GOALS[1]).max() < 1e-3         # arrived and held, offline
    valve = np.array(sorted(_stamp(m) for _, m in cab.records['valve_command']))
    during = valve[(valve >= down_ns) & (valve <= up_ns)]
    assert np.diff(during).max() < 0.1e9                      # never the plant's timeout
    states = [kv.value for _, m in cab.records['status'] for s in m.status
              for kv in s.values if kv.key == 'state' and down_ns <= _stamp(m) <= up_ns]
    assert states and set(states) <= {'MOVING', 'HOLDING'}, states

    # -- the station's bag shows the gap, its link watch marks it, then both resume -------
    sta = read_topic_messages(station_bag, ['plant/displacement', 'link_status'])
    seen = np.array(sorted(_stamp(m) for _, m in sta.records['plant/displacement']))
    gap = np.diff(seen)
    worst = int(np.argmax(gap))
    assert gap[worst] > 0.6 * DOWN_FOR * 1e9
    assert down_ns - 1e9 <= seen[worst] <= down_ns + 1e9
    assert seen[-1] > up_ns + 1e9                            # recording resumed after the gap
    links = [{kv.key: kv.value for kv in m.status[0].values}
             for _, m in sta.records['link_status']]
    marked = [v for v in links if v['link'] == 'down']
    assert marked, links
    back = [v for v in links if v['link'] == 'up' and int(v['gaps']) >= 1]
    assert back and float(back[0]['last_gap_s']) > 0.6 * DOWN_FOR, links

    # -- the orchestrator's side: state seen again, the lift in position ------------------
    assert any(g['gap_s'] > 0.6 * DOWN_FOR for g in result['state_gaps']), result['state_gaps']
    assert result['in_position'] and result['in_position'][-1]['value'] is True
    hop = result['hop_plant_to_probe']
    print(f'cross-host hop plant -> station: median {hop["median_ms"]:.2f} ms, p99 '
          f'{hop["p99_ms"]:.2f} ms; e_ss {max(motion["steady_state_error"]) * 1e3:.3f} mm, '
          f'sync {motion["sync_max"] * 1e3:.3f} mm; station gap {gap[worst] * 1e-9:.2f} s')
