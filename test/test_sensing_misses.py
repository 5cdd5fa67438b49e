"""Sensing misses in the service-robot game: bounded misses, look again, exact expected cost."""
import os

from conftest import packaged_config
import numpy as np
import pytest
import yaml

from rsr_ros.bundle import format as bundles
from rsr_ros.domains.config import config_dir
from rsr_ros.domains.service_robot import HERE, NOT_HERE, SEARCH, ServiceRobot
from rsr_ros.domains.service_robot.knowledge_dp import KnowledgeDP
from rsr_ros.errors import ConfigError
from rsr_ros.runtime.belief import BeliefFilter
from rsr_ros.runtime.mission import MissionRuntime

MISSED, K = 0.2, 1


def small_config(folder, **sensing) -> str:
    """Two candidate rooms (R4, R8), a miss model, a 5 % reserve and idle drain."""
    cfg = packaged_config()
    cfg['robot']['urdf'] = os.path.join(config_dir(), cfg['robot']['urdf'])
    cfg['battery'].update(reserve=5.0, idle_drain=0.02)
    cfg['human'] = {'candidate_rooms': ['R4', 'R8'],
                    'spots': {'R4': [9.0, 5.6], 'R8': [11.6, 1.4]}}
    cfg['candidates'] = [[0.7, 0.3], [0.3, 0.7]]
    cfg['sensing'] = {'missed_detection': MISSED, 'max_misses': K, **sensing}
    path = os.path.join(str(folder), 'small.yaml')
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(cfg, f)
    return path


def reachable(robot, node, searched, misses) -> int:
    """Some state of the game at ``node`` in SEARCH, reveal none, with that knowledge."""
    for level in range(robot.battery.B, 0, -1):
        s = robot.encode(node, level, searched, SEARCH, 'none', misses=misses)
        if s is not None:
            return s
    raise AssertionError(f'no state at {node} with {searched} {misses}')


@pytest.fixture(scope='module')
def small(tmp_path_factory):
    return ServiceRobot.from_config(small_config(tmp_path_factory.mktemp('miss')))


def test_a_miss_allows_looking_again_and_the_bound_forbids_the_last(small):
    fp, spec = small.floorplan, small.spec
    r4, r8 = fp.node('R4_look'), fp.node('R8_look')
    b = 60
    first = small.encode(r4, b, frozenset(), SEARCH, 'none')
    assert spec.env_safe[first, HERE] and spec.env_safe[first, NOT_HERE]
    after = small.game.delta[first, NOT_HERE, small.degree + 1]
    assert small.decode(after)['misses'] == {'R4': 1} and not small.decode(after)['searched']
    again = small.encode(r4, b, frozenset(), SEARCH, 'none', misses={'R4': 1})
    assert again is not None and small.reveal_room[again] == 0       # a second look
    # R8 cleared (k + 1 = 2 misses) and R4 missed once: R4's second look must see
    last = small.encode(r4, b, frozenset({'R8'}), SEARCH, 'none', misses={'R4': 1})
    assert spec.env_safe[last].tolist() == [False, True, False]
    # δ still resets the counts there (the runtime's recovery when the bound is exceeded)
    reset = small.decode(small.game.delta[last, NOT_HERE, small.degree + 1])
    assert (reset['searched'], reset['misses']) == (frozenset(), {})
    assert reset['reveal'] == 'not_here'
    assert not spec.sys_safe[last, NOT_HERE].any()
    # a cleared room is not looked into again: its look pose is an ordinary waypoint
    cleared = reachable(small, r8, frozenset({'R8'}), {})
    assert small.reveal_room[cleared] == -1


def test_reserve_and_idle_drain(small):
    bat = small.battery
    assert bat.empty == 5 and bat.charge_levels == 7          # floor(2 s · (4 − 0.02) %/s)
    levels = np.array([small.decode(s)['battery_level'] for s in range(small.game.num_states)])
    assert levels.min() > bat.empty                            # G(battery > reserve)


def test_expected_costs_satisfy_assumption2_and_dp_is_bit_exact(small):
    dp = KnowledgeDP(small)
    for p in [*small.candidates, [1.0, 0.0], [0.0, 1.0], [0.5, 0.5]]:
        p = np.asarray(p, dtype=float)
        strategy = small.synthesize(p)
        C = small.costs(strategy)                              # expected times to find
        assert C @ p == pytest.approx(strategy.meta['value'], rel=1e-9)
        assert dp.solve(p).value == small.optimum(p)           # bit for bit


def test_game_posterior_matches_the_belief_filter(small):
    # belief_node's Bayes update with p_detect = 1 − missed_detection and no false alarms
    # is the game's posterior ∝ q_j · m^{n_j}
    filt = BeliefFilter(labels=tuple(small.labels), p_detect=1.0 - MISSED, p_false_alarm=0.0)
    p = filt.p
    r4, r8 = small.floorplan.node('R4_look'), small.floorplan.node('R8_look')
    filt.observe('R4', False)
    post = filt.posterior
    P = small.env_probabilities(p)
    at_r4 = reachable(small, r4, frozenset(), {'R4': 1})
    at_r8 = reachable(small, r8, frozenset(), {'R4': 1})
    assert P[at_r4, HERE] == pytest.approx(post[0])            # n = k: this look sees
    assert P[at_r8, HERE] == pytest.approx(post[1] * (1.0 - MISSED))


def test_sensing_config_errors(tmp_path):
    with pytest.raises(ConfigError, match='max_misses'):
        ServiceRobot.from_config(small_config(tmp_path, max_misses=0))
    with pytest.raises(ConfigError, match='missed_detection'):
        ServiceRobot.from_config(small_config(tmp_path, missed_detection=1.0))


@pytest.fixture(scope='module')
def small_runtime(small, tmp_path_factory):
    path = os.path.join(str(tmp_path_factory.mktemp('miss_bundle')), 'bundle.json')
    bundles.save(path, small.build_bundle())
    return lambda: MissionRuntime(bundles.load(path), small)


def _next_look(robot, strategy, s) -> int | None:
    """The look pose the strategy's next reveal is at, rolling forward with input none."""
    for _ in range(robot.game.num_states):
        if robot.reveal_room[s] >= 0:
            return robot.decode(s)['node_index']
        a = strategy.move(0, s, 0)[0]
        if a < 0 or a >= robot.degree:                   # charging or stuck: no move
            return None
        s = int(robot.game.delta[s, 0, a])
    return None


def test_runtime_leaves_the_look_pose_to_look_again(small, small_runtime):
    rt = small_runtime()
    r4 = small.floorplan.node('R4_look')
    states = [int(s) for s in np.flatnonzero(small.win)
              if small.decode(s)['node_index'] == r4 and small.decode(s)['reveal'] == 'not_here'
              and small.decode(s)['misses'] == {'R4': 1}]
    again = [(st, s) for st in rt.strategies for s in states if _next_look(small, st, s) == r4]
    assert again                                         # a miss in R4: look into it again
    strategy, s = again[0]
    rt.reset(s)
    rt.use_strategy(strategy)                            # play that strategy from s
    assert rt.goal.node != r4 and rt.goal.node == rt.next_waypoint.node   # the way out


def test_runtime_follows_the_reset_edge_when_the_miss_bound_is_exceeded(small, small_runtime):
    rt = small_runtime()
    r4 = small.floorplan.node('R4_look')
    last = next(s for s in range(small.game.num_states)
                if small.decode(s)['node_index'] == r4 and small.reveal_room[s] == 0
                and small.decode(s)['searched'] == {'R8'}
                and small.decode(s)['misses'] == {'R4': 1} and small.win[s])
    rt.reset(last)
    update = rt.on_observation('R4', False)              # a third miss: more than k = 1
    assert rt.miss_bound_exceeded == 1 and update.decisions
    st = rt.state
    assert (st['node_index'], st['searched'], st['misses']) == (r4, frozenset(), {})
