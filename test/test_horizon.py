"""The lock-step horizon of the mission runtime: its rules, and that it is conservative (an
input that makes the runtime decide always meets the horizon it had before that input)."""
import math

import pytest

from rsr_ros import domains
from rsr_ros.apps.loop import engine as eng
from rsr_ros.apps.loop import fault_episodes
from rsr_ros.apps.loop.faults import CLASSES
from rsr_ros.bundle import format as bundles
from rsr_ros.domains.service_robot import NONE
from rsr_ros.runtime import horizon as horizons
from rsr_ros.runtime.horizon import Horizon, PoseSource
from rsr_ros.runtime.library import LibrarySettings
from rsr_ros.runtime.mission import MissionRuntime
from rsr_ros.runtime.worker import ReplaySource


def demo_runtime() -> MissionRuntime:
    """A fresh runtime of the demo's domain and bundle, as switcher_node runs it."""
    domain = domains.get(eng.DEMO_DOMAIN)
    return MissionRuntime(bundles.load(bundles.default_path(domain.name)), domain,
                          restore_on_start=True)


@pytest.fixture(scope='module')
def runtime():
    return demo_runtime()


def meets(h: Horizon, kind: str, args) -> bool:
    """Whether the input (kind, args) meets h, as sim_node tests it (no reading between)."""
    if kind == 'pose':
        low = math.inf
        if h.projection is not None and h.projection.accepted is not None:
            low = h.projection.accepted
        return bool(h.pose_meets(float(args[0]), float(args[1]), low))
    if kind == 'battery':
        return bool(h.battery_meets(float(args[0])))
    if kind == 'observation':
        return h.observation
    if kind == 'belief':
        return h.belief
    return False


def watch(mp: pytest.MonkeyPatch) -> dict:
    """Make every MissionRuntime.feed check its input against the horizon before it: a
    deciding input meets it, or its decisions are free steps that kept the goal (counts)."""
    seen = {'inputs': 0, 'deciding': 0, 'free': 0, 'missed': []}
    feed = MissionRuntime.feed

    def checking(self, kind, now, *args):
        h = self.horizon()
        goal, replans = self.goal, self.replans
        update = feed(self, kind, now, *args)
        seen['inputs'] += 1
        if update.decisions:
            seen['deciding'] += 1
            if meets(h, kind, args):
                pass
            elif h.frees(update.decisions) and (self.goal, self.replans) == (goal, replans):
                seen['free'] += len(update.decisions)       # a charge the sim need not hold
            else:
                seen['missed'].append((kind, now, args, h, update.decisions[0].kind))
        return update
    mp.setattr(MissionRuntime, 'feed', checking)
    return seen


@pytest.fixture
def checked(monkeypatch):
    """Every MissionRuntime.feed checks its input against the horizon before it."""
    return watch(monkeypatch)


def test_start_restore_and_hold_requests_say_now(runtime):
    rt = demo_runtime()
    assert rt.horizon().now and rt.horizon().belief       # restoring, no belief yet
    dock = rt.fp.positions[rt.domain.dock]
    rt.on_pose(*dock, now=0.0)
    rt.on_battery(100.0, 0.0, 0.0)
    h = rt.horizon()
    assert not h.now and h.navigation and h.observation
    goal = rt.fp.positions[rt.need[1]]
    assert h.near == ((float(goal[0]), float(goal[1]), rt.arrival_tolerance),)
    assert h.projection is not None and h.projection.accepted == 100.0
    assert h.pose_meets(*goal) == 'near' and h.pose_meets(*dock, low=100.0) is None
    assert h.pose_meets(*dock, low=0.0) == 'projection'     # an empty battery mid-move
    rt.hold_requests.add('adoption pending')
    assert rt.horizon().now
    rt.hold_requests.clear()
    assert not rt.horizon().now


def docked_low(library=None) -> MissionRuntime:
    """The demo runtime re-anchored at the dock with 30 %: it charges (θ's V is full at the
    round start)."""
    domain = domains.get(eng.DEMO_DOMAIN)
    rt = MissionRuntime(bundles.load(bundles.default_path(domain.name)), domain,
                        restore_on_start=True, library=library,
                        library_source=None if library is None else ReplaySource([]))
    rt.on_pose(*rt.fp.positions[rt.domain.dock], now=0.0)
    rt.on_battery(30.0, 0.0, 0.0)
    assert rt.need[0] == 'battery'
    return rt


def test_free_charges_hold_only_where_the_goal_or_the_strategy_can_change():
    rt = docked_low()
    sw = rt._controller.switcher
    assert sw.state.visited == sw.tables.full
    h = rt.horizon()            # V full and no belief: a re-publication could bring one
    assert h.free == () and h.battery_at_least == horizons.lowest_reading(rt.gate, rt.need[1])
    rt.on_belief({'R1': 0.1, 'R4': 0.1, 'R8': 0.8}, 0.0)
    h, goal = rt.horizon(), rt.goal
    assert len(h.free) > 3 and h.free[0] == rt.g
    assert h.battery_at_least > horizons.lowest_reading(rt.gate, rt.need[1]) + 10.0
    # readings rising on the dock: every decision below the hold level is a free step
    t, free, held = 0.0, 0, 0
    while rt.goal == goal and t < 200.0:
        t += 0.05
        before = rt.horizon()
        update = rt.on_battery(min(30.0 + 0.5 * t, 100.0), t, t)
        if update.decisions:
            if before.battery_meets(rt.battery):
                held += 1
            else:
                assert before.frees(update.decisions) and rt.goal == goal, update.decisions
                free += len(update.decisions)
    assert rt.goal != goal and held >= 1 and free == len(h.free)
    # a step where θ would switch ends the chain before it
    rt = docked_low()
    rt.on_belief({'R1': 0.1, 'R4': 0.1, 'R8': 0.8}, 0.0)
    chain = rt.horizon().free
    g2 = int(rt.game.delta[chain[2], NONE, rt._charge])
    other = next(j for j in range(sw.tables.N) if j != rt.active and sw.tables.winning[j, g2])
    region = rt._controller.switcher.region
    rt._controller.switcher.region = lambda g, p: (other, 'region') if g == g2 else region(g, p)
    assert rt.horizon().free == chain[:2]


def test_free_charges_wait_for_the_library_to_settle():
    rt = docked_low(LibrarySettings())
    rt.on_belief({'R1': 0.1, 'R4': 0.1, 'R8': 0.8}, 0.0)
    lib = rt.library
    assert list(lib.open) == [0]        # p is wanted: a checkpoint may adopt ρ_p
    assert not lib.settled(rt.p) and rt.horizon().free == ()
    lib._failed.append(lib.open.pop(0).p)       # as a failed outcome is applied
    assert not lib.settled(rt.p)        # the library changed since p was considered
    lib.consider(rt.p)                  # (as the next step does): p is known, no request
    assert not lib.open and lib.settled(rt.p) and len(rt.horizon().free) > 3
    lib._considered = None              # p not considered yet: the next step may request
    assert not lib.settled(rt.p) and rt.horizon().free == ()


def test_lowest_reading_is_the_level_threshold(runtime):
    gate = runtime.gate
    for level in (1, 10, 57, gate.level(gate.capacity)):
        r = horizons.lowest_reading(gate, level)
        assert gate.level(gate.normalise(r)) >= level
        assert gate.level(gate.normalise(r - 1e-6)) < level
    assert horizons.lowest_reading(gate, gate.level(gate.capacity) + 1) == math.inf


def test_wire_form_round_trips_and_refuses_junk():
    h = Horizon(now=False, navigation=True, near=((1.0, 2.0, 0.35),), battery_at_least=55.5,
                projection=horizons.Projection(((0.0, 0.0), (1.0, 0.0)), 7.1, 40.0, 88.0),
                republish=(1.0, 1.0), pose=PoseSource('odom', (1.0, 0.0, 0.5), 'odom'))
    assert horizons.parse(h.as_dict()) == h
    for bad in ([], {'near': [[1, 2, -1]]}, {'near': [[1, 2, 3]] * 300},
                {'battery_at_least': float('nan')}, {'now': 1},
                {'projection': {'path': [], 'per_m': 1, 'below': 1, 'accepted': None}},
                {'republish': {'at': 1, 'period': 0}}, {'pose': {'topic': 'scan'}}):
        with pytest.raises(horizons.HorizonError):
            horizons.parse(bad)


def test_an_odom_pose_source_moves_poses_into_the_map():
    src = PoseSource('odom', (1.0, 2.0, math.pi / 2), 'odom')
    x, y = src.map_xy('odom', 1.0, 0.0)
    assert (round(x, 9), round(y, 9)) == (1.0, 3.0)
    assert src.map_xy('map', 1.0, 0.0) == (1.0, 0.0)


def test_no_decision_outside_the_horizon_in_the_engine(checked):
    """The in-process loop on the demo's game: every deciding input met the horizon."""
    eng.Engine('switching', seed=1, rounds=2, domain=demo_runtime().domain).run()
    assert checked['inputs'] > 1000 and checked['deciding'] > 20
    assert checked['missed'] == []
    assert checked['free'] > 20         # most charge steps are free: the sim holds at few


@pytest.mark.parametrize('fault', sorted(CLASSES))
def test_no_decision_outside_the_horizon_under_faults(checked, fault):
    """Fault episodes (kinematic robot): re-anchors, alarms, recovery, restarts, rejected
    readings; every deciding input met the horizon."""
    domain, bundle = fault_episodes._load(eng.DEMO_DOMAIN)
    fault_episodes.Episode(fault, 7, 4, domain, bundle).run()
    assert checked['deciding'] > 10
    assert checked['missed'] == [], checked['missed'][:3]
