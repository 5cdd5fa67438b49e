"""The simulator as a navigation test bed: planner, cmd_vel, injected failures, laser, map."""
import json
import math
import os

import numpy as np
import pybullet as p
import pytest

from rsr_ros.apps.loop import launcher, record
from rsr_ros.domains.config import config_dir
from rsr_ros.errors import ConfigError
from rsr_ros.logs import msgdefs
from rsr_ros.runtime import wire
from rsr_ros.sim import markers
from rsr_ros.sim.config import SimConfig
from rsr_ros.sim.failures import draw, FailureRates
from rsr_ros.sim.mapgrid import OccupancyMap, OCCUPIED
from rsr_ros.sim.pathnav import polyline_length
from rsr_ros.sim.planner import GridPlanner, HARD_MARGIN
from rsr_ros.sim.scan import Scan
from rsr_ros.sim.simulation import DECISION_TOLERANCE, Simulation

#: Nav2's default xy_goal_tolerance (m): the planner mode must end at least this close.
XY_GOAL_TOLERANCE = 0.25
#: A robot touching a wall shows as a contact at negative distance (see test_sim.in_walls).
PENETRATION = 0.0


@pytest.fixture(scope='module')
def config():
    return SimConfig.load().with_sim(navigation='planner')


def decision_points(fp):
    return ['dock'] + [f'{r}_look' for r in fp.rooms]


def touching(sim, bodies):
    return any(c[2] in bodies and c[8] < -PENETRATION
               for c in p.getContactPoints(sim.robot.body, physicsClientId=sim.client))


def test_plans_between_all_decision_points_keep_clear_of_walls(config):
    fp = config.floorplan
    grid = OccupancyMap(fp)
    planner = GridPlanner(grid, config.robot.radius)
    names = decision_points(fp)
    for a in names:
        for b in names:
            if a == b:
                continue
            start, goal = fp.positions[fp.node(a)], fp.positions[fp.node(b)]
            path = planner.plan(start, goal)
            assert path is not None, (a, b)
            assert np.allclose(path[0], start) and np.allclose(path[-1], goal)
            pts = np.concatenate([np.linspace(u, v, 60) for u, v in zip(path, path[1:])])
            # exact distance to the wall boxes, not the grid's cell value
            assert grid.wall_clearance(pts).min() >= config.robot.radius + HARD_MARGIN - 0.04, \
                (a, b)
            graph = fp.distance[fp.node(a), fp.node(b)]
            assert polyline_length(path) <= graph + 1e-6, (a, b)   # cuts the graph's corners


def test_planner_tour_reaches_every_look_pose_and_the_dock(config):
    fp = config.floorplan
    tour = decision_points(fp)[1:] + ['dock']
    with Simulation(config, seed=3) as sim:
        walls = set(sim.world.wall_ids)
        for goal in tour:
            sim.battery.level = config.battery.capacity      # navigation only
            sim.set_goal(goal)
            t0 = sim.time
            while not sim.arrived:
                sim.step()
                assert not touching(sim, walls), (goal, sim.true_pose)
                assert sim.time - t0 < 120.0, goal
            err = float(np.hypot(*(sim.true_pose.xy - fp.positions[fp.node(goal)])))
            assert err <= XY_GOAL_TOLERANCE, (goal, err)
            assert sim.nav_status == 'succeeded'
        rooms = [o.room for o in sim.observations]
        assert rooms == list(fp.rooms)          # one look per room, in tour order
        events = sim.pop_nav_events()
        assert [e.status for e in events] == ['active', 'succeeded'] * len(tour)
        assert sim.round == (1 if any(o.seen for o in sim.observations) else 0)


def test_replans_around_an_unmapped_obstacle_and_aborts_when_walled_in(config):
    scanning = config.with_sim(scan_rate=5.0)
    with Simulation(scanning, seed=0) as sim:
        c = {'physicsClientId': sim.client}
        # a box on the corridor's centre line between R3's and R4's doors
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.15, 0.15, 0.25], **c)
        box = p.createMultiBody(0, shape, basePosition=[8.9, 3.05, 0.25], **c)
        sim.set_goal('R5_look')
        while not sim.arrived and sim.nav_status != 'aborted' and sim.time < 150.0:
            sim.step()
            assert not touching(sim, {box}), sim.true_pose
        assert sim.nav_status == 'succeeded'
        assert sim.navigator.total_replans >= 1
        assert sim.navigator.planner.grid.obstacles.size > 0
        # now close the corridor completely east of the robot and drive back past it
        wall = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.1, 0.5, 0.25], **c)
        p.createMultiBody(0, wall, basePosition=[9.3, 3.0, 0.25], **c)
        sim.set_goal('dock')
        while sim.nav_status == 'active' and sim.time < 300.0:
            sim.step()
        assert sim.nav_status == 'aborted'
        assert sim.pop_nav_events()[-1].reason


def test_laser_marks_are_cleared_when_rays_pass_them(config):
    with Simulation(config, seed=0) as sim:
        nav = sim.navigator
        n = 360
        ranges = np.full(n, np.inf)
        ranges[n // 2] = 1.0            # angle 0 from the dock, heading 0: a hit at (8, 3)
        seen = Scan(0.0, (7.0, 3.0, 0.0), -math.pi, 2 * math.pi / n, ranges, 3.5)
        assert nav.observe(seen, (7.0, 3.0), 0.0)
        assert len(nav.grid.obstacles) == 1
        assert nav.grid.clearance_at([8.0, 3.0]) < 0.05
        empty = Scan(0.2, (7.0, 3.0, 0.0), -math.pi, 2 * math.pi / n, np.full(n, np.inf), 3.5)
        assert nav.observe(empty, (7.0, 3.0), 0.2)
        assert len(nav.grid.obstacles) == 0
        assert nav.grid.clearance_at([8.0, 3.0]) > 0.4


def test_cmd_vel_drives_the_robot_and_the_navigator_resumes(config):
    with Simulation(config, seed=0) as sim:
        x0 = sim.true_pose.x
        sim.drive(0.2, 0.0, hold=1.0)
        sim.step_for(1.0)
        assert sim.true_pose.x - x0 > 0.12
        sim.drive(0.0, 1.0, hold=1.0)
        yaw0 = sim.true_pose.yaw
        sim.step_for(1.0)
        assert 0.6 < sim.true_pose.yaw - yaw0 < 1.3
        sim.set_goal('dock')        # the navigator drives back once commands stop
        sim.drive(0.0, 0.0, hold=2.0)
        sim.step_for(2.0)
        assert sim.nav_status == 'active'
        while not sim.arrived and sim.time < 60.0:
            sim.step()
        assert sim.nav_status == 'succeeded'
        assert np.hypot(*(sim.true_pose.xy - config.floorplan.dock)) <= XY_GOAL_TOLERANCE


def test_cmd_vel_rest_at_a_look_pose_is_an_observation(config):
    fp = config.floorplan
    look = fp.positions[fp.node('R3_look')]
    with Simulation(config, seed=0, start='R3_door', start_yaw=math.pi / 2) as sim:
        dist = float(np.hypot(*(look - sim.true_pose.xy)))
        sim.drive(0.2, 0.0, hold=dist / 0.2)
        sim.step_for(dist / 0.2)
        sim.drive(0.0, 0.0, hold=1.0)
        sim.step_for(1.0)
        assert np.hypot(*(sim.true_pose.xy - look)) <= DECISION_TOLERANCE
        assert [o.room for o in sim.observations] == ['R3']
        sim.drive(0.0, 0.0, hold=1.0)          # resting on: still one look
        sim.step_for(1.0)
        assert len(sim.observations) == 1


def failure_run(config, seed, goals=('R4_look', 'dock', 'R8_look', 'dock')):
    with Simulation(config, seed) as sim:
        out = []
        for goal in goals:
            sim.set_goal(goal)
            while sim.nav_status == 'active' and sim.time < 600.0:
                sim.step()
            out.append((sim.navigator.failure.kind, sim.nav_status, round(sim.time, 2),
                        tuple(np.round(sim.true_pose.xy, 4))))
        return out


def test_failure_injection_is_seeded_and_reproducible(config):
    mixed = config.with_sim(fail_abort=0.3, fail_detour=0.3, fail_stall=0.3,
                            stall_duration=3.0)
    goals = ('R4_look', 'dock')
    a, b = failure_run(mixed, 5, goals), failure_run(mixed, 5, goals)
    assert a == b
    kinds = [draw(mixed.sim.failures, np.random.default_rng(k)).kind for k in range(400)]
    for kind in ('abort', 'detour', 'stall', 'none'):
        share = kinds.count(kind) / len(kinds)
        assert abs(share - (0.1 if kind == 'none' else 0.3)) < 4 * math.sqrt(0.3 * 0.7 / 400)


def test_each_failure_kind_does_what_it_says(config):
    base = failure_run(config, 0, ('R4_look',))[0]
    assert base[:2] == ('none', 'succeeded')
    abort = failure_run(config.with_sim(fail_abort=1.0), 0, ('R4_look',))[0]
    assert abort[:2] == ('abort', 'aborted') and abort[2] < base[2]
    stall = failure_run(config.with_sim(fail_stall=1.0, stall_duration=4.0), 0,
                        ('R4_look',))[0]
    assert stall[:2] == ('stall', 'succeeded') and stall[2] >= base[2] + 4.0 - 0.5
    with Simulation(config.with_sim(fail_detour=1.0), 0) as sim:
        plain = polyline_length(sim.navigator.planner.plan(sim.pose.xy, sim.fp.positions[
            sim.fp.node('R4_look')]))
        sim.set_goal('R4_look')
        assert polyline_length(sim.navigator.points) > plain + 0.5
        while sim.nav_status == 'active':
            sim.step()
        assert sim.nav_status == 'succeeded'
        assert np.hypot(*(sim.true_pose.xy - sim.fp.positions[sim.fp.node('R4_look')])) \
            <= XY_GOAL_TOLERANCE


def test_a_resent_goal_keeps_its_plan_and_an_aborted_one_is_retried(config):
    look = config.floorplan.positions[config.floorplan.node('R4_look')]
    with Simulation(config.with_sim(fail_abort=0.5), seed=2) as sim:
        kinds = []
        for _ in range(6):                        # until an abort (seeded: reproducible)
            sim.set_goal_xy(look)
            sim.step_for(1.0)
            first = sim.navigator.failure
            sim.set_goal_xy(look)                 # re-sent while active: nothing changes
            assert sim.navigator.failure is first and sim.nav_status == 'active'
            while sim.nav_status == 'active':
                sim.step()
            kinds.append(first.kind)
            if sim.nav_status == 'aborted':
                break
            sim.set_goal('dock')
            while sim.nav_status == 'active':
                sim.step()
        assert kinds[-1] == 'abort'
        sim.set_goal_xy(look)                     # the switcher re-sends after an abort
        assert sim.nav_status == 'active' and sim.navigator.failure is not first


def test_bad_failure_and_mode_parameters_are_rejected(config):
    with pytest.raises(ConfigError, match='fail_abort'):
        config.with_sim(fail_abort=1.5)
    with pytest.raises(ConfigError, match='<= 1'):
        config.with_sim(fail_abort=0.6, fail_stall=0.6)
    with pytest.raises(ConfigError, match='navigation'):
        config.with_sim(navigation='teleport')
    with pytest.raises(ConfigError, match='planner'):
        config.with_sim(navigation='waypoints', fail_abort=0.1)
    assert FailureRates().validate().enabled is False


def test_map_grid_shape_and_cells(config):
    fp = config.floorplan
    grid = OccupancyMap(fp)
    fields = grid.grid_fields()
    info = fields['info']
    assert len(fields['data']) == info['width'] * info['height']
    assert info['width'] * info['resolution'] >= fp.size[0]
    occ = np.array(fields['data']).reshape(info['height'], info['width'])

    def at(x, y):
        row, col = grid.cell([x, y])
        return occ[row, col]
    assert at(*fp.dock) == 0 and at(3.0, 1.0) == OCCUPIED       # dock free, R1's east wall
    assert at(*fp.rooms['R4'].door) == 0                           # door gap free
    assert at(6.0, 0.0) == OCCUPIED                                # outline


def test_laser_scan_shape_and_ranges(config):
    with Simulation(config.with_sim(scan_rate=5.0), seed=0) as sim:
        sim.step()
        scan = sim.scan
        assert scan is not None and len(scan.ranges) == 360
        assert scan.angles[0] == -math.pi and scan.angle_increment == pytest.approx(
            2 * math.pi / 360)
        yaw = sim.true_pose.yaw
        north = int(round((math.pi / 2 - yaw - scan.angle_min) / scan.angle_increment))
        assert scan.ranges[north] == pytest.approx(0.45, abs=0.02)   # corridor wall y = 3.45
        west = int(round((math.pi - yaw - scan.angle_min) / scan.angle_increment)) % 360
        assert not np.isfinite(scan.ranges[west])                    # 4 m of corridor > 3.5
        pts = scan.points()
        assert len(pts) == int(np.isfinite(scan.ranges).sum())
        first = scan.time
        sim.step_for(1.0)
        assert sim.scan.time == pytest.approx(first + 1.0)


def test_navigation_status_wire_format():
    text = wire.format_navigation_status(12.5, (9.4, 5.4), 'aborted', 'injected abort')
    assert wire.parse_navigation_status(text) == {
        'stamp': 12.5, 'goal': {'x': 9.4, 'y': 5.4}, 'status': 'aborted',
        'reason': 'injected abort'}
    for bad in ('{"status": "lost", "goal": {"x": 1, "y": 2}, "stamp": 0}', '[1]', 'x',
                '{"status": "active", "goal": {"x": true, "y": 2}, "stamp": 0}'):
        with pytest.raises(wire.WireError, match='navigation status'):
            wire.parse_navigation_status(bad)
    with pytest.raises(wire.WireError):
        wire.format_navigation_status(0.0, (0, 0), 'lost')


def layout_topics(layout: dict) -> set:
    """Every topic a Foxglove layout's panels read."""
    topics = set()
    for panel, cfg in layout['configById'].items():
        topics |= set(cfg.get('topics', {}))
        topics |= {p['value'].split('.')[0] for p in cfg.get('paths', [])}
        if 'topicPath' in cfg:
            topics.add(cfg['topicPath'])
    return topics


def panels_in(tree) -> set:
    if isinstance(tree, str):
        return {tree}
    return panels_in(tree['first']) | panels_in(tree['second'])


def test_foxglove_layout_shows_what_the_demo_records():
    with open(os.path.join(config_dir(), 'foxglove_layout.json'), encoding='utf-8') as f:
        layout = json.load(f)
    assert panels_in(layout['layout']) == set(layout['configById'])
    shown = layout_topics(layout)
    wanted = {'/map', '/map_markers', '/markers', '/amcl_pose', '/belief', '/active_strategy',
              '/navigation_status', '/decision'}
    assert wanted <= shown
    assert wanted <= set(launcher.TOPICS)                    # the demo records them
    assert wanted <= set(wire.RECORDED_TOPICS)               # the recorder's default too
    assert {'/map', '/map_markers', '/markers'} <= set(record.TOPICS)   # in-process log too


def test_the_logs_know_the_new_message_definitions():
    for type_name in ('nav_msgs/msg/OccupancyGrid', 'sensor_msgs/msg/LaserScan',
                      'visualization_msgs/msg/MarkerArray', 'geometry_msgs/msg/Twist',
                      'geometry_msgs/msg/PoseWithCovarianceStamped'):
        text = msgdefs.full_definition(type_name)
        stamped = not type_name.endswith('Twist')
        assert text and ('MSG: std_msgs/Header' in text) == stamped, type_name
    # the in-process writer encodes what sim.markers builds
    fp = SimConfig.load().floorplan
    encode = record.encoder('visualization_msgs/msg/MarkerArray')
    assert encode({'markers': markers.state_markers(fp, 1.0, (1.0, 3.0), [(7, 3), (1, 3)],
                                                    {'R1': 0.5}, 'ρ1')})
