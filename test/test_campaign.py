"""The fault campaign (issue 10, deliverable 7) and the runtime behaviour it exposed.

Each runtime test reproduces what a campaign row showed on the code before it: a battery
spike that blinded the gate until the robot docked, a detour caught only on arrival (when
the battery was already too low to get home), a switcher restart that believed it was
docked and full, and a recovery that stood still outside its attractor.
"""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from rsr_ros.apps.cli import main as rsr
from rsr_ros.apps.commands import campaign
from rsr_ros.apps.loop import fault_episodes, faults
from rsr_ros.runtime.battery import BatteryGate
from rsr_ros.runtime.mission import MissionRuntime
from rsr_ros.runtime.monitor import path_distance, remaining_distance, segment_distance
from rsr_ros.sim.config import SimConfig
from rsr_ros.sim.kinematic import PointRobot


def level(percent):
    return int(math.floor(percent))


# -- the battery gate ---------------------------------------------------------------------------
def test_one_spike_down_does_not_blind_the_gate():
    """A spike down is believed (a fall makes the runtime careful), but the true reading
    after it is not a 'rise while driving': the robot keeps fresh readings."""
    gate = BatteryGate(100.0, 4.0, level, drain_rate=3.0)
    assert gate.offer(60.0, 0.0) is None
    assert gate.offer(20.0, 0.5) is None                # the spike: accepted, careful
    assert gate.offer(59.9, 1.0) is None                # the truth again
    assert gate.measured(1.0).raw == pytest.approx(59.9)
    assert gate.offer(75.0, 1.5) is not None            # a real rise while driving: no


def test_a_real_drop_stays_and_a_spoof_after_it_is_rejected():
    gate = BatteryGate(100.0, 4.0, level, drain_rate=3.0)
    gate.offer(60.0, 0.0)
    for k in range(4):                                  # the fall persists: it is real
        assert gate.offer(20.0 - 0.1 * k, 0.5 + 0.5 * k) is None
    assert gate.offer(60.0, 3.0) is not None            # back to the old level: a rise


def test_docked_the_reference_before_a_spike_never_certifies_a_charge():
    gate = BatteryGate(100.0, 4.0, level, drain_rate=3.0)
    gate.offer(30.0, 0.0, docked=True)
    gate.offer(5.0, 0.1, docked=True)                   # a spike down at the dock
    assert gate.offer(30.0, 0.2, docked=True) is not None    # judged by the charge rate


# -- geometry of the monitor ---------------------------------------------------------------------
def test_path_distances_match_a_dense_sampling():
    rng = np.random.default_rng(3)
    for _ in range(50):
        path = rng.uniform(0, 10, size=(int(rng.integers(1, 6)), 2))
        p = rng.uniform(0, 10, size=2)
        if len(path) == 1:
            dense = path
        else:
            t = np.linspace(0, 1, 4001)[:, None]
            dense = np.vstack([a + t * (b - a) for a, b in zip(path[:-1], path[1:])])
        assert path_distance(p, path) == pytest.approx(
            np.min(np.hypot(*(dense - p).T)), abs=1e-2)
        if len(path) == 2:
            assert segment_distance(p, *path) == pytest.approx(path_distance(p, path))
    # on the path, the remaining distance is the rest of the path
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]])
    assert remaining_distance((1.0, 0.0), path) == pytest.approx(6.0)
    assert remaining_distance((3.0, 4.0), path) == pytest.approx(0.0)
    assert remaining_distance((1.0, 1.0), path) == pytest.approx(2.0 + 3.0)   # onto leg 2


# -- the runtime under the campaign's faults ------------------------------------------------------
@pytest.fixture(scope='module')
def robust():
    return fault_episodes._load('service_robot_robust')


def test_a_detour_is_caught_mid_move_and_the_navigator_replans(robust):
    """Driving away from the move's path costs battery the game does not have: the monitor
    flags it from the projected arrival while the robot can still turn back, re-anchors at
    the nearest waypoint and asks for a replan."""
    domain, bundle = robust
    rt = MissionRuntime(bundle, domain, belief_timeout=0.0)
    fp = rt.fp
    dock = fp.positions[domain.dock]
    rt.on_battery(100.0, now=0.0)
    rt.on_pose(*dock, now=0.0)
    assert rt.need[0] == 'arrival'
    goal = fp.positions[rt.need[1]]
    away = dock + (dock - goal) / np.linalg.norm(dock - goal) * 2.0     # the other way
    if fp.region_of(away) is None:
        away = dock + np.array([0.0, 0.4])
    replans, t, battery = rt.replans, 0.0, 100.0
    kinds = []
    for w in np.linspace(0.05, 1.0, 20):
        t += 0.5
        pos = dock + w * (away - dock)
        battery -= domain.battery.drain(float(np.linalg.norm(away - dock)) / 20)
        rt.on_battery(battery, now=t)
        kinds += [d.kind for d in rt.on_pose(*pos, now=t).decisions]
        if 'reanchor' in kinds or 'alarm' in kinds:
            break
    assert rt.counts['battery_breaches'] >= 1, 'the detour was not noticed before arrival'
    assert rt.replans > replans
    assert {'reanchor', 'alarm'} & set(kinds)


def test_a_restarted_switcher_restores_its_state_from_the_measurements(robust):
    domain, bundle = robust
    fp = domain.floorplan
    node = fp.node('R4_corridor')
    rt = MissionRuntime(bundle, domain, belief_timeout=0.0, restore_on_start=True)
    rt.on_pose(*fp.positions[node], now=0.0)
    assert rt.steps == 0 and 'battery reading' in rt.waiting     # no step before a reading
    got = rt.on_battery(61.0, now=0.0).decisions
    assert got and 'restored from the measurements' in got[0].reason
    assert rt.states.node[rt.g] == node and rt.states.level[rt.g] <= 61
    assert rt.counts['restores'] == 1
    # a runtime started where the round starts restores nothing
    rt2 = MissionRuntime(bundle, domain, restore_on_start=True)
    rt2.on_battery(100.0, now=0.0)
    assert not rt2.on_pose(*fp.positions[domain.dock], now=0.0).decisions
    assert rt2.g == domain.round_start and rt2.counts['restores'] == 0


# -- the kinematic robot and the campaign ---------------------------------------------------------
def test_the_point_robot_replans_from_its_pose_not_back_through_a_passed_waypoint():
    cfg = SimConfig.load()
    sim = PointRobot(cfg, 0)
    fp = cfg.floorplan
    a, b = fp.positions[fp.node('dock')], fp.positions[fp.node('R7_corridor')]
    sim.xy = a + 0.6 * (b - a)
    trip = sim.set_goal(fp.node('R7_corridor'), [a, b])
    assert len(trip.route) == 1 and np.allclose(trip.route[0], b)


def test_fault_names_are_checked():
    assert faults.parse('all') == list(faults.CLASSES)
    assert faults.parse('none, restart') == ['none', 'restart']
    with pytest.raises(Exception, match='unknown fault class'):
        faults.parse('none,bogus')


def test_campaign_rows_are_safe_and_see_every_injected_breach():
    res = fault_episodes.run(['none', 'nav_detour', 'nav_slow', 'battery_spike', 'restart'],
                             100, seed=2, jobs=2)
    for name, row in res['rows'].items():
        assert row.empty_battery == 0 and row.stalls == 0, name
        assert row.finds == row.rounds == row.played == 20, name
        assert row.undetected == 0, (name, row.injected_breaches, row.detected_breaches)
    assert res['rows']['nav_slow'].injected_breaches['progress'] > 0
    assert res['rows']['nav_slow'].detected_breaches['progress'] > 0
    assert res['rows']['restart'].restores > 0
    assert res['rows']['none'].breaches == 0


def test_cli_writes_json_and_rejects_bad_input(tmp_path, capsys):
    """``python -m rsr_ros campaign`` as a process writes its JSON; bad arguments exit 2 in one
    line (``rsr`` in this process: the same main, without a Python start-up each)."""
    out = tmp_path / 'c.json'
    r = subprocess.run([sys.executable, '-m', 'rsr_ros', 'campaign', '--rounds', '4',
                        '--faults', 'none,belief_nan', '--jobs', '1', '--json', str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    data = json.loads(out.read_text())
    assert set(data['classes']) == {'none', 'belief_nan'}
    assert data['classes']['belief_nan']['rejected_beliefs'] > 0
    assert data['reserve'] == 5.0 and data['where'] == 'local'
    for row in data['classes'].values():
        assert row['played'] == 2 and row['below_reserve'] == (row['min_battery'] < 5.0)
        assert row['empty_battery_bound'] == campaign.bound(0, 2)
    assert data['empty_battery_bound']['rounds'] == 4
    assert 'empty battery: 0 in 4 rounds → p < 5.3·10⁻¹ at 95 %' in r.stdout
    for bad in (['--faults', 'bogus'], ['--rounds', '0'], ['--jobs', '0'],
                ['--jobs', '2', '--scheduler', 'tcp://127.0.0.1:8786']):
        capsys.readouterr()
        assert rsr(['campaign', *bad]) == 2, bad
        err = capsys.readouterr().err
        assert 'Traceback' not in err and len(err.strip().splitlines()) == 1, err


def test_a_dask_cluster_gives_the_local_rows():
    """The same seed on a Dask LocalCluster (two workers, in this process, localhost only)
    gives the rows of the local processes, float for float."""
    from distributed import LocalCluster
    classes = ['none', 'battery_spike', 'restart']
    local = fault_episodes.run(classes, 6, seed=3, jobs=2)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster:
        dask = fault_episodes.run(classes, 6, seed=3, scheduler=cluster.scheduler_address)
    assert dask['where'] == cluster.scheduler_address and dask['jobs'] == 2
    assert dask['episodes'] == local['episodes'] == 3
    assert dask['rows'] == local['rows']
    assert sum(r.played for r in dask['rows'].values()) == 6
    assert fault_episodes.run(classes, 6, seed=4, jobs=1)['rows'] != local['rows']


def test_the_empty_battery_bound_is_exact_clopper_pearson():
    from scipy.stats import binom
    for n in (30, 834, 10_008):
        p = campaign.upper_bound(0, n)
        assert p == pytest.approx(1 - 0.05 ** (1 / n), rel=1e-9)
        assert p == pytest.approx(3 / n, rel=0.02 + 3 / n)       # the rule of three
    for k, n in ((1, 100), (3, 834), (17, 10_008)):
        p = campaign.upper_bound(k, n)
        assert binom.cdf(k, n, p) == pytest.approx(0.05, rel=1e-6)
    assert campaign.upper_bound(5, 5) == 1.0 and campaign.upper_bound(0, 0) == 1.0
    assert campaign.bound_text(0, 10_008) == '0 in 10 008 rounds → p < 3.0·10⁻⁴ at 95 %'
    assert campaign.sci(0.0996) == '1.0·10⁻¹' and campaign.sci(2.5) == '2.5'
    assert campaign.bound(0, 834)['rule_of_three'] == pytest.approx(3 / 834)
