"""The service-robot knowledge game: structure, battery model, premise check, API."""
from conftest import edge_levels, packaged_config, write_config
import numpy as np
import pytest

from rsr_ros.domains.service_robot import (FOUND, HERE, NONE, NOT_HERE, PremiseWarning, RETURN,
                                           SEARCH, ServiceRobot)
from rsr_ros.errors import ConfigError, UsageError


def test_game_well_formed(robot):
    game, spec, fp = robot.game, robot.spec, robot.floorplan
    S, E, A = game.delta.shape
    assert (E, A) == (3, robot.degree + 2)
    assert game.output_names[-2:] == ('charge', 'stay')
    assert np.flatnonzero(game.init).tolist() == [robot.round_start]
    B = robot.battery.B
    assert robot.encode(fp.node('dock'), B, frozenset(), SEARCH, 'none') == robot.round_start
    assert spec.env_safe.any(axis=1).all()                 # the environment can always move
    assert spec.m == 0 and spec.n == 1
    assert np.array_equal(spec.guarantees[0], robot.found)
    cfg = packaged_config()
    D = robot.degree
    decoded = robot.decode_all()
    assert len(decoded) == S
    for s in range(S):
        st = robot.decode(s)
        assert decoded[s] == st
        assert robot.encode(st['node_index'], st['battery_level'], st['searched'],
                            st['phase'], st['reveal']) == s
        assert 1 <= st['battery_level'] <= B                 # G(battery > 0)
        assert robot.found[s] == (st['phase'] == FOUND)
        at_look = {r for r in robot.labels if st['node'] == f'{r}_look'}
        reveal = (st['phase'] == SEARCH and st['reveal'] == 'none'
                  and bool(at_look - st['searched']))
        last = len(st['searched']) == len(robot.labels) - 1
        assert spec.env_safe[s].tolist() == [not reveal, reveal, reveal and not last]
        for e in np.flatnonzero(spec.env_safe[s]):
            outs = np.flatnonzero(spec.sys_safe[s, e])
            for a in outs:
                t = robot.decode(game.delta[s, e, a])
                c = robot.cost[s, e, a]
                if a < D:                                       # a move to a neighbour
                    nb = fp.neighbours(st['node_index'])[a]
                    d = fp.edge_length(st['node_index'], nb)
                    assert t['node_index'] == nb
                    assert c == pytest.approx(d / cfg['robot']['nav_speed'])
                    assert t['battery_level'] == st['battery_level'] - edge_levels(cfg, d)
                elif a == D:                                    # charge: dock only
                    assert st['node'] == 'dock' and c == cfg['battery']['charge_step']
                else:                                           # stay: reveal steps only
                    assert reveal and c == 0.0
                    if e == HERE:
                        assert t['phase'] == FOUND and t['searched'] == st['searched']
                    else:
                        assert e == NOT_HERE and len(t['searched']) == len(st['searched']) + 1
            if reveal:
                assert outs.tolist() == [D + 1]
            if st['phase'] == FOUND:                          # after `here`: drive back
                assert all(robot.decode(game.delta[s, e, a])['phase'] == RETURN
                           for a in outs)
    # the round restarts exactly when the robot is docked with a full battery in RETURN
    restart = [(s, a) for s in range(S) for a in range(A)
               if spec.sys_safe[s, NONE, a] and game.delta[s, NONE, a] == robot.round_start]
    assert restart and all(robot.decode(s)['phase'] in (RETURN, SEARCH) for s, _ in restart)
    assert any(robot.decode(s)['phase'] == RETURN for s, _ in restart)


def test_premise_holds_with_the_packaged_geometry(robot):
    cfg = packaged_config()
    fp, B = robot.floorplan, robot.battery.B

    def levels(i, j):
        path = fp.path(i, j)
        return sum(edge_levels(cfg, fp.edge_length(a, b)) for a, b in zip(path, path[1:]))
    dock = fp.node('dock')
    looks = {r: fp.node(f'{r}_look') for r in robot.labels}
    for r, x in looks.items():
        assert levels(dock, x) + levels(x, dock) <= B - 1
        for q, y in looks.items():
            if q != r:
                assert levels(dock, x) + levels(x, y) + levels(y, dock) > B - 1


def test_premise_violations_raise_config_error(tmp_path):
    # a huge battery (little drain): two rooms fit on one charge, a warning only (the
    # method does not need the paper's premise)
    with pytest.warns(PremiseWarning, match=r'R\d, R\d: dock'):
        big = ServiceRobot.from_config(write_config(tmp_path, 'huge.yaml', drain_per_metre=1.0))
    assert big.premise_warnings and big.win[big.round_start]
    # a tiny battery: dock → R1 → dock does not fit
    with pytest.raises(ConfigError, match=r'violated for R1'):
        ServiceRobot.from_config(write_config(tmp_path, 'tiny.yaml', drain_per_metre=9.0))
    with pytest.raises(ConfigError, match='resolution'):
        ServiceRobot.from_config(write_config(tmp_path, 'res.yaml', resolution=3.0))


def test_battery_mapping_and_fingerprint(robot, tmp_path):
    assert robot.battery.B == 100
    assert robot.battery.charge_levels == 8                   # floor(2 s · 4 %/s / 1 %)
    assert robot.battery_level(100.0) == 100
    assert robot.battery_level(57.9) == 57
    assert robot.battery_level(-3) == 0
    assert len(robot.fingerprint()) == 64
    assert robot.fingerprint() == ServiceRobot.from_config(write_config(tmp_path)).fingerprint()
    other = ServiceRobot.from_config(write_config(tmp_path, 'o.yaml', charge_per_second=5.0))
    assert other.fingerprint() != robot.fingerprint()


@pytest.mark.parametrize('p, what', [([0.5, 0.5], 'entries'), ([0.5, 0.6, -0.1], 'negative'),
                                     ([float('nan'), 0.5, 0.5], 'NaN'),
                                     ([0.3, 0.3, 0.3], 'sums to')])
def test_bad_p_is_a_usage_error(robot, p, what):
    with pytest.raises(UsageError, match=what):
        robot.synthesize(p)


def test_describe_and_visit_order(robot):
    s = robot.synthesize([0.1, 0.7, 0.2])
    assert robot.visit_order(s) == ['R4', 'R8', 'R1']
    assert robot.describe(s) == 'R4 → dock (charge 12 s) → R8 → dock (charge 22 s) → R1'
    assert robot.labels == ['R1', 'R4', 'R8']
    assert robot.candidates.shape == (3, 3)


def test_encode_rejects_unreachable_states(robot):
    fp = robot.floorplan
    assert robot.encode(fp.node('R1_look'), robot.battery.B, frozenset(), SEARCH, 'none') is None
    assert robot.encode(fp.node('dock'), 0, frozenset(), SEARCH, 'none') is None
