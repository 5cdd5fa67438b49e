"""The mission runtime: game path from robot inputs, θ/τ switching, bad inputs, timeouts.

The test config and bundle (the ``files`` fixture) come from conftest.py.
"""
import math

import numpy as np
import pytest

from rsr_ros.bundle import format as bundles
from rsr_ros.core import polytopes
from rsr_ros.core.game import play
from rsr_ros.errors import BundleError
from rsr_ros.runtime.mission import HERE, MissionRuntime, NONE, NOT_HERE

#: How far (m) from a waypoint the scripted robot reports its pose.
NEAR = 0.05


def make(loaded, **kw) -> MissionRuntime:
    """A runtime on the test bundle; beliefs never expire unless ``belief_timeout`` is given
    (the scripted clock advances 1 s per input)."""
    bundle, domain = loaded
    kw.setdefault('belief_timeout', 0.0)
    return MissionRuntime(bundle, domain, **kw)


class Driver:
    """A scripted robot: answers whatever the runtime waits for; logs every input."""

    def __init__(self, rt: MissionRuntime, human: str, t: float = 0.0):
        self.rt, self.human, self.t = rt, human, t
        self.events = []
        self.decisions = []

    def send(self, kind, *args):
        self.t += 1.0
        self.events.append((kind, self.t, *args))
        update = self.rt.feed(kind, self.t, *args)
        assert update.rejected is None, update.rejected
        self.decisions += update.decisions
        return update

    def answer(self):
        """One input that satisfies the runtime's current need (real battery ≥ game's)."""
        kind, arg = self.rt.need
        if kind == 'arrival':
            x, y = self.rt.fp.positions[arg]
            return self.send('pose', float(x) + NEAR, float(y))
        if kind == 'observation':
            return self.send('observation', arg, arg == self.human)
        if kind == 'battery':
            return self.charge(float(arg) * self.rt.domain.battery.resolution)
        raise AssertionError(f'runtime stuck: {self.rt.waiting}')

    def charge(self, percent: float):
        """Charge to ``percent`` as a real dock does: the rise takes its time at
        charge_per_second, and two consistent docked readings certify it."""
        last = self.rt.gate.last
        rise = 0.0 if last is None else max(0.0, percent - last.raw)
        self.t += rise / self.rt.domain.battery.charge_per_second
        self.send('battery', percent)
        return self.send('battery', percent)

    def run(self, steps: int):
        while len(self.decisions) < steps:
            self.answer()
        return self.decisions[:steps]


def expected_path(rt, strategy_index, human, steps, start=None):
    domain = rt.domain
    env = domain.env_inputs(rt.labels.index(human))
    return list(play(domain.game, rt.strategies[strategy_index],
                     domain.round_start if start is None else start,
                     lambda s, t: int(env[s]), steps))


def transitions(decisions):
    return [(d.g, d.e, d.a, d.g_next) for d in decisions if d.kind == 'step']


def test_no_belief_plays_strategy_one_and_says_so(loaded):
    rt = make(loaded)
    assert rt.active == 0 and 'no belief yet' in rt.start.reason
    drv = Driver(rt, 'R8')
    drv.send('battery', 100.0)
    got = drv.run(60)
    assert transitions(got) == expected_path(rt, 0, 'R8', 60)
    assert all(d.active == 0 and not d.switched and d.p is None for d in got)
    assert all('no belief' in d.reason for d in got)


def test_first_belief_before_moving_restarts_tau(loaded, files):
    rt = make(loaded)
    rt.on_battery(100.0, now=0.0)
    p2 = loaded[0].P[1]
    update = rt.on_belief(p2, stamp=0.5)
    assert update.notice.startswith('first belief')
    (start,) = update.decisions
    assert start.kind == 'start' and start.active == 1 and start.switched
    assert rt.goal.name == 'R4_look'
    got = Driver(rt, 'R1', t=1.0).run(40)
    assert transitions(got) == expected_path(rt, 1, 'R1', 40)


def test_goal_is_the_next_event_waypoint(loaded):
    rt = make(loaded)
    rt.on_belief(loaded[0].P[0], stamp=0.0)
    assert (rt.goal.name, rt.goal.room) == ('R1_look', 'R1')
    assert rt.next_waypoint.node in rt.fp.neighbours(rt.domain.dock)
    drv = Driver(rt, 'R4')
    drv.send('battery', 100.0)
    got = drv.run(80)
    path = transitions(got)
    charge, stay = (rt.game.output_names.index(a) for a in ('charge', 'stay'))
    for k, d in enumerate(got[:-20]):
        # the first later step that is a reveal (stay) or charging, from g' on
        event = next(s for s, e, a, _ in path[k + 1:] if a in (charge, stay))
        assert d.goal.node == rt.states.node[event], (k, d.state_next, d.goal)
        assert d.goal.x == rt.fp.positions[d.goal.node][0]
    assert {d.goal.room for d in got} >= {'R1', 'R8', 'dock'}


def test_waits_for_arrival_observation_and_battery(loaded):
    rt = make(loaded, arrival_tolerance=0.2)
    per_level = rt.domain.battery.resolution        # percent per battery level
    rt.on_belief(loaded[0].P[0], stamp=0.0)
    rt.on_battery(100.0)
    kind, node = rt.need
    assert kind == 'arrival'
    x, y = rt.fp.positions[node]
    assert rt.on_pose(x - 0.3, y).decisions == ()          # beyond the tolerance
    assert rt.on_pose(*rt.fp.positions[rt.domain.dock]).decisions == ()
    trip = rt.on_pose(x - 0.15, y).decisions        # every move up to the goal at once
    assert rt.states.node[trip[-1].g_next] == node and {d.e for d in trip} == {NONE}
    drv = Driver(rt, 'R4')
    while rt.need[0] != 'observation':
        drv.answer()
    assert rt.need == ('observation', 'R1')
    assert rt.on_observation('R8', False).decisions == ()   # other room: kept for later
    (reveal,) = rt.on_observation('R1', False).decisions
    stay = rt.game.output_names.index('stay')
    assert (reveal.e, reveal.a) == (NOT_HERE, stay) and reveal.output_name == 'stay'
    assert rt.on_battery(rt.states.level[rt.g] * per_level).decisions == ()
    while rt.need[0] != 'battery':
        drv.answer()
    level = rt.need[1]
    t = drv.t + 10.0
    assert rt.on_battery((level - 1) * per_level, now=t).decisions == ()
    assert rt.on_battery((level - 1) * per_level, now=t + 1).decisions == ()
    assert rt.on_battery(level * per_level, now=t + 2).decisions == ()   # one alone
    assert len(rt.on_battery(level * per_level, now=t + 3).decisions) >= 1


def test_switch_only_after_every_goal_was_visited(loaded):
    """The paper's literal θ (reset V also when τ keeps ρ_i)."""
    bundle, domain = loaded
    rt = make(loaded, reset_on_stay=True)
    rt.on_belief(bundle.P[0], stamp=0.0)
    assert rt.active == 0
    drv = Driver(rt, 'R4')
    drv.send('battery', 100.0)
    drv.run(3)
    drv.send('belief', list(bundle.P[2]))           # S_3 now, mid-round: no switch yet
    found = domain.found
    seen_found, switched = False, []
    while len(drv.decisions) < 150:
        n = len(drv.decisions)
        drv.answer()
        for d in drv.decisions[n:]:
            if d.switched:
                assert seen_found, f'switched before a goal state was visited: {d.reason}'
                assert rt.switcher.tables.winning[d.active, d.g_next]
                switched.append(d)
            seen_found |= bool(found[d.g])
    assert switched and switched[0].active == 2 and 'switch to ρ3' in switched[0].reason
    first = drv.decisions.index(switched[0])
    assert all(d.active == 0 for d in drv.decisions[:first])
    assert any('no switch before all are visited' in d.reason
               for d in drv.decisions[3:first])
    # after the switch the new strategy runs from its initial memory at g'
    s = switched[0]
    rest = transitions(drv.decisions[first + 1:first + 30])
    assert rest == expected_path(rt, 2, 'R4', len(rest), start=s.g_next)


@pytest.mark.parametrize('p, labels, words', [
    ([math.nan, 0.5, 0.5], None, 'NaN'),
    ([-0.1, 0.6, 0.5], None, 'negative'),
    ([0.5, 0.5], None, 'entries'),
    ([0.2, 0.2, 0.2], None, 'sums to'),
    ([0.2, 0.3, 0.5], ['R1', 'R2', 'R8'], 'labels'),
    ('garbage', None, 'not a vector'),
    ([[0.2, 0.8]], None, 'must be a non-empty vector'),
    ([[0.2, 0.3, 0.5]], ['R1', 'R4', 'R8'], 'flat vector'),
    (None, None, ''),
])
def test_invalid_belief_is_rejected_and_the_last_valid_kept(loaded, p, labels, words):
    rt = make(loaded)
    good = [0.6, 0.3, 0.1]
    rt.on_belief(good, stamp=0.0)
    update = rt.on_belief(p, stamp=1.0, labels=labels)
    assert update.rejected and words in update.rejected and update.decisions == ()
    np.testing.assert_allclose(rt.p, good)


def test_belief_labels_in_another_order_are_reordered(loaded):
    rt = make(loaded)
    assert rt.on_belief([0.7, 0.2, 0.1], labels=['R8', 'R4', 'R1']).rejected is None
    np.testing.assert_allclose(rt.p, [0.1, 0.2, 0.7])
    assert rt.on_belief({'R4': 0.5, 'R1': 0.25, 'R8': 0.25}).rejected is None
    np.testing.assert_allclose(rt.p, [0.25, 0.5, 0.25])


def test_bad_robot_inputs_are_rejected_never_raised(loaded):
    rt = make(loaded)
    assert 'outside the floor plan' in rt.on_pose(-5.0, 2.0).rejected
    assert 'not finite' in rt.on_pose(math.nan, 2.0).rejected
    assert 'not a pair' in rt.on_pose('x', None).rejected
    assert rt.pose is None
    assert 'unknown room' in rt.on_observation('R9', True).rejected
    assert 'unknown room' in rt.on_observation(None, True).rejected
    assert 'not in 0..100' in rt.on_battery(math.nan).rejected
    assert 'not in 0..100' in rt.on_battery(150.0).rejected
    assert 'not a number' in rt.on_battery('full').rejected
    assert 'unknown input kind' in rt.feed('teleport', 0.0).rejected
    assert rt.steps == 0 and rt.battery is None


def test_observation_of_a_searched_room_is_ignored(loaded):
    rt = make(loaded)
    rt.on_belief(loaded[0].P[0], stamp=0.0)
    drv = Driver(rt, 'R4')
    drv.send('battery', 100.0)
    while not rt.state['searched']:
        drv.answer()
    assert 'already searched' in rt.on_observation('R1', True).rejected
    while rt.state['phase'] == 'SEARCH':
        drv.answer()
    assert 'not searching' in rt.on_observation('R4', True).rejected


def test_belief_timeout_treats_p_as_absent(loaded):
    bundle, _ = loaded
    rt = make(loaded, belief_timeout=5.0)
    rt.on_belief(bundle.P[0], stamp=0.0)
    assert rt.bounds() is not None
    assert rt.tick(4.0).notice is None and rt.current_p() is not None
    notice = rt.tick(5.5).notice
    assert 'treated as absent' in notice and rt.current_p() is None
    assert rt.tick(6.0).notice is None                   # said once
    assert rt.bounds() is None
    rt.on_battery(100.0, now=6.0)
    kind, node = rt.need
    trip = rt.on_pose(*rt.fp.positions[node], now=7.0).decisions
    assert trip and all(d.p is None and 'no belief' in d.reason for d in trip)
    assert 'belief back' in rt.on_belief(bundle.P[0], stamp=8.0).notice
    assert rt.current_p() is not None
    rt_never = make(loaded, belief_timeout=0.0)
    rt_never.on_belief(bundle.P[0], stamp=0.0)
    rt_never.tick(1e6)
    assert rt_never.current_p() is not None


def test_theorem1_bounds_for_the_active_strategy(loaded):
    bundle, _ = loaded
    for i, p in enumerate(bundle.P):
        rt = make(loaded)
        rt.on_belief(p, stamp=0.0)
        assert rt.active == i
        lo, up = rt.bounds()
        assert (lo, up) == polytopes.bounds(bundle.C, i, p, bundle['epsilon'])
        assert lo <= rt.domain.optimum(p) + 1e-6 <= up + 2e-6
    rt = make(loaded)
    rt.on_belief(bundle.P[0], stamp=0.0)
    rt.on_belief(bundle.P[2], stamp=1.0)    # no step yet: ρ1 stays, but p ∈ S_3 only
    assert rt.active == 0 and list(rt.switcher.chooser.members(bundle.P[2])) == [0, 0, 1]
    assert rt.bounds() is None


def test_replay_is_deterministic(loaded):
    rt = make(loaded)
    drv = Driver(rt, 'R8')
    drv.send('belief', [0.2, 0.6, 0.2])
    drv.send('battery', 100.0)
    drv.run(50)
    drv.send('belief', [0.1, 0.1, 0.8])
    drv.run(120)
    again = make(loaded)
    decisions = []
    for kind, t, *args in drv.events:
        decisions += again.feed(kind, t, *args).decisions
    assert [d.as_dict() for d in decisions] == [d.as_dict() for d in drv.decisions]
    record = decisions[0].as_dict()
    assert {'time', 'g', 'e', 'a', 'g_next', 'active', 'switched', 'reason', 'goal', 'from',
            'to'} <= set(record)


def test_bundle_from_another_game_is_refused(loaded, tmp_path):
    bundle, domain = loaded
    other = bundles.Bundle({**bundle, 'game': {**bundle['game'], 'fingerprint': 'f00'}})
    with pytest.raises(BundleError, match='fingerprint'):
        MissionRuntime(other, domain)
    relabel = bundles.Bundle({**bundle, 'labels': ['R1', 'R4', 'R7']})
    with pytest.raises(BundleError, match='labels'):
        MissionRuntime(relabel, domain)


def test_from_files_reports_a_missing_bundle(files, tmp_path):
    config, path = files
    rt = MissionRuntime.from_files(path, config, arrival_tolerance=0.3)
    assert rt.arrival_tolerance == 0.3 and rt.game.num_states == len(rt.states.node)
    with pytest.raises(BundleError, match='no such bundle'):
        MissionRuntime.from_files(str(tmp_path / 'none.json'), config)


def test_reveal_inputs_match_the_game(loaded):
    rt = make(loaded)
    rt.on_belief(loaded[0].P[0], stamp=0.0)
    got = Driver(rt, 'R1').run(10)
    reveal = [d for d in got if d.a == rt.game.output_names.index('stay')]
    assert reveal and reveal[0].e == HERE and reveal[0].input_name == 'here'


def test_default_theta_keeps_v_full_until_a_real_switch(loaded):
    """Default θ: V stays full while τ keeps ρ_i, so a new belief acts at the next step;
    every interval between two switches still visits the goal (the soundness argument)."""
    bundle, domain = loaded
    rt = make(loaded)
    rt.on_belief(bundle.P[0], stamp=0.0)
    drv = Driver(rt, 'R4')
    drv.send('battery', 100.0)
    drv.run(3)
    assert rt.active == 0 and 'all goals still count as visited' in drv.decisions[-1].reason
    n = len(drv.decisions)
    drv.send('belief', list(bundle.P[2]))           # S_3 now: switch at the next step
    drv.run(n + 1)
    first = drv.decisions[n]
    assert first.switched and first.active == 2 and 'switch to ρ3' in first.reason
    found, seen_found, later = domain.found, False, []
    while len(drv.decisions) < 200:
        k = len(drv.decisions)
        drv.answer()
        if len(drv.decisions) // 40 > k // 40:     # keep changing the belief (every 40
            #                                        decisions; one arrival steps several)
            drv.send('belief', list(bundle.P[len(drv.decisions) // 40 % 3]))
        for d in drv.decisions[k:]:
            if d.switched:
                assert seen_found, f'switched before the goal was visited: {d.reason}'
                later.append(d)
                seen_found = False
            seen_found |= bool(found[d.g])
    assert later, 'the changing belief made no further switch'
