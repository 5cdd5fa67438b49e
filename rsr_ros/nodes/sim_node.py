"""sim_node: the pybullet service-robot simulator on ROS 2 (thin adapter over rsr_ros.sim).

Publishes ``/clock`` (simulated time; other nodes run with ``use_sim_time``), ``odom``,
``battery``, ``human_observation`` ("ROOM:seen" / "ROOM:not_seen", rsr_ros.runtime.wire)
and ``human_truth``; subscribes ``goal`` (PoseStamped in ``map``, mapped to the nearest
FloorPlan waypoint).  The stepping timer runs on the steady wall clock, never on /clock.
Topics, QoS and parameters are tabled in docs/sim.md.
"""
from __future__ import annotations

import math
import sys
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import BatteryState
from std_msgs.msg import String

from rsr_ros.errors import ConfigError, UsageError
from rsr_ros.nodes.common import (CLOCK_QOS, declare_parameters, OBSERVATION_QOS, parameter_values,
                                  spin_main, STATE_QOS, STREAM_QOS)
from rsr_ros.runtime import wire
from rsr_ros.sim.config import parse_schedule, SimConfig
from rsr_ros.sim.simulation import Simulation

#: Wall seconds between two stepping callbacks.
TICK_S = 0.01
#: At real_time_factor 0, one callback steps for at most this many wall seconds, so
#: subscriptions (goals) and SIGINT are served between batches.
BATCH_WALL_S = 0.02
#: At real_time_factor > 0, at most this many steps per callback (no catch-up spiral).
MAX_STEPS_PER_TICK = 500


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
    'wait_for_subscribers': ('', ParameterDescriptor(
        description='"topic:count,..." — hold simulated time at 0 (publishing only /clock) '
                    'until each topic has that many subscribers in the graph, so a recorder '
                    'sees the run from its first message; empty = start at once',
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
    parse_waits(values['wait_for_subscribers'])


def stamp(seconds: float) -> Time:
    sec = int(math.floor(seconds))
    return Time(sec=sec, nanosec=min(999_999_999, int(round((seconds - sec) * 1e9))))


def make_sim(values: dict) -> Simulation:
    """The core simulator from node parameters (ConfigError names a bad one)."""
    cfg = SimConfig.load(values['config'] or None, time_step=values['time_step'],
                         missed_detection=values['missed_detection'],
                         false_alarm=values['false_alarm'],
                         sensing_range=values['sensing_range'])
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
        self._clock_pub = self.create_publisher(ClockMsg, '/clock', CLOCK_QOS)
        self._odom_pub = self.create_publisher(Odometry, 'odom', STREAM_QOS)
        self._battery_pub = self.create_publisher(BatteryState, 'battery', STREAM_QOS)
        self._obs_pub = self.create_publisher(String, 'human_observation', OBSERVATION_QOS)
        self._truth_pub = self.create_publisher(String, 'human_truth', STATE_QOS)
        self.create_subscription(PoseStamped, 'goal', self._on_goal, STATE_QOS)
        self._next_publish = 0.0
        self._truth = None
        self._anchor = (time.monotonic(), self.sim.time)
        self._warned_empty = False
        self._waits = parse_waits(values['wait_for_subscribers'])
        self._timer = self.create_timer(TICK_S, self._tick,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        if not self._waits:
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

    # -- data flow ----------------------------------------------------------------------
    def _on_goal(self, msg: PoseStamped) -> None:
        if msg.header.frame_id not in ('map', ''):
            self.get_logger().warning(f'ignoring goal in frame {msg.header.frame_id!r}: '
                                      'expected map', throttle_duration_sec=5.0)
            return
        node = self.sim.goal_from_xy([msg.pose.position.x, msg.pose.position.y])
        try:
            self.sim.set_goal(node)
        except (UsageError, ValueError) as exc:
            self.get_logger().warning(f'ignoring goal: {exc}')
            return
        self.get_logger().info(f'goal {self.sim.fp.node_names[node]}')

    def _tick(self) -> None:
        """Step the simulation (as fast as possible, or to keep real_time_factor)."""
        if self._waits:
            self._waits = [(t, k) for t, k in self._waits if self.count_subscribers(t) < k]
            self._clock_pub.publish(ClockMsg(clock=stamp(self.sim.time)))
            if self._waits:
                return
            self.get_logger().info('all awaited subscribers present: starting')
            self._anchor = (time.monotonic(), self.sim.time)
            self._publish_state()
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
                self._obs_pub.publish(String(data=wire.format_observation(obs.room, obs.seen)))
        if self.sim.time + 1e-9 >= self._next_publish:
            self._next_publish = self.sim.time + self.period
            self._clock_pub.publish(ClockMsg(clock=stamp(self.sim.time)))
            self._publish_state()

    def _publish_state(self) -> None:
        sim, t = self.sim, stamp(self.sim.time)
        pose, (v, w) = sim.pose, sim.velocity
        odom = Odometry()
        odom.header.stamp, odom.header.frame_id, odom.child_frame_id = t, 'map', 'base_link'
        odom.pose.pose.position.x, odom.pose.pose.position.y = pose.x, pose.y
        odom.pose.pose.orientation.z = math.sin(0.5 * pose.yaw)
        odom.pose.pose.orientation.w = math.cos(0.5 * pose.yaw)
        odom.twist.twist.linear.x, odom.twist.twist.angular.z = float(v), float(w)
        self._odom_pub.publish(odom)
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
        for field in ('voltage', 'current', 'charge', 'capacity', 'design_capacity',
                      'temperature'):
            setattr(msg, field, math.nan)
        self._battery_pub.publish(msg)
        if bat.empty_at is not None and not self._warned_empty:
            self._warned_empty = True
            self.get_logger().error(f'battery empty at t = {bat.empty_at:.2f} s: '
                                    'mission violated (G battery > 0)')
        if sim.human_room != self._truth:
            self._truth = sim.human_room
            self._truth_pub.publish(String(data=self._truth))

    def destroy_node(self):
        self.sim.close()
        return super().destroy_node()


def main(args=None) -> int:
    """Entry point ``sim_node``: spin until SIGINT or shutdown; 2 on bad parameters."""
    return spin_main('sim_node', SimNode, args)


if __name__ == '__main__':
    sys.exit(main())
