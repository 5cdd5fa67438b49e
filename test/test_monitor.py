"""The abstraction monitor, re-anchoring and recovery (issue 10, findings 3 and 4).

Finding 3: nothing compared the measured battery with the game's level of g' when a move
completed, and a robot outside every winning region stalled in silence.  Finding 4: the only
related message fired at INFO on almost every reading while driving.
"""
import copy

import numpy as np
import pytest

from rsr_ros.runtime.mission import MissionRuntime
from rsr_ros.runtime.monitor import (AbstractionMonitor, BREACH_TOLERANCE, COUNTERS,
                                     path_distance)

RATE = 4.0      # charge_per_second of the test config, %/s


# -- the monitor alone ---------------------------------------------------------------------
def test_battery_breach_beyond_the_tolerance_and_one_episode_per_kind():
    m = AbstractionMonitor()
    assert m.arrival(0.0, 's', 50.0, 50.0 - BREACH_TOLERANCE) is None
    b = m.arrival(1.0, 's', 50.0, 50.0 - BREACH_TOLERANCE - 0.01)
    assert b.kind == 'battery' and b.new_episode and '49.49 %' in b.reason
    assert not m.arrival(2.0, 's', 40.0, 30.0).new_episode      # same episode: counted only
    assert m.status()[0] == 'WARN'
    assert m.arrival(3.0, 's', 30.0, 31.0) is None and m.status()[0] == 'OK'
    assert m.arrival(4.0, 's', 30.0, 20.0).new_episode           # a new episode
    assert m.counts['breaches'] == m.counts['battery_breaches'] == 3
    assert m.arrival(5.0, 's', 30.0, None) is None               # nothing measured
    assert set(COUNTERS) <= set(m.counts)


def test_progress_and_path_breaches_once_per_move():
    m = AbstractionMonitor(factor=2.0, slack=1.0, path_tolerance=0.5)
    m.begin_move(10.0, [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]], expected=5.0)
    assert m.progress(20.0, (4.4, 1.0), 's') == []               # in time, on the path
    (late,) = m.progress(21.5, None, 's')
    assert late.kind == 'progress' and '11.5 s' in late.reason
    (off,) = m.progress(22.0, (2.0, 1.0), 's')
    assert off.kind == 'path' and '1.00 m' in off.reason
    assert m.progress(30.0, (2.0, 2.0), 's') == []               # once per move
    assert path_distance((2.0, 1.0), [[0, 0], [4, 0], [4, 3]]) == pytest.approx(1.0)
    assert path_distance((1.0, 1.0), [[1, 2]]) == pytest.approx(1.0)


# -- the runtime ---------------------------------------------------------------------------
def first_goal(rt):
    """(goal node, the game's level there, the recovery's minimum level there)."""
    rt.on_belief(rt.bundle.P[0], stamp=0.0)
    rt.on_battery(100.0, now=0.0)
    kind, node = rt.need
    assert kind == 'arrival'
    ahead = copy.deepcopy(rt)
    ahead.on_pose(*ahead.fp.positions[node], now=1.0)
    name = rt.fp.node_names[node]
    return node, int(ahead.states.level[ahead.g]), rt.bundle['recovery']['min_level'][name]


def drive_to(rt, node, reading, t0=1.0, n=20):
    """Drive toward ``node`` with full readings (what the rest of the move takes is
    covered: no breach mid-move), then arrive there reading ``reading``."""
    start = np.asarray(rt.pose if rt.pose else rt.fp.positions[rt.domain.dock], float)
    end = rt.fp.positions[node]
    ups = []
    for k, w in enumerate(np.linspace(0.0, 0.9, n)):
        t = t0 + 0.1 * k
        ups.append(rt.on_battery(100.0, now=t))
        ups.append(rt.on_pose(*(start + w * (end - start)), now=t))
    ups.append(rt.on_battery(reading, now=t0 + 0.1 * n))
    ups.append(rt.on_pose(*end, now=t0 + 0.1 * n))
    return ups


def test_a_breach_at_arrival_reanchors_and_switches_once_without_reading_noise(loaded):
    rt = MissionRuntime(*loaded, belief_timeout=0.0)
    node, game, low = first_goal(rt)
    reading = (game + low) // 2
    assert low + 1 < reading < game - 1
    ups = drive_to(rt, node, float(reading))
    assert all(u.rejected is None for u in ups)
    assert all(u.notice is None for u in ups), 'a notice per reading (finding 4)'
    assert all(u.warning is None for u in ups[:-1])
    kinds = [d.kind for d in ups[-1].decisions]
    assert 'reanchor' in kinds and 'alarm' not in kinds
    d = ups[-1].decisions[kinds.index('reanchor')]
    assert 'battery breach' in d.reason and 'recovery switch' in d.reason
    assert rt.states.level[d.g_next] == reading and rt.states.node[d.g_next] == node
    assert rt.switcher.tables.winning[d.active, d.g_next]
    assert 'battery breach' in ups[-1].warning
    c = rt.counts
    assert (c['breaches'], c['battery_breaches'], c['reanchors'], c['recovery_switches'],
            c['alarms']) == (1, 1, 1, 1, 0)
    assert [s for s in rt.diagnostics() if s[0] == 'abstraction'][0][1] == 'WARN'


def test_outside_every_winning_region_the_alarm_runs_the_recovery_strategy(loaded):
    """Away from the dock the re-anchored state is in no W_j here (as below a battery
    reserve, where the recovery game still has levels the mission game has not)."""
    rt = MissionRuntime(*loaded, belief_timeout=0.0)
    winners = rt._anchoring.winners
    rt._anchoring.winners = lambda s: winners(s) if rt.states.node[s] == rt.domain.dock else []
    node, game, low = first_goal(rt)
    reading = low + 1
    ups = drive_to(rt, node, float(reading))
    kinds = [d.kind for d in ups[-1].decisions]
    assert 'alarm' in kinds and 'SAFETY ALARM' in ups[-1].warning
    assert rt.recovering is not None and rt.goal.name == 'dock'
    assert [s for s in rt.diagnostics() if s[0] == 'safety'][0][1] == 'ERROR'
    t, dock = 10.0, rt.fp.positions[rt.domain.dock]
    rt.on_battery(float(reading - low), now=t)
    got = list(rt.on_pose(*dock, now=t).decisions)
    assert got and all(d.kind == 'recovery' for d in got)
    assert rt.recovering == rt.domain.dock
    level = float(reading - low)
    while rt.recovering is not None and t < 200.0:              # the dock charges 4 %/s
        t, level = t + 0.5, min(100.0, level + RATE * 0.5)
        got += rt.on_battery(level, now=t).decisions
    assert rt.recovering is None and rt.alarm is None
    assert got[-1].kind == 'reanchor' and 'recovery complete' in got[-1].reason
    assert rt.switcher.tables.winning[rt.active, rt.g]
    c = rt.counts
    assert (c['alarms'], c['recoveries']) == (1, 1)
    assert [s for s in rt.diagnostics() if s[0] == 'safety'][0][1] == 'OK'


def test_below_the_recovery_attractor_the_alarm_says_so(loaded):
    rt = MissionRuntime(*loaded, belief_timeout=0.0)
    node, game, low = first_goal(rt)
    ups = drive_to(rt, node, float(low - 5))
    assert 'SAFETY ALARM' in ups[-1].warning
    assert 'no safe way to the dock' in rt.waiting
    assert [s for s in rt.diagnostics() if s[0] == 'safety'][0][1] == 'ERROR'
    # best effort: the robot still heads for the dock (the reserve may carry it), and the
    # recovery re-anchors on the first waypoint of the way it reaches
    assert rt.goal.name == 'dock'
    way = rt.fp.path(node, rt.domain.dock)
    rt.on_battery(float(low - 6), now=5.0)
    got = rt.on_pose(*rt.fp.positions[way[1]], now=5.0).decisions
    assert got and got[-1].kind == 'recovery' and 'best effort' in got[-1].reason
    assert rt.recovering in way[1:3]


def test_a_move_that_does_not_arrive_is_flagged_once(loaded):
    rt = MissionRuntime(*loaded, belief_timeout=0.0)
    rt.on_belief(rt.bundle.P[0], stamp=0.0)
    rt.on_battery(100.0, now=0.0)
    dock = rt.fp.positions[rt.domain.dock]
    rt.on_pose(*dock, now=0.5)
    late = [rt.tick(float(t)).warning for t in range(1, 400)]
    assert len([w for w in late if w and 'progress breach' in w]) == 1
    assert rt.counts['progress_breaches'] == 1
    off = rt.on_pose(dock[0], dock[1] + 2.5, now=401.0)         # inside a room, off the path
    assert 'path breach' in off.warning and rt.counts['path_breaches'] == 1


def test_path_points_are_the_paths_waypoints_as_floats_kept_per_pair(loaded):
    """One polyline per waypoint pair for every pose's check (projection, horizon, monitor):
    the positions of fp.path as plain floats, the same object each time."""
    fp = MissionRuntime(*loaded, belief_timeout=0.0).fp
    pts = fp.path_points(0, len(fp.node_names) - 1)
    assert pts == tuple((float(x), float(y))
                        for x, y in fp.positions[fp.path(0, len(fp.node_names) - 1)])
    assert all(type(v) is float for xy in pts for v in xy) and len(pts) >= 2
    assert fp.path_points(0, len(fp.node_names) - 1) is pts
