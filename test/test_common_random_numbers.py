"""Common random numbers for the looks (issue 17, item 4): the k-th look into room j in round r
misses iff u[r, j, k] < the miss probability, u drawn once per seed, in the pybullet
simulator, the kinematic robot, and so in every policy of the comparison."""
from conftest import POLICY_SEED
import pytest

from rsr_ros.sim.config import SimConfig
from rsr_ros.sim.human import placements
from rsr_ros.sim.kinematic import PointRobot
from rsr_ros.sim.sensing import detected, LookDraws
from rsr_ros.sim.simulation import Simulation

ROOMS = ('R1', 'R4', 'R8')


def test_a_look_reads_its_own_draw_whatever_came_before():
    a, b = LookDraws(5, ROOMS), LookDraws(5, ROOMS)
    # robot a looks R1, R1, R4; robot b looks R4, R8, R1, R1 in round 0
    got_a = [(room, a.draw(0, room)) for room in ('R1', 'R1', 'R4')]
    got_b = [(room, b.draw(0, room)) for room in ('R4', 'R8', 'R1', 'R1')]
    assert [u for room, u in got_a if room == 'R1'] == [u for room, u in got_b if room == 'R1']
    assert got_a[2][1] == got_b[0][1]                           # the first look into R4
    assert a.looks(0, 'R1') == 2 and b.looks(0, 'R8') == 1 and a.looks(1, 'R1') == 0
    assert [a.draw(3, 'R8') for _ in range(12)] == [a.u(3, 'R8', k) for k in range(12)]
    assert LookDraws(6, ROOMS).u(0, 'R1', 0) != a.u(0, 'R1', 0)
    assert a.u(1, 'R1', 0) != a.u(0, 'R1', 0) != a.u(0, 'R4', 0)


def test_detection_reads_the_draw():
    assert not detected(0.1, True, 0.2, 0.0) and detected(0.2, True, 0.2, 0.0)
    assert detected(0.05, False, 0.2, 0.1) and not detected(0.1, False, 0.2, 0.1)


def test_pybullet_and_kinematic_robots_share_humans_and_draws():
    config = SimConfig.load(None, missed_detection=0.2)
    robot = PointRobot(config, seed=9)
    with Simulation(config, 9) as sim:
        assert sim.human_room == robot.human_room
        drawn = [sim.human_room]
        for k in range(1, 6):       # the same schedule draws, round by round
            drawn.append(sim.human.relocate(k))
            assert drawn[-1] == robot._draw(k)
        assert drawn == placements(9, config.candidate_rooms, config.sim.schedule, 6)
        for r, room, k in ((0, 'R1', 0), (2, 'R8', 3), (7, 'R4', 1)):
            assert sim.sensor.draws.u(r, room, k) == robot.draws.u(r, room, k)


@pytest.fixture(scope='module')
def two_policies(demo_policies):
    """The switching and fixed policies on one seed (POLICY_SEED), two rounds each
    (in-process: conftest's demo_policies, which test_closed_loop and test_comparison read)."""
    dom, runs = demo_policies
    return dom, {p: runs[p] for p in ('switching', 'fixed')}


def test_two_policies_see_the_same_outcome_of_the_same_look(two_policies):
    def keyed(res):
        count, out = {}, {}
        for r, room, seen in res.looks:
            k = count[(r, room)] = count.get((r, room), -1) + 1
            out[(r, room, k)] = seen
        return out
    dom, runs = two_policies
    a, b = (keyed(runs[p]) for p in ('switching', 'fixed'))
    common = set(a) & set(b)
    assert len(common) >= 2 and set(a) != set(b)    # different searches, some looks shared
    assert all(a[key] == b[key] for key in common)
    assert runs['switching'].humans[:2] == runs['fixed'].humans[:2]
    draws = LookDraws(POLICY_SEED, SimConfig.load().floorplan.rooms)
    for res in runs.values():       # each outcome is the seed's draw through the model
        for (r, room, k), seen in keyed(res).items():
            assert seen == detected(draws.u(r, room, k), room == res.humans[r],
                                    dom.sensing.missed, 0.0)
