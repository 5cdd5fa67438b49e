"""switcher_node: belief and robot state in, the room goal of the active strategy out.

A thin adapter around :class:`rsr_ros.runtime.mission.MissionRuntime` (θ/τ of paper §IV-B plus
game-state tracking): it parses ``belief`` (labelled Float64MultiArray), ``odom``,
``battery`` and ``human_observation``, feeds the runtime, and publishes ``goal``
(PoseStamped in ``map``), ``goal_room``, ``active_strategy`` (1-based), ``bounds``
(Theorem 1 [lower, upper], empty outside every S_i), ``switch_event``, ``decision``
(JSON) and ``/diagnostics`` (the robot contract: battery input, abstraction monitor, safety
alarm; docs/robot_contract.md).  Topics, QoS and parameters are tabled in docs/ros.md.
"""
from __future__ import annotations

from collections import Counter
import json
import math
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.action import ActionClient
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import BatteryState
from std_msgs.msg import Float64MultiArray, Int32, String

from rsr_ros.errors import ConfigError, RsrError
from rsr_ros.nodes.common import (DECISION_QOS, declare_parameters, EVENT_QOS, labelled_array,
                                  OBSERVATION_QOS, parameter_values, publisher, SENSOR_QOS,
                                  spin_main, STATE_QOS, STATE_SUB_QOS, subscription)
from rsr_ros.nodes.goal_output import (ACTION_NAME, ActionGoalOutput, GOAL_ATTEMPTS,
                                       GOAL_OUTPUTS, navigate_to_pose, TopicGoalOutput)
from rsr_ros.nodes.lock_step import Acker
from rsr_ros.runtime import wire
from rsr_ros.runtime.battery import BATTERY_TIMEOUT
from rsr_ros.runtime.mission import ARRIVAL_TOLERANCE, BELIEF_TIMEOUT, MissionRuntime
from rsr_ros.runtime.monitor import BREACH_TOLERANCE

#: Minimum seconds between two warnings of one kind (belief, odom, battery, observation):
#: rclpy's ``throttle_duration_sec`` logging filter, on the steady clock.
WARN_THROTTLE_S = 5.0
#: Seconds (node clock) between belief-timeout checks.
TICK_PERIOD_S = 0.5
#: Where the pose comes from (REP 105): ``amcl`` PoseWithCovarianceStamped on ``amcl_pose``
#: in ``frame_id``; ``odom`` nav_msgs/Odometry on ``odom`` in ``odom_frame`` (moved into
#: ``frame_id`` by the fixed ``map_to_odom`` transform) or already in ``frame_id``; ``map``
#: Odometry on ``odom`` in ``frame_id`` (a map-frame pose source remapped onto ``odom``).
POSE_SOURCES = ('amcl', 'odom', 'map')
#: Seconds (node clock) between two /diagnostics arrays when nothing changed.
DIAGNOSTICS_PERIOD_S = 1.0
#: A navigation_status record is about the current goal when its goal is this close (m).
GOAL_MATCH_M = 1e-6
#: DiagnosticStatus level per runtime level name.
DIAGNOSTIC_LEVELS = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
                     'ERROR': DiagnosticStatus.ERROR}


#: name → (default, descriptor).  ``use_sim_time`` is rclpy's own parameter.
PARAMETERS = {
    'bundle': ('', ParameterDescriptor(
        description='strategy bundle JSON; empty = share/rsr_ros/strategies/service_robot/'
                    'bundle.json (rsr_ros.bundle.format.default_path)', read_only=True)),
    'config': ('', ParameterDescriptor(
        description='domain config service_robot.yaml; empty = the packaged one',
        read_only=True)),
    'belief_timeout': (BELIEF_TIMEOUT, ParameterDescriptor(
        description='s; a belief older than this counts as absent (0 = never)')),
    'arrival_tolerance': (ARRIVAL_TOLERANCE, ParameterDescriptor(
        description='m; the robot is at a waypoint within this distance (> 0)')),
    'battery_timeout': (BATTERY_TIMEOUT, ParameterDescriptor(
        description='s; a battery reading older than this counts as absent (> 0)')),
    'full_reading': (100.0, ParameterDescriptor(
        description='percent a full battery reports (robots that never report 100 %); '
                    'readings at or above it count as full', read_only=True)),
    'breach_tolerance': (BREACH_TOLERANCE, ParameterDescriptor(
        description="percent the measured battery may be below the game's level at a "
                    'completed move (>= 0, below one level)', read_only=True)),
    'restore_on_start': (True, ParameterDescriptor(
        description='a (re)started switcher anchors the game state to the first pose and '
                    'battery reading (nearest waypoint, measured level, knowledge reset) '
                    'unless the robot is docked and full; false: assume the round start',
        read_only=True)),
    'frame_id': ('map', ParameterDescriptor(
        description='frame of the floor plan: goals are stamped with it, poses must be in '
                    'it (or in odom_frame with pose_source odom)')),
    'pose_source': ('amcl', ParameterDescriptor(
        description='amcl: PoseWithCovarianceStamped on amcl_pose (map frame); odom: '
                    'Odometry on odom in odom_frame, map_to_odom applied; map: Odometry on '
                    'odom in frame_id', read_only=True)),
    'odom_frame': ('odom', ParameterDescriptor(
        description='frame of odom poses with pose_source odom (REP 105)', read_only=True)),
    'map_to_odom': ([0.0, 0.0, 0.0], ParameterDescriptor(
        description='[x m, y m, yaw rad]: the fixed pose of odom_frame in frame_id '
                    '(pose_source odom)', read_only=True)),
    'autostart': (True, ParameterDescriptor(
        description='configure and activate at start (as nav2_lifecycle_manager autostart); '
                    'false: wait for lifecycle transitions (ros2 lifecycle set ...)',
        read_only=True)),
    'goal_period': (5.0, ParameterDescriptor(
        description='wall s between re-sends of the current goal (a navigator that missed '
                    'it, a volatile goal_pose subscriber); 0 = only on change, new '
                    'subscribers, aborts and overdue arrivals')),
    'goal_output': ('topic', ParameterDescriptor(
        description='topic: PoseStamped on goal_pose (any navigator); action: Nav2 '
                    'NavigateToPose goals on navigate_to_pose (needs nav2_msgs)',
        read_only=True)),
    'action_server_timeout': (5.0, ParameterDescriptor(
        description='wall s activate waits for the NavigateToPose server (goal_output '
                    'action; 0 = do not wait); a goal waits until the server is there',
        read_only=True)),
    'goal_attempts': (GOAL_ATTEMPTS, ParameterDescriptor(
        description='goals of one room goal that may end aborted or canceled in a row before '
                    'the switcher gives up (ERROR diagnostic, no re-send until the goal '
                    'changes); >= 1', read_only=True)),
    'behavior_tree': ('', ParameterDescriptor(
        description="NavigateToPose goal's behavior_tree (goal_output action); empty = "
                    "bt_navigator's default", read_only=True)),
}


def check_parameters(values: dict) -> None:
    """Raise ConfigError naming the parameter when a value is out of range."""
    t, tol = values['belief_timeout'], values['arrival_tolerance']
    if not 0.0 <= t < math.inf:
        raise ConfigError(f'belief_timeout must be a finite number >= 0 s, got {t!r}')
    if not 0.0 < tol < math.inf:
        raise ConfigError(f'arrival_tolerance must be a finite number > 0 m, got {tol!r}')
    if not 0.0 < values['battery_timeout'] < math.inf:
        raise ConfigError(f'battery_timeout must be a finite number > 0 s, got '
                          f'{values["battery_timeout"]!r}')
    if not 0.0 < values['full_reading'] <= 100.0:
        raise ConfigError(f'full_reading must be in (0, 100] %, got {values["full_reading"]!r}')
    if not 0.0 <= values['breach_tolerance'] < math.inf:
        raise ConfigError(f'breach_tolerance must be a finite number >= 0 %, got '
                          f'{values["breach_tolerance"]!r}')
    if not values['frame_id'].strip():
        raise ConfigError('frame_id must not be empty')
    if values['pose_source'] not in POSE_SOURCES:
        raise ConfigError(f'pose_source must be one of {", ".join(POSE_SOURCES)}, got '
                          f'{values["pose_source"]!r}')
    tf = list(values['map_to_odom'])
    if len(tf) != 3 or not all(isinstance(v, float) and math.isfinite(v) for v in tf):
        raise ConfigError(f'map_to_odom must be three finite doubles [x, y, yaw], got {tf!r}')
    if not 0.0 <= values['goal_period'] < math.inf:
        raise ConfigError(f'goal_period must be a finite number >= 0 s, got '
                          f'{values["goal_period"]!r}')
    if values['goal_output'] not in GOAL_OUTPUTS:
        raise ConfigError(f'goal_output must be one of {", ".join(GOAL_OUTPUTS)}, got '
                          f'{values["goal_output"]!r}')
    if values['goal_attempts'] < 1:
        raise ConfigError(f'goal_attempts must be >= 1, got {values["goal_attempts"]!r}')
    if not 0.0 <= values['action_server_timeout'] < math.inf:
        raise ConfigError(f'action_server_timeout must be a finite number >= 0 s, got '
                          f'{values["action_server_timeout"]!r}')


def goal_yaw(fp, node: int) -> float:
    """Heading (rad) at a goal waypoint: from its first neighbour in the waypoint graph
    towards it, i.e. from the door into the room at a look pose."""
    nbrs = list(fp.neighbours(node))
    if not nbrs:
        return 0.0
    dx, dy = fp.positions[node] - fp.positions[nbrs[0]]
    return math.atan2(float(dy), float(dx))


def odom_to_map(tf, x: float, y: float) -> tuple[float, float]:
    """(x, y) of ``odom_frame`` in ``frame_id`` through the fixed [x, y, yaw] transform."""
    tx, ty, yaw = tf
    c, s = math.cos(yaw), math.sin(yaw)
    return tx + c * x - s * y, ty + s * x + c * y


def bounds_msg(bounds) -> Float64MultiArray:
    """[lower, upper] labelled "lower|upper"; no data when p is in no S_i (Theorem 1 n/a)."""
    return labelled_array('lower|upper', [] if bounds is None else bounds)


class SwitcherNode(LifecycleNode):
    """Runs the mission runtime on ROS inputs; publishes goals, strategy, bounds, events.

    A lifecycle node (REP 2005-style managed node, ``rclpy.lifecycle``): *configure* loads
    and verifies the bundle (a bad one fails the transition, naming the problem);
    *activate* subscribes the inputs and publishes the goal; *deactivate* unsubscribes, so
    nothing is published; *cleanup* drops the runtime.  ``autostart`` (default) runs
    configure + activate in the constructor; a failed configure then raises its error.

    ``runtime``: a :class:`MissionRuntime` built by the caller (a larger node, a behaviour
    tree); then the ``bundle``/``config`` parameters are not read, while ``belief_timeout``
    and ``arrival_tolerance`` still apply to it.  Default: one built from those files.

    ``action_client`` (with ``goal_output`` ``action``): ``(client, goal_class)`` used
    instead of rclpy's ActionClient for ``nav2_msgs`` NavigateToPose and its ``Goal``
    (:class:`~rsr_ros.nodes.goal_output.ActionGoalOutput`; tests inject a fake).  Without
    it and without nav2_msgs, ``goal_output`` ``action`` is a ConfigError (exit 2).
    """

    def __init__(self, runtime: MissionRuntime | None = None, action_client=None, **kwargs):
        super().__init__('switcher_node', **kwargs)
        declare_parameters(self, PARAMETERS)
        values = self._values()
        check_parameters(values)
        self.frame_id = values['frame_id']
        self._injected, self.runtime, self.active = runtime, None, False
        self.configure_error: RsrError | None = None    # why the last configure failed
        self._inputs: list = []     # subscriptions, while active
        self._timers: list = []     # timers, while active
        #: inputs rejected so far, per kind (belief, odom, battery, observation, tick)
        self.rejected: Counter[str] = Counter()
        self._warn_loggers = {}
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._published = None
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        self.pose_source, self.odom_frame = values['pose_source'], values['odom_frame']
        self.map_to_odom = tuple(values['map_to_odom'])
        self._goal_msg = None               # the goal last sent (re-sent as it is)
        self._replans = 0                   # runtime.replans when the goal was last sent
        self._output = self._make_output(values, action_client)
        self._resent_for = None             # the wait whose overdue arrival re-sent it
        self.resends: Counter[str] = Counter()   # goal re-sends per reason

        def pub(kind, topic, qos, **kw):
            return publisher(self, kind, topic, qos, **kw)
        self._room_pub = pub(String, 'goal_room', STATE_QOS)
        self._active_pub = pub(Int32, 'active_strategy', STATE_QOS)
        self._bounds_pub = pub(Float64MultiArray, 'bounds', STATE_QOS)
        self._switch_pub = pub(String, 'switch_event', EVENT_QOS)
        self._decision_pub = pub(String, 'decision', DECISION_QOS)
        self._diagnostics_pub = pub(DiagnosticArray, '/diagnostics', EVENT_QOS)
        self._diagnosed: tuple | None = None
        self._diagnosed_at = -math.inf
        self._seq = 0
        # per input kind (wire.INPUT_KINDS), the last message received, valid or not,
        # as wire.message_key: each decision record carries them, so a replay feeds the
        # log's inputs in the order this node consumed them, whatever order the recorder
        # received them in
        self._consumed = dict.fromkeys(wire.INPUT_KINDS, 0)
        self._received = dict.fromkeys(wire.INPUT_KINDS, 0)
        self._trigger = 'start'
        self._acker = Acker(self, 'switcher_node')     # lock-step (rsr_ros.nodes.lock_step)
        if values['autostart']:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise self.configure_error or ConfigError('switcher_node: configure failed')
            self.trigger_activate()

    # -- lifecycle ----------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load and verify the bundle against the config (or take the injected runtime)."""
        values = self._values()
        try:
            self.runtime = self._injected or MissionRuntime.from_files(
                values['bundle'] or None, values['config'] or None, now=self._now(),
                full_reading=values['full_reading'],
                breach_tolerance=values['breach_tolerance'],
                restore_on_start=values['restore_on_start'])
        except RsrError as exc:
            self.configure_error = exc
            if not values['autostart']:     # else main prints it, once (exit 2)
                self.get_logger().error(f'configure failed: {exc}')
            return TransitionCallbackReturn.FAILURE
        self.configure_error = None
        self._apply(())
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Subscribe the inputs; publish the start record (once), the goal and state."""
        values = self._values()

        def sub(kind, topic, callback, qos):
            self._inputs.append(subscription(self, kind, topic, callback, qos))
        sub(Float64MultiArray, 'belief', self._on_belief, STATE_SUB_QOS)
        if self.pose_source == 'amcl':
            sub(PoseWithCovarianceStamped, 'amcl_pose', self._on_odom, SENSOR_QOS)
        else:
            sub(Odometry, 'odom', self._on_odom, SENSOR_QOS)
        sub(BatteryState, 'battery_state', self._on_battery, SENSOR_QOS)
        sub(String, 'human_observation', self._on_observation, OBSERVATION_QOS)
        sub(String, wire.NAVIGATION_STATUS_TOPIC, self._on_navigation, OBSERVATION_QOS)
        self._timers.append(self.create_timer(TICK_PERIOD_S, self._on_tick))
        if values['goal_period'] > 0.0:
            self._timers.append(self.create_timer(
                values['goal_period'], lambda: self._resend('period'), clock=self._steady))
        self.active = True
        self._output.activate()
        rt = self.runtime
        self.get_logger().info(
            f'switcher_node ready: {len(rt.strategies)} strategies over '
            f'{"|".join(rt.labels)}, {rt.game.num_states} game states; {rt.start.reason}; '
            f'goal {rt.goal.name}')
        if self._seq == 0:
            self._publish_decision(rt.start)
        self._published = None          # publish the goal and state again
        self._publish_state()
        self._publish_diagnostics()
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Unsubscribe the inputs: no step, no goal is published until activated again."""
        self.active = False
        self._output.deactivate()
        for sub in self._inputs:
            self.destroy_subscription(sub)
        for timer in self._timers:
            self.destroy_timer(timer)
        self._inputs.clear()
        self._timers.clear()
        self.get_logger().info('switcher_node inactive: no goals published')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Drop the runtime (a new configure loads the bundle again)."""
        self.runtime = None
        return TransitionCallbackReturn.SUCCESS
        self._ack()

    def _make_output(self, values: dict, action_client):
        """The goal output the ``goal_output`` parameter selects (docs/ros.md)."""
        if values['goal_output'] == 'topic':
            return TopicGoalOutput(self, self._on_matched, values['goal_attempts'])
        if action_client is None:
            goal_type = navigate_to_pose()      # ConfigError without nav2_msgs
            action_client = (ActionClient(self, goal_type, ACTION_NAME), goal_type.Goal)
        client, goal_class = action_client
        return ActionGoalOutput(self, client, goal_class, self._navigation_failed,
                                server_timeout=values['action_server_timeout'],
                                behavior_tree=values['behavior_tree'],
                                attempts=values['goal_attempts'])

    def destroy_node(self):
        self._output.destroy()
        return super().destroy_node()

    # -- parameters ---------------------------------------------------------------------
    def _values(self, overrides=()) -> dict:
        values = parameter_values(self, PARAMETERS, overrides)
        return values

    def _validate(self, parameters) -> SetParametersResult:
        """On-set callback: the reason names the bad parameter."""
        try:
            check_parameters(self._values(parameters))
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except TypeError as exc:
            return SetParametersResult(successful=False, reason=f'wrong type: {exc}')
        return SetParametersResult(successful=True)

    def _apply(self, parameters) -> None:
        values = self._values()
        self.frame_id = values['frame_id']
        if self.runtime is None:
            return                      # unconfigured: configure applies them
        self.runtime.belief_timeout = float(values['belief_timeout'])
        self.runtime.arrival_tolerance = float(values['arrival_tolerance'])
        self.runtime.gate.timeout = float(values['battery_timeout'])
        self.frame_id = values['frame_id']

    # -- inputs -----------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_belief(self, msg: Float64MultiArray) -> None:
        self._count('belief', msg)
        try:
            p = wire.decode_belief(msg)
        except wire.BeliefError as exc:
            self._warn('belief', f'ignoring belief: {exc}; keeping the last valid one')
            return
        self._handle('belief', self.runtime.on_belief(p, self._now()))

    def _on_odom(self, msg) -> None:
        """A pose (Odometry or PoseWithCovarianceStamped, by ``pose_source``)."""
        self._count('pose', msg)
        frame = msg.header.frame_id
        x, y = wire.pose_xy(msg)
        if self.pose_source == 'odom' and frame == self.odom_frame:
            x, y = odom_to_map(self.map_to_odom, x, y)
        elif frame not in (self.frame_id, ''):
            want = (f'{self.frame_id!r} or {self.odom_frame!r}' if self.pose_source == 'odom'
                    else repr(self.frame_id))
            self._warn('odom', f'ignoring a pose in frame {frame!r}: expected {want} '
                               f'(pose_source {self.pose_source})')
            return
        self._handle('odom', self.runtime.on_pose(x, y, now=self._now()))

    def _on_navigation(self, msg: String) -> None:
        """``navigation_status``: an abort of the current goal re-sends it (and warns)."""
        try:
            rec = wire.parse_navigation_status(msg.data)
        except wire.BeliefError as exc:
            self._warn('navigation', f'ignoring navigation status: {exc}')
            return
        goal = self.runtime.goal
        if math.hypot(rec['goal']['x'] - goal.x, rec['goal']['y'] - goal.y) >= GOAL_MATCH_M:
            return                      # about an earlier goal
        if rec['status'] == 'aborted':
            why = f'aborted ({rec.get("reason") or "no reason"})'
            self._output.warning = f'navigation_status: goal {why}: re-sent'
            self._navigation_failed(why)
        elif rec['status'] == 'succeeded' and self._output.warning:
            self._output.warning = None
            self._publish_diagnostics()

    def _navigation_failed(self, why: str) -> None:
        """The navigator gave the current goal up (an abort on navigation_status, a
        NavigateToPose result aborted / canceled): warn, re-send it, /diagnostics WARN;
        after goal_attempts in a row the output gives up (/diagnostics ERROR)."""
        if not self._output.failed(why):
            self._publish_diagnostics()
            return
        self.get_logger().warning(f'navigation to {self.runtime.goal.name} {why}: '
                                  're-sending it')
        self._resend('abort')
        self._publish_diagnostics()

    def _on_matched(self, info) -> None:
        """A new goal_pose subscriber (Nav2's is volatile: it gets no latched goal)."""
        if info.current_count_change > 0:
            self._resend('subscriber')

    def _resend(self, reason: str) -> None:
        """Publish the current goal again, freshly stamped."""
        if self._goal_msg is None or not self.active:
            return
        self._goal_msg.header.stamp = self.get_clock().now().to_msg()
        if self._output.resend(self._goal_msg, reason):
            self.resends[reason] += 1

    def _check_progress(self) -> None:
        """An arrival overdue by the game's time (mission.Wait.overdue): warn once per
        wait and re-send the goal (a navigator that lost it, or stuck)."""
        w = self.runtime.wait
        if w.kind == 'arrival' and w.overdue(self._now()) and self._resent_for != w:
            self._resent_for = w
            self.get_logger().warning(
                f'{w.text} overdue: {self._now() - w.since:.1f} s > {w.limit():.1f} s '
                f"(the game's {w.expected:.1f} s): re-sending the goal")
            self._resend('overdue')

    def _on_battery(self, msg: BatteryState) -> None:
        self._count('battery', msg)
        self._handle('battery', self.runtime.on_battery(wire.battery_percent(msg), self._now(),
                                                        wire.battery_stamp(msg)))

    def _on_observation(self, msg: String) -> None:
        self._count('observation', msg)
        try:
            room, seen = wire.parse_observation(msg.data)
        except wire.BeliefError as exc:
            self._warn('observation', f'ignoring observation: {exc}')
            return
        self._handle('observation', self.runtime.on_observation(room, seen, self._now()))

    def _on_tick(self) -> None:
        self._output.poll()
        self._check_progress()
        self._trigger = 'tick'
        self._handle('tick', self.runtime.tick(self._now()))

    def _count(self, kind: str, msg) -> None:
        self._received[kind] += 1
        self._consumed[kind] = wire.message_key(kind, msg, self._received[kind])
        self._trigger = kind

    # -- outputs ----------------------------------------------------------------------
    def _warn(self, kind: str, text: str) -> None:
        """Count a rejected input of ``kind``; warn at most every WARN_THROTTLE_S per kind.

        rclpy throttles per logger and call site, so each kind has its own child logger
        (``switcher_node.odom``, ...): a flood of bad odometry cannot hide a bad belief.
        """
        self.rejected[kind] += 1
        self._ack()
        if kind not in self._warn_loggers:
            self._warn_loggers[kind] = self.get_logger().get_child(kind)
        self._warn_loggers[kind].warning(text, throttle_duration_sec=WARN_THROTTLE_S,
                                         throttle_time_source_type=self._steady)

    def _ack(self) -> None:
        """Lock-step: the last pose and battery reading processed (1 + stamp ns, 0 for
        none), observations processed, and the sequence number of the last belief consumed
        (sent after the goal they caused went out)."""
        c, n = self._consumed, self._received
        belief = c['belief']
        self._acker.ack({'pose': c['pose'] + 1 if n['pose'] else 0,
                         'battery': c['battery'] + 1 if n['battery'] else 0,
                         'observation': n['observation'],
                         'belief': belief if isinstance(belief, int) else 0})

    def _publish_decision(self, d) -> None:
        """``/decision``: the runtime's record of one decision, numbered for replay."""
        self._decision_pub.publish(String(data=wire.decision_record(
            d, self._seq, consumed=self._consumed, trigger=self._trigger)))
        self._seq += 1

    def _handle(self, kind: str, update) -> None:
        if update.rejected:
            self._warn(kind, f'ignoring {kind}: {update.rejected}')
        if update.notice:
            self.get_logger().info(update.notice)
        if update.warning:              # one per breach episode or alarm (the runtime's rule)
            self.get_logger().warning(update.warning)
        self._publish_state()           # state first: the goal is what the robot waits for
        for d in update.decisions:
            self._publish_decision(d)
            if d.switched:
                event = {'time': d.time, 'from': d.previous + 1, 'to': d.active + 1,
                         'reason': d.reason}
                self._switch_pub.publish(String(data=json.dumps(event, ensure_ascii=False)))
                self.get_logger().info(f'switch ρ{d.previous + 1} → ρ{d.active + 1} at '
                                       f'{d.state_next}: {d.reason}')
            else:
                self.get_logger().debug(f'{d.state} --{d.input_name}/{d.output_name}--> '
                                        f'{d.state_next}: {d.reason}')
        self._publish_diagnostics()
        self._ack()

    def _publish_diagnostics(self) -> None:
        """``/diagnostics``: one status per robot-contract concern (battery input,
        abstraction monitor, safety, wait) with the runtime's counters; on change, else at
        most every DIAGNOSTICS_PERIOD_S."""
        rt = self.runtime
        statuses = rt.diagnostics() + [('navigation', *self._output.status())]
        now = self._steady.now().nanoseconds * 1e-9
        key = tuple((name, level, text) for name, level, text in statuses)
        if key == self._diagnosed and now - self._diagnosed_at < DIAGNOSTICS_PERIOD_S:
            return
        self._diagnosed, self._diagnosed_at = key, now
        counts = [KeyValue(key=k, value=str(v)) for k, v in rt.counts.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [DiagnosticStatus(level=DIAGNOSTIC_LEVELS[level],
                                       name=f'{self.get_name()}: {name}', message=text,
                                       hardware_id=rt.domain.name, values=counts)
                      for name, level, text in statuses]
        self._diagnostics_pub.publish(msg)

    def _publish_state(self) -> None:
        """Publish goal, goal room, active strategy and bounds when any of them changed."""
        rt = self.runtime
        goal, active, bounds = rt.goal, rt.active, rt.bounds()
        last = self._published or (None, None, ())
        if goal != last[0]:
            msg = PoseStamped()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = self.frame_id
            msg.pose.position.x, msg.pose.position.y = goal.x, goal.y
            yaw = goal_yaw(rt.fp, goal.node)
            msg.pose.orientation.z, msg.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
            self._goal_msg = msg
            self._output.send(msg)
            self._room_pub.publish(String(data=goal.room))
            self.get_logger().info(f'goal {goal.name} ({goal.room}) at ({goal.x:.2f}, '
                                   f'{goal.y:.2f}) m, strategy {active + 1}')
        elif rt.replans != self._replans:
            # a re-anchor or alarm with the same goal: the navigator must replan from the
            # pose (it may be following a detour the runtime just caught)
            self._resend('replan')
        self._replans = rt.replans
        if active != last[1]:
            self._active_pub.publish(Int32(data=active + 1))
        if bounds != last[2]:
            self._bounds_pub.publish(bounds_msg(bounds))
        self._published = (goal, active, bounds)


def main(args=None) -> int:
    """Entry point ``switcher_node``: spin until SIGINT or shutdown; 2 on bad bundle/params."""
    return spin_main('switcher_node', SwitcherNode, args, own_signals=True)


if __name__ == '__main__':
    sys.exit(main())
