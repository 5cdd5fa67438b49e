"""sim_node: the pybullet service-robot simulator on ROS 2 (thin adapter over rsr_ros.sim).

Publishes ``/clock`` (simulated time; other nodes run with ``use_sim_time``), ``odom``
(frame ``odom_frame``), ``amcl_pose`` (map frame), ``battery``, ``human_observation``
("ROOM:seen" / "ROOM:not_seen", rsr_ros.runtime.wire), ``human_truth``, ``scan``,
``navigation_status`` (wire.format_navigation_status), ``map`` and markers, and TF when
tf2_msgs is installed; subscribes ``goal`` (PoseStamped in ``map``: the exact point in
planner mode, the nearest FloorPlan waypoint in waypoint mode), ``cmd_vel`` (drives the
robot instead of the navigator while commands keep coming), and ``belief`` /
``active_strategy`` (only to draw them).  The stepping timer runs on the steady wall clock,
never on /clock.  Topics, QoS and parameters are tabled in docs/sim.md.
"""
from __future__ import annotations

import math
import sys
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PoseStamped, PoseWithCovarianceStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import BatteryState, LaserScan
from std_msgs.msg import Float64MultiArray, Int32, String
from visualization_msgs.msg import Marker, MarkerArray

from rsr_ros.errors import ConfigError, UsageError
from rsr_ros.nodes.common import (CLOCK_QOS, declare_parameters, OBSERVATION_QOS, parameter_values,
                                  publisher, spin_main, STATE_QOS, STATE_SUB_QOS, STREAM_QOS,
                                  subscription)
from rsr_ros.nodes.lock_step import Barrier
from rsr_ros.runtime import wire
from rsr_ros.sim import markers
from rsr_ros.sim.config import NAVIGATION_MODES, parse_schedule, SimConfig
from rsr_ros.sim.simulation import Simulation

try:        # TF is optional: tf2_msgs is not among the pip-installable ROS interfaces
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage
except ImportError:
    TFMessage = None

#: Wall seconds between two stepping callbacks.
TICK_S = 0.01
#: At real_time_factor 0, one callback steps for at most this many wall seconds, so
#: subscriptions (goals) and SIGINT are served between batches.
BATCH_WALL_S = 0.02
#: At real_time_factor > 0, at most this many steps per callback (no catch-up spiral).
MAX_STEPS_PER_TICK = 500
#: BatteryState.current (A; ROS: > 0 charging, < 0 discharging): Nav2's docking detects
#: charging by current > charging_threshold (0.5 A by default).
CHARGING_CURRENT_A = 1.0
DISCHARGING_CURRENT_A = -0.5
#: Variance (m², rad²) reported on amcl_pose: the sim localises by ground truth, 1 cm / 0.01 rad.
POSE_VARIANCE, YAW_VARIANCE = 1e-4, 1e-4
#: State markers are rebuilt at most this often (simulated s).
MARKER_PERIOD = 0.5


def _unit(description: str, read_only: bool = False) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, read_only=read_only,
                               floating_point_range=[FloatingPointRange(
                                   from_value=0.0, to_value=1.0, step=0.0)])


#: name → (default, descriptor).  Read-only ones shape the world and are fixed at start.
PARAMETERS = {
    'seed': (0, ParameterDescriptor(description='seed of every random draw', read_only=True)),
    'config': ('', ParameterDescriptor(
        description='path of service_robot.yaml; empty = packaged config', read_only=True)),
    'schedule': ('', ParameterDescriptor(
        description='YAML list of {from_round, p}: true distribution of the human per '
                    'round; empty = uniform', read_only=True)),
    'time_step': (0.02, ParameterDescriptor(
        description='simulated seconds per physics step (0, 0.1]', read_only=True)),
    'real_time_factor': (0.0, ParameterDescriptor(
        description='simulated seconds per wall second; 0 = as fast as possible')),
    'publish_rate': (20.0, ParameterDescriptor(
        description='Hz of simulated time for odom, battery and clock')),
    'missed_detection': (0.05, _unit('P(not seen | human in view)')),
    'false_alarm': (0.02, _unit('P(seen | human not in view)')),
    'sensing_range': (4.0, ParameterDescriptor(description='metres, > 0')),
    'navigation_mode': ('planner', ParameterDescriptor(
        description='planner: plan through free space to the exact goal (Nav2-like); '
                    "waypoints: follow the floor plan's waypoint graph to the goal's "
                    'nearest waypoint', read_only=True)),
    'fail_abort': (0.0, _unit('P(injected abort) per goal, planner mode', read_only=True)),
    'fail_detour': (0.0, _unit('P(injected detour) per goal, planner mode', read_only=True)),
    'fail_stall': (0.0, _unit('P(injected stall) per goal, planner mode', read_only=True)),
    'stall_duration': (5.0, ParameterDescriptor(
        description='simulated seconds an injected stall lasts, >= 0', read_only=True)),
    'scan_rate': (5.0, ParameterDescriptor(
        description="Hz of simulated time of /scan (and of the planner's obstacle "
                    'updates); 0 = no laser', read_only=True)),
    'cmd_vel_timeout': (0.5, ParameterDescriptor(
        description='simulated seconds a cmd_vel message drives the robot; then the '
                    'navigator takes over again')),
    'odom_frame': ('odom', ParameterDescriptor(
        description='frame_id of odom (REP 105: odom; map for a consumer that needs a '
                    'map-frame Odometry)', read_only=True)),
    'wait_for_subscribers': ('', ParameterDescriptor(
        description='"topic:count,..." — hold simulated time at 0 (publishing only /clock) '
                    'until each topic has that many subscribers in the graph, so a recorder '
                    'sees the run from its first message; empty = start at once',
        read_only=True)),
    'lock_step': (False, ParameterDescriptor(
        description='step on only when switcher_node and belief_node have acknowledged '
                    'the last outputs on /lock_step (decisions independent of CPU load; '
                    'real_time_factor is then ignored: as fast as the loop consumes)',
        read_only=True)),
}


def parse_waits(text: str) -> list[tuple[str, int]]:
    """``"/odom:2,/decision:1"`` → [('/odom', 2), ('/decision', 1)]; ConfigError if malformed."""
    waits = []
    for item in filter(None, (x.strip() for x in text.split(','))):
        topic, _, count = item.rpartition(':')
        if not topic or not count.isdigit():
            raise ConfigError(f'wait_for_subscribers: {item!r} is not "topic:count"')
        waits.append((topic, int(count)))
    return waits


def check_parameters(values: dict) -> None:
    """Raise ConfigError naming the parameter when ``values`` are out of range (the schedule
    needs the candidate rooms: it is checked by make_sim and the on-set callback)."""
    rtf, rate = values['real_time_factor'], values['publish_rate']
    if not (0.0 <= rtf < math.inf):
        raise ConfigError(f'real_time_factor must be a finite number >= 0, got {rtf!r}')
    if not (0.0 < rate < math.inf):
        raise ConfigError(f'publish_rate must be a finite number > 0 Hz, got {rate!r}')
    for name in ('missed_detection', 'false_alarm'):
        if not 0.0 <= values[name] <= 1.0:
            raise ConfigError(f'{name} must be a probability in [0, 1], got {values[name]!r}')
    if not values['sensing_range'] > 0.0:
        raise ConfigError(f'sensing_range must be > 0 m, got {values["sensing_range"]!r}')
    if values['navigation_mode'] not in NAVIGATION_MODES:
        raise ConfigError(f'navigation_mode must be one of {NAVIGATION_MODES}, got '
                          f'{values["navigation_mode"]!r}')
    if not 0.0 < values['cmd_vel_timeout'] < math.inf:
        raise ConfigError(f'cmd_vel_timeout must be a finite number > 0 s, got '
                          f'{values["cmd_vel_timeout"]!r}')
    if not values['odom_frame'].strip():
        raise ConfigError('odom_frame must not be empty')
    parse_waits(values['wait_for_subscribers'])


def stamp(seconds: float) -> Time:
    sec = int(math.floor(seconds))
    return Time(sec=sec, nanosec=min(999_999_999, int(round((seconds - sec) * 1e9))))


def make_sim(values: dict) -> Simulation:
    """The core simulator from node parameters (ConfigError names a bad one)."""
    cfg = SimConfig.load(values['config'] or None, time_step=values['time_step'],
                         missed_detection=values['missed_detection'],
                         false_alarm=values['false_alarm'],
                         sensing_range=values['sensing_range'],
                         navigation=values['navigation_mode'],
                         fail_abort=values['fail_abort'], fail_detour=values['fail_detour'],
                         fail_stall=values['fail_stall'],
                         stall_duration=values['stall_duration'],
                         scan_rate=values['scan_rate'])
    if values['schedule']:
        cfg = cfg.with_sim(schedule=values['schedule'])
    return Simulation(cfg, values['seed'])


class SimNode(Node):
    """Steps a rsr_ros.sim.Simulation and publishes its state; goals in, robot moves."""

    def __init__(self, **kwargs):
        super().__init__('sim_node', **kwargs)
        declare_parameters(self, PARAMETERS)
        values = self._values()
        check_parameters(values)
        self.sim = make_sim(values)
        self.rtf, self.period = values['real_time_factor'], 1.0 / values['publish_rate']
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        # every endpoint's QoS may be overridden by parameters (docs/sim.md)

        def pub(kind, topic, qos):
            return publisher(self, kind, topic, qos)

        def sub(kind, topic, callback, qos):
            return subscription(self, kind, topic, callback, qos)
        self._clock_pub = pub(ClockMsg, '/clock', CLOCK_QOS)
        self._odom_pub = pub(Odometry, 'odom', STREAM_QOS)
        self._battery_pub = pub(BatteryState, 'battery_state', STREAM_QOS)
        self._obs_pub = pub(String, 'human_observation', OBSERVATION_QOS)
        self._truth_pub = pub(String, 'human_truth', STATE_QOS)
        sub(PoseStamped, 'goal_pose', self._on_goal, STATE_SUB_QOS)
        self._goal_xy = None            # the last goal taken: a re-sent equal one is a no-op
        self._amcl_pub = pub(PoseWithCovarianceStamped, 'amcl_pose', STATE_QOS)
        self._scan_pub = pub(LaserScan, 'scan', STREAM_QOS)
        self._nav_pub = pub(String, wire.NAVIGATION_STATUS_TOPIC, OBSERVATION_QOS)
        self._map_pub = pub(OccupancyGrid, 'map', STATE_QOS)
        self._static_markers_pub = pub(MarkerArray, 'map_markers', STATE_QOS)
        self._markers_pub = pub(MarkerArray, 'markers', STATE_QOS)
        self._tf_pub = self._tf_static_pub = None
        if TFMessage is not None:
            self._tf_pub = pub(TFMessage, '/tf', STREAM_QOS)
            self._tf_static_pub = pub(TFMessage, '/tf_static', STATE_QOS)
        sub(Twist, 'cmd_vel', self._on_cmd_vel, qos_profile_sensor_data)
        sub(Float64MultiArray, 'belief', self._on_belief, STREAM_QOS)
        sub(Int32, 'active_strategy', self._on_strategy, STREAM_QOS)
        self.odom_frame = values['odom_frame']
        self.cmd_vel_timeout = values['cmd_vel_timeout']
        self._belief: dict | None = None
        self._strategy: str | None = None
        self._markers_shown = None
        self._markers_t = -math.inf
        self._last_scan = None
        self._publish_map()
        self._next_publish = 0.0
        self._truth = None
        self._anchor = (time.monotonic(), self.sim.time)
        self._warned_empty = False
        self._waits = parse_waits(values['wait_for_subscribers'])
        #: for the lock-step barrier: the last reading's stamp (ns), observations sent
        self._sent = {'stamp': None, 'observation': 0}
        self._lock = Barrier(self, self._lock_tick, self._sent) if values['lock_step'] else None
        self._starting = bool(self._waits) or self._lock is not None
        self._outputs_due = False
        self._timer = self.create_timer(TICK_S, self._tick,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        if not self._starting:
            self._publish_state()
        self.get_logger().info(
            f'sim_node ready: seed {values["seed"]}, dt {self.sim.dt} s, '
            f'real_time_factor {self.rtf or "max"}, human in {self.sim.human_room}')

    # -- parameters ---------------------------------------------------------------------
    def _values(self, overrides=()) -> dict:
        values = parameter_values(self, PARAMETERS, overrides)
        return values

    def _validate(self, parameters) -> SetParametersResult:
        """On-set callback: reject out-of-range values with a reason naming the parameter."""
        try:
            values = self._values(parameters)
            check_parameters(values)
            if values['schedule']:
                parse_schedule(values['schedule'], len(self.sim.config.candidate_rooms))
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply(self, parameters) -> None:
        values = self._values()
        self.rtf, self.period = values['real_time_factor'], 1.0 / values['publish_rate']
        self._anchor = (time.monotonic(), self.sim.time)
        s = self.sim.sensor
        s.missed, s.false_alarm = values['missed_detection'], values['false_alarm']
        s.range = values['sensing_range']
        self.cmd_vel_timeout = values['cmd_vel_timeout']

    # -- data flow ----------------------------------------------------------------------
    def _on_goal(self, msg: PoseStamped) -> None:
        if msg.header.frame_id not in ('map', ''):
            self.get_logger().warning(f'ignoring goal in frame {msg.header.frame_id!r}: '
                                      'expected map', throttle_duration_sec=5.0)
            return
        xy = [msg.pose.position.x, msg.pose.position.y]
        if not all(math.isfinite(v) for v in xy):
            self.get_logger().warning(f'ignoring goal at non-finite position {xy}')
            return
        if xy == self._goal_xy and self.sim.nav_status != 'aborted':
            return                      # the switcher re-sent its goal: keep driving
        self._goal_xy = xy
        if self.sim.planner_mode:
            events = len(self.sim.nav_events)
            self.sim.set_goal_xy(xy)
            if len(self.sim.nav_events) > events:     # not a re-sent active goal
                self.get_logger().info(f'goal ({xy[0]:.2f}, {xy[1]:.2f}): '
                                       f'{self.sim.nav_status}')
            return
        node = self.sim.goal_from_xy(xy)
        try:
            self.sim.set_goal(node)
        except (UsageError, ValueError) as exc:
            self.get_logger().warning(f'ignoring goal: {exc}')
            return
        self.get_logger().info(f'goal {self.sim.fp.node_names[node]}')

    def _on_cmd_vel(self, msg: Twist) -> None:
        v, w = msg.linear.x, msg.angular.z
        if not (math.isfinite(v) and math.isfinite(w)):
            self.get_logger().warning('ignoring non-finite cmd_vel', throttle_duration_sec=5.0)
            return
        self.sim.drive(v, w, self.cmd_vel_timeout)

    def _on_belief(self, msg: Float64MultiArray) -> None:
        try:
            self._belief = wire.decode_belief(msg)
        except wire.BeliefError as exc:
            self.get_logger().warning(f'not drawing belief: {exc}', throttle_duration_sec=5.0)

    def _on_strategy(self, msg: Int32) -> None:
        self._strategy = f'ρ{msg.data}'

    def _tick(self) -> None:
        """Step the simulation (as fast as possible, or to keep real_time_factor)."""
        if self._starting:
            self._waits = [(t, k) for t, k in self._waits if self._subscribers(t) < k]
            self._clock_pub.publish(ClockMsg(clock=stamp(self.sim.time)))
            if self._waits or (self._lock is not None
                               and set(self._lock.acks) < set(wire.LOCK_STEP_NODES)):
                return
            self.get_logger().info('all awaited subscribers present: starting')
            self._starting = False
            self._anchor = (time.monotonic(), self.sim.time)
            self._publish_state()
        if self._lock is not None:
            self._lock_tick()
            return
        now = time.monotonic()
        if self.rtf > 0.0:
            target = self._anchor[1] + self.rtf * (now - self._anchor[0])
            for _ in range(MAX_STEPS_PER_TICK):
                if self.sim.time + 0.5 * self.sim.dt > target:
                    break
                self._step()
        else:
            deadline = now + BATCH_WALL_S
            while time.monotonic() < deadline:
                self._step()
        self._clock_pub.publish(ClockMsg(clock=stamp(self.sim.time)))

    def _step(self) -> None:
        self.sim.step()
        rooms = self.sim.config.candidate_rooms
        for obs in self.sim.pop_observations():
            if obs.room in rooms:    # belief_node knows the candidate rooms only
                self._sent['observation'] += 1
                self._obs_pub.publish(String(data=wire.format_stamped_observation(
                    obs.room, obs.seen, self.sim.time)))
        if self._lock is None:
            self._publish_outputs()

    def _subscribers(self, topic: str) -> int:
        """Subscriptions matched to this node's publisher of ``topic`` (what will really
        receive the next message), else the graph's count for the topic."""
        for pub in self.publishers:
            if pub.topic_name == topic:
                return pub.get_subscription_count()
        return self.count_subscribers(topic)

    def _lock_tick(self) -> None:
        """Lock-step: the next phase (a physics step with its observations, then the
        step's other outputs) whenever every consumer acknowledged the last one."""
        for _ in range(MAX_STEPS_PER_TICK):
            if self._starting:
                return
            if not self._lock.ready():
                if self._lock.resend_due():
                    self._publish_state()       # the same reading again (best effort)
                return
            if self._outputs_due:
                self._outputs_due = False
                self._publish_outputs()
            else:
                self._step()
                self._outputs_due = True

    def _publish_outputs(self) -> None:
        """A step's outputs after its observations: navigation events, scan, state."""
        for ev in self.sim.pop_nav_events():
            self._nav_pub.publish(String(data=wire.format_navigation_status(
                ev.time, ev.goal, ev.status, ev.reason)))
            if ev.status == 'aborted':
                self.get_logger().warning(f'navigation aborted: {ev.reason}')
        if self.sim.scan is not None and self.sim.scan is not self._last_scan:
            self._last_scan = self.sim.scan
            self._publish_scan(self.sim.scan)
        if self.sim.time + 1e-9 >= self._next_publish:
            self._next_publish = self.sim.time + self.period
            self._clock_pub.publish(ClockMsg(clock=stamp(self.sim.time)))
            self._publish_state()

    def _publish_state(self) -> None:
        sim, t = self.sim, stamp(self.sim.time)
        self._sent['stamp'] = t.sec * 1_000_000_000 + t.nanosec
        pose, (v, w) = sim.pose, sim.velocity
        odom = Odometry()
        odom.header.stamp, odom.child_frame_id = t, 'base_link'
        odom.header.frame_id = self.odom_frame
        odom.pose.pose.position.x, odom.pose.pose.position.y = pose.x, pose.y
        odom.pose.pose.orientation.z = math.sin(0.5 * pose.yaw)
        odom.pose.pose.orientation.w = math.cos(0.5 * pose.yaw)
        odom.twist.twist.linear.x, odom.twist.twist.angular.z = float(v), float(w)
        self._odom_pub.publish(odom)
        truth = sim.true_pose
        amcl = PoseWithCovarianceStamped()
        amcl.header.stamp, amcl.header.frame_id = t, 'map'
        amcl.pose.pose.position.x, amcl.pose.pose.position.y = truth.x, truth.y
        amcl.pose.pose.orientation.z = math.sin(0.5 * truth.yaw)
        amcl.pose.pose.orientation.w = math.cos(0.5 * truth.yaw)
        cov = [0.0] * 36
        cov[0] = cov[7] = POSE_VARIANCE
        cov[35] = YAW_VARIANCE
        amcl.pose.covariance = cov
        self._amcl_pub.publish(amcl)
        if self._tf_pub is not None:
            self._publish_tf(t, pose, truth)
        self._publish_markers()
        bat = sim.battery
        msg = BatteryState()
        msg.header.stamp, msg.header.frame_id = t, 'base_link'
        msg.percentage = float(bat.fraction)
        msg.present = True
        msg.power_supply_technology = BatteryState.POWER_SUPPLY_TECHNOLOGY_LION
        msg.power_supply_health = (BatteryState.POWER_SUPPLY_HEALTH_DEAD if bat.empty_at
                                   is not None else BatteryState.POWER_SUPPLY_HEALTH_GOOD)
        if bat.charging:
            msg.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_CHARGING
        elif sim.docked:
            msg.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_FULL
        else:
            msg.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_DISCHARGING
        for field in ('voltage', 'charge', 'capacity', 'design_capacity', 'temperature'):
            setattr(msg, field, math.nan)
        msg.current = CHARGING_CURRENT_A if bat.charging else DISCHARGING_CURRENT_A
        self._battery_pub.publish(msg)
        if bat.empty_at is not None and not self._warned_empty:
            self._warned_empty = True
            self.get_logger().error(f'battery empty at t = {bat.empty_at:.2f} s: '
                                    'mission violated (G battery > 0)')
        if sim.human_room != self._truth:
            self._truth = sim.human_room
            self._truth_pub.publish(String(data=self._truth))

    # -- something to see -----------------------------------------------------------------
    def _publish_map(self) -> None:
        grid = self.sim.grid.grid_fields()
        msg = OccupancyGrid()
        msg.header.stamp, msg.header.frame_id = stamp(self.sim.time), 'map'
        info = grid['info']
        msg.info.resolution = float(info['resolution'])
        msg.info.width, msg.info.height = info['width'], info['height']
        msg.info.origin.position.x = info['origin']['position']['x']
        msg.info.origin.position.y = info['origin']['position']['y']
        msg.info.origin.orientation.w = 1.0
        msg.data = grid['data']
        self._map_pub.publish(msg)
        self._static_markers_pub.publish(marker_array(markers.static_markers(self.sim.fp,
                                                                             self.sim.time)))

    def _publish_scan(self, scan) -> None:
        msg = LaserScan()
        msg.header.stamp, msg.header.frame_id = stamp(scan.time), 'base_link'
        msg.angle_min = float(scan.angle_min)
        msg.angle_increment = float(scan.angle_increment)
        msg.angle_max = float(scan.angle_min + scan.angle_increment * (len(scan.ranges) - 1))
        msg.scan_time = float(1.0 / self.sim.config.sim.scan_rate)
        msg.range_min, msg.range_max = float(self.sim.lidar.start), float(scan.range_max)
        msg.ranges = [float(r) for r in scan.ranges]
        self._scan_pub.publish(msg)

    def _publish_tf(self, t, pose, truth) -> None:
        """odom→base_link (odometry) and map→odom (truth ∘ odometry⁻¹) on /tf."""
        dyaw = truth.yaw - pose.yaw
        c, s = math.cos(dyaw), math.sin(dyaw)
        ox, oy = truth.x - (c * pose.x - s * pose.y), truth.y - (s * pose.x + c * pose.y)
        out = []
        for parent, child, x, y, yaw in (('map', self.odom_frame, ox, oy, dyaw),
                                         (self.odom_frame, 'base_link', pose.x, pose.y,
                                          pose.yaw)):
            if parent == child:
                continue
            tf = TransformStamped()
            tf.header.stamp, tf.header.frame_id, tf.child_frame_id = t, parent, child
            tf.transform.translation.x, tf.transform.translation.y = float(x), float(y)
            tf.transform.rotation.z = math.sin(0.5 * yaw)
            tf.transform.rotation.w = math.cos(0.5 * yaw)
            out.append(tf)
        self._tf_pub.publish(TFMessage(transforms=out))

    def _publish_markers(self) -> None:
        """The state markers, when what they show changed (at most every MARKER_PERIOD)."""
        sim = self.sim
        goal = sim.goal_xy
        path = sim.navigator.points if sim.planner_mode and sim.nav_status == 'active' else []
        key = (None if goal is None else tuple(round(float(v), 3) for v in goal), sim.nav_status,
               len(path), tuple(sorted((self._belief or {}).items())), self._strategy)
        if key == self._markers_shown or sim.time < self._markers_t + MARKER_PERIOD:
            return
        self._markers_shown, self._markers_t = key, sim.time
        shown = goal if sim.nav_status == 'active' else None
        self._markers_pub.publish(marker_array(markers.state_markers(
            sim.fp, sim.time, shown, path, self._belief, self._strategy)))

    def destroy_node(self):
        self.sim.close()
        return super().destroy_node()


def marker_array(dicts) -> MarkerArray:
    """A MarkerArray message from rsr_ros.sim.markers' dicts."""
    out = MarkerArray()
    for d in dicts:
        m = Marker()
        m.header.stamp = Time(**d['header']['stamp'])
        m.header.frame_id = d['header']['frame_id']
        m.ns, m.id, m.type, m.action, m.text = d['ns'], d['id'], d['type'], d['action'], d['text']
        pos = d['pose']['position']
        m.pose.position.x, m.pose.position.y, m.pose.position.z = pos['x'], pos['y'], pos['z']
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = (d['scale'][k] for k in 'xyz')
        m.color.r, m.color.g, m.color.b, m.color.a = (d['color'][k] for k in 'rgba')
        m.points = [Point(**q) for q in d['points']]
        out.markers.append(m)
    return out


def main(args=None) -> int:
    """Entry point ``sim_node``: spin until SIGINT or shutdown; 2 on bad parameters."""
    return spin_main('sim_node', SimNode, args)


if __name__ == '__main__':
    sys.exit(main())
