"""switcher_node: belief and robot state in, the room goal of the active strategy out.

A thin adapter around :class:`rsr_ros.runtime.mission.MissionRuntime` (θ/τ of paper §IV-B plus
game-state tracking): it parses ``belief`` (labelled Float64MultiArray), the pose
(``amcl_pose``, or ``odom`` by ``pose_source``), ``battery_state``, ``human_observation``
and ``navigation_status``, feeds the runtime, and publishes ``goal_pose`` (PoseStamped in
``map``, or a NavigateToPose goal: :mod:`rsr_ros.nodes.goal_output`), ``goal_room``,
``active_strategy`` (1-based), ``bounds`` (Theorem 1 [lower, upper], empty outside every
S_i), ``switch_event``, ``decision`` (JSON) and ``/diagnostics`` (the robot contract:
battery input, abstraction monitor, safety alarm; docs/robot_contract.md).  A lifecycle
node: its publishers publish only while it is active.  Topic names are
:data:`rsr_ros.runtime.wire.TOPICS`; topics, QoS and parameters are tabled in docs/ros.md;
the parameters are :mod:`rsr_ros.nodes.switcher_parameters`.
"""
from __future__ import annotations

from collections import Counter
import json
import math
import sys

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.action import ActionClient
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import BatteryState
from std_msgs.msg import Float64MultiArray, Int32, String

from rsr_ros.errors import ConfigError, RsrError
from rsr_ros.nodes.belief_node import labelled_array
from rsr_ros.nodes.consumed import Consumed
from rsr_ros.nodes.diagnostics import Diagnostics
from rsr_ros.nodes.goal_output import (ACTION_NAME, ActionGoalOutput, navigate_to_pose,
                                       TopicGoalOutput)
from rsr_ros.nodes.goal_sources import GoalSources, GRAPH_CHECK_S
from rsr_ros.nodes.parameters import ParameterTable
from rsr_ros.nodes.qos import (DECISION_QOS, EVENT_QOS, OBSERVATION_QOS, publisher, SENSOR_QOS,
                               STATE_QOS, STATE_SUB_QOS, subscription)
from rsr_ros.nodes.spin import spin_main
from rsr_ros.nodes.switcher_inputs import OrderedInputs
from rsr_ros.nodes.switcher_library import SwitcherLibrary
from rsr_ros.nodes.switcher_parameters import (check_parameters, input_files,
                                               library_settings, PARAMETERS)
from rsr_ros.runtime import wire
from rsr_ros.runtime.horizon import PoseSource
from rsr_ros.runtime.mission import MissionRuntime

#: Minimum seconds between two warnings of one kind (belief, odom, battery, observation):
#: rclpy's ``throttle_duration_sec`` logging filter, on the steady clock.
WARN_THROTTLE_S = 5.0
#: Seconds (node clock) between belief-timeout checks.
TICK_PERIOD_S = 0.5
#: A navigation_status record is about the current goal when its goal is this close (m).
GOAL_MATCH_M = 1e-6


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
        self._injected, self.runtime, self.active = runtime, None, False
        self.params = ParameterTable(self, PARAMETERS, check_parameters, self._apply)
        values = self.params.values()
        self.frame_id = values['frame_id']
        self.configure_error: RsrError | None = None    # why the last configure failed
        self._inputs: list = []     # subscriptions, while active
        self._timers: list = []     # timers, while active
        #: inputs rejected so far, per kind (belief, odom, battery, observation, tick)
        self.rejected: Counter[str] = Counter()
        self._warn_loggers = {}
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._published = None
        self._bounds_of = None              # (p, θ/τ, active, bounds) last computed
        self.pose_source, self.odom_frame = values['pose_source'], values['odom_frame']
        self.map_to_odom = tuple(values['map_to_odom'])
        self._goal_msg = None               # the goal last sent (re-sent as it is)
        self._replans = 0                   # runtime.replans when the goal was last sent
        self._output = self._make_output(values, action_client)
        self._resent_for = None             # the wait whose overdue arrival re-sent it
        self.resends: Counter[str] = Counter()   # goal re-sends per reason

        def pub(kind, topic, qos):          # lifecycle publishers: only while active
            return publisher(self, kind, topic.name, qos)
        self._room_pub = pub(String, wire.GOAL_ROOM, STATE_QOS)
        self._active_pub = pub(Int32, wire.ACTIVE_STRATEGY, STATE_QOS)
        self._bounds_pub = pub(Float64MultiArray, wire.BOUNDS, STATE_QOS)
        self._switch_pub = pub(String, wire.SWITCH_EVENT, EVENT_QOS)
        self._decision_pub = pub(String, wire.DECISION, DECISION_QOS)
        self._diagnostics = Diagnostics(self, self._steady)
        self._goal_sources = GoalSources(self, wire.GOAL_POSE.name)    # a second switcher?
        self._seq = 0                       # decisions published
        #: what each decision record says it consumed (with the library: forecasts too)
        self._consumed = Consumed(('forecast',) if values['library'] else ())
        #: lock-step: the inputs in the simulator's order (rsr_ros.nodes.switcher_inputs)
        self._lock = OrderedInputs(self, {
            'pose': self._on_odom, 'battery': self._on_battery, 'belief': self._on_belief,
            'observation': self._on_observation, 'navigation': self._on_navigation},
            self._on_tick, TICK_PERIOD_S, PoseSource(
                wire.AMCL_POSE.name if self.pose_source == 'amcl' else wire.ODOM.name,
                self.map_to_odom if self.pose_source == 'odom' else None,
                self.odom_frame)) if values['lock_step'] else None
        #: the runtime strategy library's topics and timer (rsr_ros.nodes.switcher_library)
        self._library = SwitcherLibrary(self, self._lock) if values['library'] else None
        if values['autostart']:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise self.configure_error or ConfigError('switcher_node: configure failed')
            self.trigger_activate()

    # -- lifecycle ----------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load and verify the bundle against the config (or take the injected runtime)."""
        values = self.params.values()
        try:
            self.runtime = self._injected or MissionRuntime.from_files(
                *input_files(values), now=self._now(),
                full_reading=values['full_reading'],
                breach_tolerance=values['breach_tolerance'],
                restore_on_start=values['restore_on_start'], library=library_settings(values))
        except RsrError as exc:
            self.configure_error = exc
            if not values['autostart']:     # else main prints it, once (exit 2)
                self.get_logger().error(f'configure failed: {exc}')
            return TransitionCallbackReturn.FAILURE
        self.configure_error = None
        self._apply(values)
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Subscribe the inputs; publish the start record (once), the goal and state."""
        result = super().on_activate(state)     # enables the lifecycle publishers
        if result != TransitionCallbackReturn.SUCCESS:
            return result
        values = self.params.values()

        lock = self._lock

        def sub(kind, topic, callback, qos, input_kind):
            if lock is not None:        # buffered, handled in the simulator's order
                callback = (lock.offer_belief if input_kind == 'belief' else
                            lambda msg, k=input_kind: lock.offer(k, msg))
            self._inputs.append(subscription(self, kind, topic.name, callback, qos))
        sub(Float64MultiArray, wire.BELIEF, self._on_belief, STATE_SUB_QOS, 'belief')
        if self.pose_source == 'amcl':
            sub(PoseWithCovarianceStamped, wire.AMCL_POSE, self._on_odom, SENSOR_QOS, 'pose')
        else:
            sub(Odometry, wire.ODOM, self._on_odom, SENSOR_QOS, 'pose')
        sub(BatteryState, wire.BATTERY_STATE, self._on_battery, SENSOR_QOS, 'battery')
        sub(String, wire.HUMAN_OBSERVATION, self._on_observation, OBSERVATION_QOS,
            'observation')
        sub(String, wire.NAVIGATION_STATUS, self._on_navigation, OBSERVATION_QOS,
            'navigation')
        if lock is None:                # lock-step: ticked on the inputs' clock
            self._timers.append(self.create_timer(TICK_PERIOD_S, self._on_tick))
        self._timers.append(self.create_timer(GRAPH_CHECK_S, self._check_goal_sources,
                                              clock=self._steady))
        if self._library is not None:     # belief_forecast in, the worker's poll timer
            sub, timer = self._library.activate()
            self._inputs.append(sub)
            self._timers.append(timer)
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
        if lock is not None:
            lock.ack()                  # the start: goal and horizon (mark 0)
        return result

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
        """Drop the runtime, ending its library's worker (a new configure loads the bundle
        again)."""
        if self.runtime is not None and self.runtime is not self._injected:
            self.runtime.close()
        self.runtime = None
        return TransitionCallbackReturn.SUCCESS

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
        if self.runtime is not None and self.runtime is not self._injected:
            self.runtime.close()        # the library's worker process (nothing without)
        return super().destroy_node()

    def _apply(self, values: dict, names=()) -> None:
        """The parameters that change at run time, into the node and its runtime."""
        self.frame_id = values['frame_id']
        if self.runtime is None:
            return                      # unconfigured: configure applies them
        self.runtime.belief_timeout = float(values['belief_timeout'])
        self.runtime.arrival_tolerance = float(values['arrival_tolerance'])
        self.runtime.gate.timeout = float(values['battery_timeout'])
        self.runtime.gate.stamp_tolerance = float(values['stamp_tolerance'])

    # -- inputs -----------------------------------------------------------------------
    def _now(self) -> float:
        """The node clock, or under lock-step the simulated time of the inputs handled."""
        if self._lock is not None:
            return self._lock.now()
        return self.get_clock().now().nanoseconds * 1e-9

    def _stamp(self) -> Time:
        """A header stamp of :meth:`_now` (the node clock, or the inputs' simulated time)."""
        if self._lock is None:
            return self.get_clock().now().to_msg()
        sec, nanosec = wire.stamp_parts(self._now())
        return Time(sec=sec, nanosec=nanosec)

    def _on_belief(self, msg: Float64MultiArray) -> None:
        self._consumed.count('belief', msg)
        try:
            p = wire.decode_belief(msg)
        except wire.WireError as exc:
            self._warn('belief', f'ignoring belief: {exc}; keeping the last valid one')
            return
        self._handle('belief', self.runtime.on_belief(p, self._now()))
        if self._library is not None:
            self._library.on_belief(msg)    # lock-step: its forecast right after it

    def _on_odom(self, msg) -> None:
        """A pose (Odometry or PoseWithCovarianceStamped, by ``pose_source``)."""
        self._consumed.count('pose', msg)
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
        except wire.WireError as exc:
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
        self._goal_msg.header.stamp = self._stamp()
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
        """A reading, judged on the receiver's time: the node clock, and for its rates the
        clock of :meth:`_rate_clock` (the header stamp is only checked against them)."""
        self._consumed.count('battery', msg)
        self._handle('battery', self.runtime.on_battery(
            wire.battery_percent(msg), self._now(), wire.battery_stamp(msg), self._rate_clock()))

    def _rate_clock(self) -> float | None:
        """The receiver's clock for battery charge rates: None (:meth:`_now`) under
        use_sim_time, where /clock is the physics' time, and under lock-step, where the
        simulator's time is the inputs' own; else the steady clock (a robot's system time
        may step; docs/robot_contract.md)."""
        if self._lock is not None or self.get_clock().ros_time_is_active:
            return None
        return self._steady.now().nanoseconds * 1e-9

    def _on_observation(self, msg: String) -> None:
        self._consumed.count('observation', msg)
        try:
            room, seen = wire.parse_observation(msg.data)
        except wire.WireError as exc:
            self._warn('observation', f'ignoring observation: {exc}')
            return
        self._handle('observation', self.runtime.on_observation(room, seen, self._now()))

    def _check_goal_sources(self) -> None:
        """Another publisher on goal_pose (a second switcher): ERROR on /diagnostics."""
        if self._goal_sources.check():
            self._publish_diagnostics()

    def _on_tick(self) -> None:
        self._output.poll()
        self._check_progress()
        self._consumed.trigger = 'tick'
        self._handle('tick', self.runtime.tick(self._now()))

    # -- outputs ----------------------------------------------------------------------
    def _warn(self, kind: str, text: str) -> None:
        """Count a rejected input of ``kind``; warn at most every WARN_THROTTLE_S per kind.

        rclpy throttles per logger and call site, so each kind has its own child logger
        (``switcher_node.odom``, ...): a flood of bad odometry cannot hide a bad belief.
        """
        self.rejected[kind] += 1
        if kind not in self._warn_loggers:
            self._warn_loggers[kind] = self.get_logger().get_child(kind)
        self._warn_loggers[kind].warning(text, throttle_duration_sec=WARN_THROTTLE_S,
                                         throttle_time_source_type=self._steady)

    def _publish_decision(self, d) -> None:
        """``/decision``: the runtime's record of one decision, numbered for replay (the
        start record says when the clock was the inputs' stamps: lock-step)."""
        clock = wire.INPUT_CLOCK if self._seq == 0 and self._lock is not None else None
        self._decision_pub.publish(String(data=self._consumed.record(d, self._seq, clock)))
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
        if self._library is not None:
            self._library.publish(update.library)
            self._library.after_input()     # a hold began: the lock-step's horizon is now
        if self._lock is None or update.decisions or update.warning or update.rejected \
                or kind == 'tick':      # lock-step: a level changes only with these
            self._publish_diagnostics()
        if self._lock is not None:      # after the goal the decisions caused went out
            self._lock.handled(update.decisions)

    def _publish_diagnostics(self) -> None:
        """``/diagnostics``: one status per robot-contract concern (battery input,
        abstraction monitor, safety, wait, navigation, goal sources) with the runtime's
        counters."""
        rt = self.runtime
        self._diagnostics.publish(rt.diagnostics() + [
            ('navigation', *self._output.status()),
            ('goal sources', *self._goal_sources.status())], rt.counts, rt.domain.name)

    def _publish_state(self) -> None:
        """Publish goal, goal room, active strategy and bounds when any of them changed."""
        rt = self.runtime
        goal, active, p = rt.goal, rt.active, rt.current_p()
        cached = self._bounds_of            # Theorem 1 changes only with p, θ/τ and ρ
        if cached is None or cached[0] is not p or cached[1] is not rt.switcher or \
                cached[2] != active:
            self._bounds_of = cached = (p, rt.switcher, active, rt.bounds())
        bounds = cached[3]
        last = self._published or (None, None, ())
        if goal != last[0]:
            msg = PoseStamped()
            msg.header.stamp = self._stamp()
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
    return spin_main('switcher_node', SwitcherNode, args)


if __name__ == '__main__':
    sys.exit(main())
