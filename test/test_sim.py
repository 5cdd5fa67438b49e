"""Simulator core (no ROS): determinism, navigation, walls, battery, human schedule, sensing."""
import numpy as np
import pybullet as p
import pytest

from rsr_ros.errors import ConfigError, UsageError
from rsr_ros.sim.config import parse_schedule, SimConfig
from rsr_ros.sim.human import distribution
from rsr_ros.sim.simulation import Simulation
from rsr_ros.sim.world import wall_segments

#: Travel-time tolerance: graph distance / nav_speed × (1 + TIME_SLACK) + TURN_SLACK seconds
#: (the robot drives at max_speed 0.22 > nav_speed 0.20 on straights but stops to turn).
TIME_SLACK, TURN_SLACK = 0.25, 3.0
#: A leg's battery drop may differ from the config's model on the graph path by this fraction
#: (the driven path is not exactly the polyline: corner cutting, arrival tolerance).
BATTERY_TOLERANCE = 0.08
#: Region changes must happen within door_width/2 + this (m) of a door centre.
DOOR_SLACK = 0.15
#: Statistical checks use this many standard deviations.
SIGMAS = 4.0


@pytest.fixture(scope='module')
def config():
    return SimConfig.load()


def trace(config, seed, goals):
    out, obs = [], []
    with Simulation(config, seed) as sim:
        for goal in goals:
            sim.set_goal(goal)
            for k in range(3000):
                sim.step()
                if k % 5 == 0:
                    q = sim.pose
                    out.append((sim.time, q.x, q.y, q.yaw, sim.battery.level))
                if sim.arrived:
                    break
        obs = [(o.time, o.room, o.seen) for o in sim.observations]
        return out, obs, sim.human_room


def test_same_seed_same_run(config):
    noisy = config.with_sim(missed_detection=0.3, false_alarm=0.3, encoder_noise=0.01)
    goals = ['R4_look', 'R8_look']
    a, b = trace(noisy, 7, goals), trace(noisy, 7, goals)
    assert a[0] == b[0] and a[1] == b[1] and a[2] == b[2]
    assert len(a[1]) == 2
    rooms = set()
    for seed in range(12):
        with Simulation(config, seed) as sim:
            rooms.add(sim.human_room)
    assert len(rooms) > 1, 'the seed must drive the human placement'


def test_walls_have_door_gaps(config):
    fp = config.floorplan
    walls = wall_segments(fp)
    for room in fp.rooms.values():
        for wall in walls:
            along, across = (room.door[0], room.door[1]) if wall.axis == 'x' else \
                (room.door[1], room.door[0])
            if abs(across - wall.at) < 1e-9:
                assert not (wall.lo - 1e-9 < along < wall.hi + 1e-9), (room.name, wall)


#: A wall contact closer than this (m) counts as touching: bullet also reports points
#: within its contact margin (positive distance); pushing into a wall at full torque
#: shows as ~1e-5 m of penetration, so any negative distance is a touch.
PENETRATION = 0.0


def in_walls(sim):
    walls = set(sim.world.wall_ids)
    return any(c[2] in walls and c[8] < -PENETRATION
               for c in p.getContactPoints(sim.robot.body, physicsClientId=sim.client))


@pytest.mark.parametrize('rooms', [('R1', 'R4', 'R8', 'R2'), ('R3', 'R5', 'R6', 'R7')])
def test_navigation_reaches_every_room(config, rooms):
    fp = config.floorplan
    doors = [r.door for r in fp.rooms.values()]
    with Simulation(config, 0) as sim:
        for room in rooms:
            for goal in (f'{room}_look', 'dock'):
                start = sim.nearest_node
                budget = (fp.distance[start, fp.node(goal)] / config.robot.nav_speed
                          * (1 + TIME_SLACK) + TURN_SLACK)
                sim.battery.level = config.battery.capacity   # navigation only: refill
                sim.set_goal(goal)
                t0, region = sim.time, sim.region
                while not sim.arrived:
                    assert sim.time - t0 < budget, f'{goal} not reached in {budget:.1f} s'
                    sim.step()
                    now = sim.region
                    assert now is not None, f'left the floor plan at {sim.true_pose}'
                    if now != region:
                        gap = min(np.linalg.norm(sim.true_pose.xy - d) for d in doors)
                        assert gap < 0.5 * fp.door_width + DOOR_SLACK, \
                            f'{region} -> {now} away from a door at {sim.true_pose}'
                        region = now
                    assert not in_walls(sim), f'touching a wall at {sim.true_pose}'
                assert np.linalg.norm(sim.true_pose.xy - fp.positions[fp.node(goal)]) < 0.1
                # no faster than top speed allows: physics moved the robot, not a teleport
                assert sim.time - t0 >= (budget - TURN_SLACK) / (1 + TIME_SLACK) \
                    * config.robot.nav_speed / config.robot.max_speed - 1.0
                assert sim.nearest_node == fp.node(goal)


def test_walls_stop_the_robot(config):
    with Simulation(config, 0, start='R1_look', start_yaw=np.pi) as sim:
        for _ in range(int(8.0 / sim.dt)):      # 8 s full speed toward the outline wall
            sim.robot.command(config.robot.max_speed, 0.0)
            p.stepSimulation(physicsClientId=sim.client)
        x = sim.true_pose.x
        assert config.floorplan.wall_thickness / 2 < x < 0.2, x


def test_unknown_goal_is_usage_error(config):
    with Simulation(config, 0) as sim:
        with pytest.raises(UsageError, match='R9_look'):
            sim.set_goal('R9_look')
        assert sim.goal_from_xy([9.3, 5.3]) == config.floorplan.node('R4_look')


def test_battery_round_trips_never_empty(config):
    fp, b = config.floorplan, config.battery
    with Simulation(config, 0) as sim:
        for room in ('R1', 'R4', 'R8'):
            start, lowest = sim.battery.level, sim.battery.level
            t0, d0 = sim.time, sim.battery.driven
            for goal in (f'{room}_look', 'dock'):
                sim.set_goal(goal)
                while not sim.arrived:
                    sim.step()
                    lowest = min(lowest, sim.battery.level)
            drop = start - sim.battery.level
            model = (b.drain_per_metre * 2 * fp.distance[fp.node('dock'), fp.node(f'{room}_look')]
                     + b.drain_per_second * (sim.time - t0))
            assert drop == pytest.approx(model, rel=BATTERY_TOLERANCE), room
            driven = sim.battery.driven - d0
            assert drop == pytest.approx(b.drain_per_metre * driven
                                         + b.drain_per_second * (sim.time - t0), rel=0.02)
            assert lowest > 0 and sim.battery.empty_at is None
            # charge on the dock back to full at charge_per_second
            sim.step_for(0.5)
            assert sim.docked and sim.battery.charging
            level, t1 = sim.battery.level, sim.time
            sim.step_for(2.0)
            rate = (sim.battery.level - level) / (sim.time - t1)
            assert rate == pytest.approx(b.charge_per_second, rel=0.02)
            sim.step_for((b.capacity - sim.battery.level) / b.charge_per_second + 1.0)
            assert sim.battery.level == b.capacity


def test_battery_empty_is_recorded_and_stops_the_robot(config):
    with Simulation(config, 0) as sim:
        sim.battery.level = 5.0     # about 0.7 m: empties in the corridor, off the dock
        assert sim.run_to_goal('R1_look', 60.0) is None
        assert sim.battery.level == 0.0 and sim.battery.empty_at is not None
        where = sim.true_pose.xy
        assert np.linalg.norm(where - config.floorplan.dock) > config.sim.dock_radius
        sim.step_for(5.0)
        assert np.linalg.norm(sim.true_pose.xy - where) < 0.01 and sim.battery.level == 0.0


def test_human_visible_only_from_its_room(config):
    fp = config.floorplan
    with Simulation(config, 0) as sim:
        for room in config.candidate_rooms:
            sim.human.place(room)
            for other in fp.rooms:
                look = fp.positions[fp.node(f'{other}_look')]
                assert sim.sensor.visible(look, sim.human) == (other == room), (room, other)
            for name in fp.node_names:
                if name == 'dock' or name.endswith('_corridor'):
                    assert not sim.sensor.visible(fp.positions[fp.node(name)], sim.human)
        # walls block rays (not only the same-room rule): dock -> R4 spot hits a wall first
        sim.human.place('R4')
        hit = p.rayTest([*fp.dock, 0.18], [*config.spots['R4'], 0.18],
                        physicsClientId=sim.client)[0]
        assert hit[0] in sim.world.wall_ids


def test_range_limit(config):
    with Simulation(config.with_sim(sensing_range=1.0), 0) as sim:
        sim.human.place('R1')
        look = config.floorplan.positions[config.floorplan.node('R1_look')]
        assert not sim.sensor.visible(look, sim.human)


def test_detection_rates(config):
    n, miss, fa = 4000, 0.2, 0.1
    with Simulation(config.with_sim(missed_detection=miss, false_alarm=fa), 3) as sim:
        # one look per round and room: each reads its own common random number
        seen = np.mean([sim.sensor.detect(True, r, 'R1') for r in range(n)])
        alarm = np.mean([sim.sensor.detect(False, r, 'R4') for r in range(n)])
    assert abs(seen - (1 - miss)) < SIGMAS * np.sqrt(miss * (1 - miss) / n)
    assert abs(alarm - fa) < SIGMAS * np.sqrt(fa * (1 - fa) / n)


def test_observation_and_round(config):
    with Simulation(config, 0) as sim:
        sim.human.place('R4')
        sim.run_to_goal('R1_look', 120)
        sim.battery.level = config.battery.capacity   # two rooms per charge: refill
        sim.run_to_goal('R4_look', 120)
        first = sim.pop_observations()
        looks = [(o.room, o.seen, o.visible) for o in first]
        assert looks == [('R1', False, False), ('R4', True, True)]
        assert sim.found and sim.round == 0 and sim.pop_observations() == []
        sim.run_to_goal('dock', 120)
        assert sim.round == 1 and not sim.found


def test_schedule_frequencies(config):
    sched = parse_schedule('[{from_round: 0, p: [0.7, 0.1, 0.2]}, '
                           '{from_round: 600, p: [0.0, 0.3, 0.7]}]', 3)
    assert distribution(sched, 599) == (0.7, 0.1, 0.2) and distribution(sched, 600)[2] == 0.7
    with Simulation(config.with_sim(schedule=sched), 5) as sim:
        rooms = [sim.human.relocate(k) for k in range(1200)]
    for part, q in ((rooms[:600], (0.7, 0.1, 0.2)), (rooms[600:], (0.0, 0.3, 0.7))):
        for room, qj in zip(config.candidate_rooms, q):
            f = part.count(room) / len(part)
            assert abs(f - qj) <= SIGMAS * np.sqrt(qj * (1 - qj) / len(part)) + 1e-12


@pytest.mark.parametrize('bad', ['[{from_round: 0, p: [0.5, 0.5]}]',
                                 '[{from_round: 1, p: [1, 0, 0]}]',
                                 '[{from_round: 0, p: [0.5, 0.6, 0.0]}]', 'x: ['])
def test_bad_schedule(bad):
    with pytest.raises(ConfigError):
        parse_schedule(bad, 3)


def test_substeps_follow_the_odometry_source_unless_set(config):
    """One bullet sub-step with ground-truth odometry, two with wheel encoders (their dead
    reckoning drifts at 50 Hz), and an explicit ``physics_substeps`` wins either way; the
    pybullet client runs what ``substeps`` says."""
    from rsr_ros.sim.config import SUBSTEPS_ENCODERS, SUBSTEPS_TRUTH
    assert config.sim.substeps == SUBSTEPS_TRUTH == 1
    assert config.with_sim(encoder_noise=0.01).sim.substeps == SUBSTEPS_ENCODERS == 2
    assert config.with_sim(physics_substeps=4).sim.substeps == 4
    assert config.with_sim(physics_substeps=3, encoder_noise=0.01).sim.substeps == 3
    for cfg in (config, config.with_sim(encoder_noise=0.01)):
        with Simulation(cfg, 0) as sim:
            got = p.getPhysicsEngineParameters(physicsClientId=sim.client)['numSubSteps']
            assert got == cfg.sim.substeps


def test_a_robot_at_rest_is_not_stepped_until_it_is_commanded_to_move(config, monkeypatch):
    """Standing still (no goal, on the dock), the body comes to rest and physics stops being
    stepped, the simulated time and the battery going on; a goal steps it again."""
    from rsr_ros.sim.simulation import REST_SPEED
    with Simulation(config, 0) as sim:
        for _ in range(100):
            sim.step()
        calls, real = [], p.stepSimulation
        monkeypatch.setattr(p, 'stepSimulation', lambda **kw: (calls.append(1), real(**kw))[1])
        before, t0, level = sim.true_pose, sim.time, sim.battery.level
        for _ in range(100):
            sim.step()
        assert not calls and sim.true_pose == before
        assert abs(sim.velocity[0]) < REST_SPEED and sim.docked
        assert sim.time == pytest.approx(t0 + 100 * sim.dt) and sim.battery.level >= level
        sim.set_goal('R4_look')
        for _ in range(50):
            sim.step()
        assert len(calls) == 50 and sim.true_pose != before
