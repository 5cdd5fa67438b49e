"""sim_node: the pybullet service-robot simulator on ROS 2 (thin adapter over rsr_ros.sim).

Publishes ``/clock`` (simulated time; other nodes run with ``use_sim_time``), ``odom``
(frame ``odom_frame``), ``amcl_pose`` (map frame), ``battery_state``, ``human_observation``
(stamped JSON, rsr_ros.runtime.wire), ``human_truth``, ``scan``, ``navigation_status``
(wire.format_navigation_status), ``map`` and markers, and TF when tf2_msgs is installed
(the messages: :mod:`rsr_ros.nodes.sim_messages`); subscribes ``goal_pose`` (PoseStamped in
``map``: the exact point in planner mode, the nearest FloorPlan waypoint in waypoint
mode), ``cmd_vel`` (drives the robot instead of the navigator while commands keep coming),
and ``belief`` / ``active_strategy`` (only to draw them).  The stepping timer runs on the
steady wall clock, never on /clock.  Topic names are :data:`rsr_ros.runtime.wire.TOPICS`;
topics, QoS and parameters (:mod:`rsr_ros.nodes.sim_parameters`) are tabled in docs/sim.md.
"""
from __future__ import annotations

import math
import sys
import time

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import BatteryState, LaserScan
from std_msgs.msg import Float64MultiArray, Int32, String
from visualization_msgs.msg import MarkerArray

from rsr_ros.errors import UsageError
from rsr_ros.nodes import sim_messages as messages
from rsr_ros.nodes.lock_step import Barrier, BELIEF, SWITCHER
from rsr_ros.nodes.parameters import ParameterTable
from rsr_ros.nodes.qos import (CLOCK_QOS, OBSERVATION_QOS, publisher, STATE_QOS, STATE_SUB_QOS,
                               STREAM_QOS, subscription)
from rsr_ros.nodes.sim_parameters import check_parameters, make_sim, PARAMETERS, parse_waits
from rsr_ros.nodes.spin import spin_main
from rsr_ros.runtime import wire
from rsr_ros.sim import markers
from rsr_ros.sim.config import parse_schedule
from rsr_ros.sim.robot import MAX_TURN_RATE

#: Wall seconds between two stepping callbacks.
TICK_S = 0.01
#: At real_time_factor 0, one callback steps for at most this many wall seconds, so
#: subscriptions (goals) and SIGINT are served between batches.
BATCH_WALL_S = 0.02
#: At real_time_factor > 0, at most this many steps per callback (no catch-up spiral).
MAX_STEPS_PER_TICK = 500
#: Wall seconds between two /clock messages (time 0) while the simulator waits to start:
#: the recorder logs each, and the start takes a minute on a loaded machine.
STARTING_CLOCK_S = 0.1
#: State markers are rebuilt at most this often (simulated s).
MARKER_PERIOD = 0.5
#: Seconds between two warnings about one kind of bad input (goal frame, cmd_vel, belief).
WARN_THROTTLE_S = 5.0
#: A cmd_vel may exceed the robot's top speed and turn rate by this much (float rounding of
#: a controller that commands exactly the limit), no more.
CMD_VEL_TOL = 1e-6


def goal_problem(msg, fp) -> str | None:
    """Why a goal_pose cannot be driven to (frame, non-finite or outside the floor plan)."""
    if msg.header.frame_id not in (messages.MAP_FRAME, ''):
        return f'goal in frame {msg.header.frame_id[:40]!r}: expected map'
    xy = [msg.pose.position.x, msg.pose.position.y]
    if not all(math.isfinite(v) for v in xy):
        return f'goal at non-finite position {xy}'
    if fp.region_of(xy) is None:
        return f'goal ({xy[0]:.3g}, {xy[1]:.3g}) m outside the floor plan'
    return None


def command_problem(msg, max_speed: float) -> str | None:
    """Why a cmd_vel Twist cannot drive the robot: a non-finite component, or a speed or
    turn rate the robot does not have (a diff drive ignores the other components)."""
    parts = (msg.linear.x, msg.linear.y, msg.linear.z, msg.angular.x, msg.angular.y,
             msg.angular.z)
    if not all(math.isfinite(v) for v in parts):
        return 'non-finite cmd_vel'
    v, w = msg.linear.x, msg.angular.z
    if abs(v) > max_speed + CMD_VEL_TOL or abs(w) > MAX_TURN_RATE + CMD_VEL_TOL:
        return (f"cmd_vel ({v:.3g} m/s, {w:.3g} rad/s) beyond the robot's "
                f'{max_speed:g} m/s, {MAX_TURN_RATE:g} rad/s')
    return None


class SimNode(Node):
    """Steps a rsr_ros.sim.Simulation and publishes its state; goals in, robot moves."""

    def __init__(self, **kwargs):
        super().__init__('sim_node', **kwargs)
        self.sim = None                 # the schedule check needs its candidate rooms
        self.params = ParameterTable(self, PARAMETERS, self._check, self._apply)
        values = self.params.values()
        self.sim = make_sim(values)
        self.rtf, self.period = values['real_time_factor'], 1.0 / values['publish_rate']
        # every endpoint's QoS may be overridden by parameters (docs/sim.md)

        def pub(kind, topic, qos):
            return publisher(self, kind, topic.name, qos)

        def sub(kind, topic, callback, qos):
            return subscription(self, kind, topic.name, callback, qos)
        self._clock_pub = pub(ClockMsg, wire.CLOCK, CLOCK_QOS)
        self._odom_pub = pub(Odometry, wire.ODOM, STREAM_QOS)
        self._battery_pub = pub(BatteryState, wire.BATTERY_STATE, STREAM_QOS)
        self._obs_pub = pub(String, wire.HUMAN_OBSERVATION, OBSERVATION_QOS)
        self._truth_pub = pub(String, wire.HUMAN_TRUTH, STATE_QOS)
        sub(PoseStamped, wire.GOAL_POSE, self._on_goal, STATE_SUB_QOS)
        self._goal_xy = None            # the last goal taken: a re-sent equal one is a no-op
        self._amcl_pub = pub(PoseWithCovarianceStamped, wire.AMCL_POSE, STATE_QOS)
        self._scan_pub = pub(LaserScan, wire.SCAN, STREAM_QOS)
        self._nav_pub = pub(String, wire.NAVIGATION_STATUS, OBSERVATION_QOS)
        self._map_pub = pub(OccupancyGrid, wire.MAP, STATE_QOS)
        self._static_markers_pub = pub(MarkerArray, wire.MAP_MARKERS, STATE_QOS)
        self._markers_pub = pub(MarkerArray, wire.MARKERS, STATE_QOS)
        self._tf_pub = self._tf_static_pub = None
        if messages.TFMessage is not None:
            self._tf_pub = pub(messages.TFMessage, wire.TF, STREAM_QOS)
            self._tf_static_pub = pub(messages.TFMessage, wire.TF_STATIC, STATE_QOS)
        sub(Twist, wire.CMD_VEL, self._on_cmd_vel, qos_profile_sensor_data)
        sub(Float64MultiArray, wire.BELIEF, self._on_belief, STREAM_QOS)
        sub(Int32, wire.ACTIVE_STRATEGY, self._on_strategy, STREAM_QOS)
        self.odom_frame = values['odom_frame']
        self.cmd_vel_timeout = values['cmd_vel_timeout']
        self._belief: dict | None = None
        #: inputs rejected so far, per kind (goal, cmd_vel, belief, active_strategy)
        self.rejected: dict[str, int] = {}
        self._warn_loggers: dict = {}
        self._strategy: str | None = None
        self._markers_shown = None
        self._markers_t = -math.inf
        self._last_scan = None
        self._readings: list = []       # (publisher, message) of the last publish step
        self._publish_map()
        self._next_publish = 0.0
        self._truth = None
        self._anchor = (time.monotonic(), self.sim.time)
        self._warned_empty = False
        self._waits = parse_waits(values['wait_for_subscribers'])
        self._lock = Barrier(self, values['lock_step_mode'], self._lock_tick,
                             self._take_goal) if values['lock_step'] else None
        self._starting = bool(self._waits) or self._lock is not None
        self._stop_after, self.sightings = values['stop_after_sightings'], 0
        self.stopped = False            # stop_after_sightings reached: no further steps
        self._clock_due = 0.0           # steady s: the next /clock while starting
        self._phase = 'state'           # lock-step: the next output group (see _lock_group)
        self._timer = self.create_timer(TICK_S, self._tick,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        if not self._starting:
            self._publish_state()
        self.get_logger().info(
            f'sim_node ready: seed {values["seed"]}, dt {self.sim.dt} s, '
            f'real_time_factor {self.rtf or "max"}, human in {self.sim.human_room}')

    # -- parameters ---------------------------------------------------------------------
    def _check(self, values: dict) -> None:
        """check_parameters, and on a set the schedule (make_sim checks it at start)."""
        check_parameters(values)
        if values['schedule'] and self.sim is not None:
            parse_schedule(values['schedule'], len(self.sim.config.candidate_rooms))

    def _apply(self, values: dict, names: set) -> None:
        self.rtf, self.period = values['real_time_factor'], 1.0 / values['publish_rate']
        self._anchor = (time.monotonic(), self.sim.time)
        s = self.sim.sensor
        s.missed, s.false_alarm = values['missed_detection'], values['false_alarm']
        s.range = values['sensing_range']
        self.cmd_vel_timeout = values['cmd_vel_timeout']

    # -- data flow ----------------------------------------------------------------------
    def _warn(self, kind: str, text: str) -> None:
        """Count a rejected input of ``kind`` and warn at most every WARN_THROTTLE_S per
        kind (a child logger each, kept: rclpy throttles per logger object and call site)."""
        self.rejected[kind] = self.rejected.get(kind, 0) + 1
        if kind not in self._warn_loggers:
            self._warn_loggers[kind] = self.get_logger().get_child(kind)
        self._warn_loggers[kind].warning(text, throttle_duration_sec=WARN_THROTTLE_S)

    def _on_goal(self, msg: PoseStamped) -> None:
        if self._lock is not None:
            return              # lock-step: goals come with the switcher's acknowledgement
        why = goal_problem(msg, self.sim.fp)
        if why is not None:
            self._warn('goal', f'ignoring {why}')
            return
        self._take_goal(msg.pose.position.x, msg.pose.position.y)

    def _take_goal(self, x: float, y: float) -> None:
        """A goal (map frame): a new one, or the same again after an abort, is driven to."""
        xy = [x, y]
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
        why = command_problem(msg, self.sim.config.robot.max_speed)
        if why is not None:
            self._warn('cmd_vel', f'ignoring {why}')
            return
        self.sim.drive(msg.linear.x, msg.angular.z, self.cmd_vel_timeout)

    def _on_belief(self, msg: Float64MultiArray) -> None:
        try:
            self._belief = wire.decode_belief(msg)
        except wire.WireError as exc:
            self._warn('belief', f'not drawing belief: {exc}')

    def _on_strategy(self, msg: Int32) -> None:
        if msg.data < 1:
            self._warn('active_strategy', f'not drawing strategy {msg.data}: strategies are '
                                          f'numbered from 1')
            return
        self._strategy = f'ρ{msg.data}'

    def _tick(self) -> None:
        """Step the simulation (as fast as possible, or to keep real_time_factor)."""
        if self._starting:
            now = time.monotonic()
            if now >= self._clock_due:      # time 0 for late joiners, not at every tick
                self._clock_due = now + STARTING_CLOCK_S
                self._waits = [(t, k) for t, k in self._waits if self._subscribers(t) < k]
                self._clock_pub.publish(ClockMsg(clock=messages.stamp(self.sim.time)))
            if self._waits or (self._lock is not None and not self._lock.started()):
                return
            self.get_logger().info('all awaited subscribers present: starting')
            self._starting = False
            self._anchor = (time.monotonic(), self.sim.time)
            if self._lock is None:
                self._publish_state()
        if self._lock is not None:
            self._lock_tick()
            return
        if self.stopped:
            return
        now = time.monotonic()
        if self.rtf > 0.0:
            target = self._anchor[1] + self.rtf * (now - self._anchor[0])
            for _ in range(MAX_STEPS_PER_TICK):
                if self.sim.time + 0.5 * self.sim.dt > target or self.stopped:
                    break
                self._step()
        else:
            deadline = now + BATCH_WALL_S
            while time.monotonic() < deadline and not self.stopped:
                self._step()
        self._clock_pub.publish(ClockMsg(clock=messages.stamp(self.sim.time)))

    def _step(self) -> int:
        """A physics step and its observations; returns how many went out."""
        self.sim.step()
        rooms, sent = self.sim.config.candidate_rooms, 0
        for obs in self.sim.pop_observations():
            if obs.room in rooms:    # belief_node knows the candidate rooms only
                sent += 1
                self._obs_pub.publish(String(data=wire.format_stamped_observation(
                    obs.room, obs.seen, self.sim.time)))
                self.sightings += bool(obs.seen)
        if self._stop_after and self.sightings >= self._stop_after and not self.stopped:
            self.stopped = True
            self.get_logger().info(f'{self.sightings} sightings at t = {self.sim.time:.2f} s: '
                                   f'the simulation stops (stop_after_sightings)')
        if self._lock is None:
            self._publish_outputs()
        return sent

    def _subscribers(self, topic: str) -> int:
        """Subscriptions matched to this node's publisher of ``topic`` (what will really
        receive the next message), else the graph's count for the topic."""
        for pub in self.publishers:
            if pub.topic_name == topic:
                return pub.get_subscription_count()
        return self.count_subscribers(topic)

    def _lock_tick(self) -> None:
        """Lock-step: output groups until a hold, the window or BATCH_WALL_S (then the
        executor serves the acknowledgements; a releasing one calls this again)."""
        lock, deadline = self._lock, time.monotonic() + BATCH_WALL_S
        while not self._starting:
            if not lock.ready():
                if lock.resend_due():
                    # the last readings again, same stamps (best effort may have lost
                    # them): not the state now, which at an observation's hold is a step
                    # ahead, a reading after the hold's mark that the switcher would take
                    for pub, msg in self._readings:
                        pub.publish(msg)
                    lock.publish_again()
                return
            if self.stopped or lock.ahead() or time.monotonic() > deadline:
                return      # stopped: once the sighting's hold is released, nothing more
            self._lock_group()

    def _lock_group(self) -> None:
        """The next output group, in the order of the in-process loop: a physics step and
        its observations (a hold for both consumers), its navigation events (a hold when
        the switcher's horizon wants them), then its scan and, every publish period, /clock,
        pose and battery (a hold when they meet the switcher's horizon; a mark where a
        belief re-publication is due).  Each hold comes before any later output."""
        lock, t = self._lock, self.sim.time
        if self._phase == 'step':
            self._phase = 'events'
            sent = self._step()
            if sent:
                lock.sent['observation'] += sent
                lock.publish_mark(self.sim.time, 'observation', (SWITCHER, BELIEF),
                                  held=[wire.seconds_ns(self.sim.time)])
            return
        if self._phase == 'events':
            self._phase = 'state'
            events = self._publish_events()
            if events and lock.wants('navigation'):
                lock.publish_mark(t, 'navigation', (SWITCHER,),
                                  held=[wire.seconds_ns(ev.time) for ev in events])
            return
        self._phase = 'step'
        self._publish_scan_if_new()
        if self.sim.time + 1e-9 < self._next_publish:
            return
        self._next_publish = self.sim.time + self.period
        self._clock_pub.publish(ClockMsg(clock=messages.stamp(t)))
        meets = self._publish_state() or ('step' if lock.mode == 'step' else None)
        due = lock.belief_due(t)
        hold = meets or ('belief' if due and lock.wants('belief') else None)
        if hold or due:
            lock.publish_mark(t, hold, (SWITCHER,) if hold else (), belief=due,
                              held=[wire.seconds_ns(t)])

    def _publish_events(self) -> list:
        """The navigation events since the last call, on navigation_status."""
        events = self.sim.pop_nav_events()
        for ev in events:
            self._nav_pub.publish(String(data=wire.format_navigation_status(
                ev.time, ev.goal, ev.status, ev.reason)))
            if ev.status == 'aborted':
                self.get_logger().warning(f'navigation aborted: {ev.reason}')
        if self._lock is not None:
            self._lock.sent['navigation'] += len(events)
        return events

    def _publish_scan_if_new(self) -> None:
        if self.sim.scan is not None and self.sim.scan is not self._last_scan:
            self._last_scan = self.sim.scan
            self._publish_scan(self.sim.scan)

    def _publish_outputs(self) -> None:
        """A step's outputs after its observations: navigation events, scan, state."""
        self._publish_events()
        self._publish_scan_if_new()
        if self.sim.time + 1e-9 >= self._next_publish:
            self._next_publish = self.sim.time + self.period
            self._clock_pub.publish(ClockMsg(clock=messages.stamp(self.sim.time)))
            self._publish_state()

    def _publish_state(self) -> str | None:
        """Pose, battery, TF, markers, the human's room; lock-step: why the pose or the
        reading meets the switcher's horizon (None: they do not)."""
        sim, t = self.sim, messages.stamp(self.sim.time)
        pose, truth = sim.pose, sim.true_pose
        # volatile streams: a message nobody subscribes to is not even built
        self._readings = []
        if self._odom_pub.get_subscription_count():
            self._readings.append((self._odom_pub, messages.odometry(t, self.odom_frame, pose,
                                                                     sim.velocity)))
        self._readings.append((self._amcl_pub, messages.amcl_pose(t, truth)))  # latched
        for pub, msg in self._readings:
            pub.publish(msg)
        if self._tf_pub is not None and self._tf_pub.get_subscription_count():
            self._tf_pub.publish(messages.transforms(t, self.odom_frame, pose, truth))
        self._publish_markers()
        bat = sim.battery
        battery = messages.battery_state(t, bat, sim.docked)
        self._battery_pub.publish(battery)
        self._readings.append((self._battery_pub, battery))
        meets = None
        if self._lock is not None:
            lock, ns = self._lock, t.sec * 1_000_000_000 + t.nanosec
            lock.sent['pose'] = lock.sent['battery'] = ns + 1
            percent = 100.0 * float(np.float32(battery.percentage))  # as a subscriber reads it
            lock.reading(ns, percent)
            if lock.horizons[SWITCHER].pose.topic == wire.ODOM.name:
                meets = lock.state_meets(pose.x, pose.y, self.odom_frame, percent)
            else:
                meets = lock.state_meets(truth.x, truth.y, messages.MAP_FRAME, percent)
        if bat.empty_at is not None and not self._warned_empty:
            self._warned_empty = True
            self.get_logger().error(f'battery empty at t = {bat.empty_at:.2f} s: '
                                    'mission violated (G battery > 0)')
        if sim.human_room != self._truth:
            self._truth = sim.human_room
            self._truth_pub.publish(String(data=self._truth))
        return meets

    # -- something to see -----------------------------------------------------------------
    def _publish_map(self) -> None:
        t = messages.stamp(self.sim.time)
        self._map_pub.publish(messages.occupancy_grid(t, self.sim.grid.grid_fields()))
        self._static_markers_pub.publish(messages.marker_array(
            markers.static_markers(self.sim.fp, self.sim.time)))

    def _publish_scan(self, scan) -> None:
        self._scan_pub.publish(messages.laser_scan(scan, self.sim.lidar.start,
                                                   self.sim.config.sim.scan_rate))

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
        self._markers_pub.publish(messages.marker_array(markers.state_markers(
            sim.fp, sim.time, shown, path, self._belief, self._strategy)))

    def destroy_node(self):
        if self._lock is not None:
            lock = self._lock
            self.get_logger().info(
                f'lock-step ({lock.mode}): {sum(lock.holds.values())} holds '
                f'({", ".join(f"{k} {v}" for k, v in sorted(lock.holds.items()))}), '
                f'{lock.held_s:.1f} s wall in them, {lock.mark} marks, {lock.missed} '
                f'decisions where it did not hold, {lock.free} free charge steps, over '
                f'{self.sim.time:.1f} s simulated')
        self.sim.close()
        return super().destroy_node()


def main(args=None) -> int:
    """Entry point ``sim_node``: spin until SIGINT or shutdown; 2 on bad parameters."""
    return spin_main('sim_node', SimNode, args)


if __name__ == '__main__':
    sys.exit(main())
