"""Room goals, not waypoint chasing (issue 11, item 1): the runtime steps on arrival at the
decision point, whatever route the navigator takes and whichever waypoint is nearest.

A Nav2-like navigator drives room → door → straight across the corridor → door → room and
stops within its goal tolerance; the old runtime waited for every intermediate waypoint
(and for it to be the nearest one) and deadlocked.
"""
import numpy as np
import pytest

from rsr_ros.runtime.mission import ARRIVAL_TOLERANCE, MissionRuntime, NAV2_XY_GOAL_TOLERANCE
from rsr_ros.runtime.records import WAIT_SLACK

#: Metres between two poses the straight-line navigator reports.
SAMPLE_M = 0.1
#: Rounds each mission must complete.
ROUNDS = 4


def runtime(loaded, **kw) -> MissionRuntime:
    bundle, domain = loaded
    rt = MissionRuntime(bundle, domain, belief_timeout=0.0, **kw)
    rt.on_belief(bundle.P[1], stamp=0.0)
    return rt


def door(fp, region):
    return fp.positions[fp.node_names.index(f'{region}_door')]


def route(fp, start, goal):
    """Nav2-like corners: out through the door of the room we are in, straight to the
    goal room's door, into the room; sampled every SAMPLE_M metres."""
    corners = [np.asarray(start, dtype=float)]
    here, there = fp.region_of(tuple(start)), fp.region_of(tuple(goal))
    if here not in (None, 'corridor') and here != there:
        corners.append(door(fp, here))
    if there not in (None, 'corridor') and here != there:
        corners.append(door(fp, there))
    corners.append(np.asarray(goal, dtype=float))
    points = []
    for a, b in zip(corners, corners[1:]):
        n = max(1, int(np.ceil(np.hypot(*(b - a)) / SAMPLE_M)))
        points += [a + (b - a) * k / n for k in range(1, n + 1)]
    return points


class Navigator:
    """Drives straight lines to each published goal and stops ``short`` metres before it
    (on the line from the previous position); answers observations and charging."""

    def __init__(self, rt, humans, short=0.0):
        self.rt, self.humans, self.short = rt, list(humans), short
        self.t, self.pos = 0.0, rt.fp.positions[rt.domain.dock].astype(float)
        self.poses, self.decisions = [], []

    def feed(self, kind, *args):
        self.t += 0.5
        update = self.rt.feed(kind, self.t, *args)
        self.decisions += update.decisions
        return update

    def rounds(self) -> int:
        return sum(d.g_next == self.rt.domain.round_start for d in self.decisions)

    def run(self, rounds, limit=2000):
        self.feed('battery', 100.0)
        for _ in range(limit):
            if self.rounds() >= rounds:
                return
            w = self.rt.wait
            if w.kind == 'arrival':
                goal = np.array([self.rt.goal.x, self.rt.goal.y])
                path = route(self.rt.fp, self.pos, goal)
                d = np.hypot(*(goal - path[-2])) if len(path) > 1 else 1.0
                stop = goal + (path[-2] - goal) * (self.short / d) if self.short else goal
                for p in path[:-1] + [stop]:
                    if np.hypot(*(p - goal)) < self.short:
                        p = stop
                    self.pos = p
                    self.poses.append(p)
                    assert self.feed('pose', *map(float, p)).rejected is None
                    if p is stop:
                        break
            elif w.kind == 'observation':
                self.feed('observation', w.target, w.target == self.humans[0])
                if w.target == self.humans[0]:
                    self.humans.append(self.humans.pop(0))
            elif w.kind == 'battery':
                self.feed('battery', float(w.target) * self.rt.domain.battery.resolution)
            else:
                raise AssertionError(f'stuck: {w.text}')
        raise AssertionError(f'{self.rounds()} of {rounds} rounds; waiting for '
                             f'{self.rt.wait.text}')


def test_straight_line_navigator_completes_the_mission(loaded):
    rt = runtime(loaded)
    nav = Navigator(rt, ['R4', 'R8', 'R1', 'R8'])
    nav.run(ROUNDS)
    fp = rt.fp
    corridor = fp.positions[fp.node_names.index('R4_corridor')]
    miss = min(np.hypot(*(p - corridor)) for p in nav.poses)
    assert miss > 0.3     # the route misses R4_corridor (the old runtime needed ≤ 0.25 m) ...
    visited = {d.goal.room for d in nav.decisions}
    assert {'R4', 'R8', 'dock'} <= visited  # ... yet every trip there completed
    assert rt.steps == len([d for d in nav.decisions if d.kind == 'step'])


@pytest.mark.parametrize('short', [0.24, NAV2_XY_GOAL_TOLERANCE])
def test_stopping_within_nav2_goal_tolerance_arrives(loaded, short):
    """0.24 m short of the dock R7_corridor is the nearest waypoint: still at the dock."""
    rt = runtime(loaded)
    nav = Navigator(rt, ['R8', 'R4'], short=short)
    nav.run(2)
    dock = rt.fp.positions[rt.domain.dock]
    assert short < ARRIVAL_TOLERANCE
    assert any(abs(np.hypot(*(p - dock)) - short) < 1e-6 for p in nav.poses)


def test_one_arrival_steps_through_every_intermediate_state(loaded):
    rt = runtime(loaded)
    rt.on_battery(100.0, now=0.0)
    goal = rt.goal
    assert rt.wait.kind == 'arrival' and rt.wait.target == goal.name
    update = rt.on_pose(goal.x, goal.y, now=30.0)
    moves = [d for d in update.decisions if d.kind == 'step']
    assert len(moves) > 2                   # dock → corridor → … → look pose in one burst
    assert rt.states.node[moves[-1].g_next] == goal.node
    assert all(d.input_name == 'none' for d in moves)
    assert rt.wait.kind == 'observation'


def test_waits_are_recorded_and_overdue_after_the_game_time(loaded):
    rt = runtime(loaded)
    rt.on_battery(100.0, now=0.0)
    w = rt.wait
    assert w.expected > 0 and w.since == 0.0 and not w.overdue(w.limit())
    assert w.overdue(w.limit() + 0.1)
    rt.tick(w.limit() + 1.0)
    status = rt.status()
    assert status['overdue'] and status['waiting'] == f'arrival at {rt.goal.name}'
    update = rt.on_pose(rt.goal.x, rt.goal.y, now=w.limit() + 2.0)
    last = update.decisions[-1]
    assert last.wait.kind == 'observation' and last.wait.since == last.time
    record = last.as_dict()
    assert record['wait']['kind'] == 'observation' and record['wait']['expected'] == 0.0
    assert not rt.wait.overdue(last.time + WAIT_SLACK - 0.1)
