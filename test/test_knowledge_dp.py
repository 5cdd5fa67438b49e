"""The knowledge DP: C*(p) bit for bit equal to the explicit game's solver; generated plans."""
import warnings

import numpy as np
import pytest
from test_sensing_misses import small_config

from rsr_ros.apps.benchmarks.scaling import measure
from rsr_ros.domains.service_robot import ServiceRobot
from rsr_ros.domains.service_robot.apartment import apartment, scaling_config
from rsr_ros.domains.service_robot.floorplan import FloorPlan
from rsr_ros.domains.service_robot.knowledge_dp import KnowledgeDP
from rsr_ros.errors import UsageError


@pytest.fixture(scope='module')
def dp(robot):
    return KnowledgeDP(robot)


def test_c3_optimum_is_bit_for_bit_the_explicit_one(robot, dp):
    rng = np.random.default_rng(3)
    points = [*robot.candidates, *np.eye(3), [0.5, 0.5, 0.0], [0.0, 0.2, 0.8],
              *rng.dirichlet(np.ones(3), size=4)]
    for p in points:
        p = np.asarray(p, dtype=float)
        assert dp.solve(p).value == robot.optimum(p), p


def test_dp_policy_is_the_explicit_strategy_on_the_search_states(robot, dp):
    p = robot.candidates[1]
    res, strategy = dp.solve(p), robot.synthesize(p)
    k = robot.sensing.max_misses
    checked = 0
    for s in range(robot.game.num_states):
        st = robot.decode(s)
        if st['phase'] != 'SEARCH' or st['reveal'] != 'none' or robot.reveal_room[s] >= 0:
            continue
        n = tuple(k + 1 if r in st['searched'] else 0 for r in robot.labels)
        v = dp.vertex(st['node_index'], st['battery_level'])
        a = int(strategy.action[0, s, 0])
        if robot.win[s]:
            assert res.actions[res.knowledge.index(n), v] == a, robot.game.state_name(s)
            checked += 1
        else:
            assert not np.isfinite(res.values[res.knowledge.index(n), v])
    assert checked > 1000


def test_generated_apartment_and_scaling_configs():
    cfg = apartment(10)
    plan = FloorPlan(cfg['floorplan'])
    assert len(plan.rooms) == 10 and cfg['human']['candidate_rooms'] == [
        f'R{i}' for i in range(1, 11)]
    assert scaling_config(3)['human']['candidate_rooms'] == ['R1', 'R4', 'R8']
    assert len(scaling_config(8)['human']['candidate_rooms']) == 8
    with pytest.raises(UsageError, match='rooms'):
        apartment(1)


def test_scaling_measure_agrees_with_the_explicit_game_on_c4():
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        a, b = measure('dp', 4), measure('explicit', 4)
    assert a['value'] == b['value'] and a['knowledge_states'] == 16
    assert a['peak_rss_mb'] > 0 and b['game_states'] > 0
    robot = ServiceRobot(scaling_config(4), 'c4', build=False)
    assert not hasattr(robot, 'game')


def test_dp_winning_region_is_the_gr1_one(robot, tmp_path):
    assert np.array_equal(robot.win, robot.gr1_winning_region())
    small = ServiceRobot.from_config(small_config(tmp_path))     # misses, reserve, reset edges
    assert np.array_equal(small.win, small.gr1_winning_region())
