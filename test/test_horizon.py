"""The lock-step horizon of the mission runtime: its rules, and that it is conservative (an
input that makes the runtime decide always meets the horizon it had before that input)."""
import math

import pytest

from rsr_ros import domains
from rsr_ros.apps.loop import engine as eng
from rsr_ros.apps.loop import fault_episodes
from rsr_ros.apps.loop.faults import CLASSES
from rsr_ros.bundle import format as bundles
from rsr_ros.runtime import horizon as horizons
from rsr_ros.runtime.horizon import Horizon, PoseSource
from rsr_ros.runtime.mission import MissionRuntime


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


@pytest.fixture
def checked(monkeypatch):
    """Every MissionRuntime.feed checks its input against the horizon before it."""
    seen = {'inputs': 0, 'deciding': 0, 'missed': []}
    feed = MissionRuntime.feed

    def checking(self, kind, now, *args):
        h = self.horizon()
        update = feed(self, kind, now, *args)
        seen['inputs'] += 1
        if update.decisions:
            seen['deciding'] += 1
            if not meets(h, kind, args):
                seen['missed'].append((kind, now, args, h, update.decisions[0].kind))
        return update
    monkeypatch.setattr(MissionRuntime, 'feed', checking)
    return seen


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


@pytest.mark.parametrize('fault', sorted(CLASSES))
def test_no_decision_outside_the_horizon_under_faults(checked, fault):
    """Fault episodes (kinematic robot): re-anchors, alarms, recovery, restarts, rejected
    readings; every deciding input met the horizon."""
    domain, bundle = fault_episodes._load(eng.DEMO_DOMAIN)
    fault_episodes.Episode(fault, 7, 4, domain, bundle).run()
    assert checked['deciding'] > 10
    assert checked['missed'] == [], checked['missed'][:3]
