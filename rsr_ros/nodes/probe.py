"""A test/benchmark client of switcher_node: publishes its inputs, timestamps its answers.

``rsr bench --only ros`` drives a switcher_node in another process through this probe, so
the benchmark itself (an app) stays free of rclpy.  Not a node users run.
"""
from __future__ import annotations

import time

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import BatteryState
from std_msgs.msg import String

from rsr_ros.nodes.belief_node import to_msg
from rsr_ros.nodes.qos import EVENT_QOS, OBSERVATION_QOS, STATE_QOS, STREAM_QOS
from rsr_ros.runtime import wire


class SwitcherProbe:
    """Publishers of belief/odom/battery/observation and subscriptions to goal/decision.

    ``arrived[topic]`` holds (callback ns, rmw receive ns, rmw source ns, message) per
    answer, on the clock of ``MessageInfo``'s rmw timestamps (``time.time_ns``)."""

    clock = staticmethod(time.time_ns)

    def __init__(self, name: str = 'switcher_probe'):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor.add_node(self.node)
        self.arrived = {'goal': [], 'decision': []}
        self.node.create_subscription(PoseStamped, wire.GOAL_POSE.name, self._stamp('goal'),
                                      STATE_QOS)
        self.node.create_subscription(String, wire.DECISION.name, self._stamp('decision'),
                                      EVENT_QOS)
        pub = self.node.create_publisher
        self.pubs = {
            'belief': pub(type(to_msg(['a'], [1.0])), wire.BELIEF.name, STATE_QOS),
            'odom': pub(Odometry, wire.ODOM.name, STREAM_QOS),
            'battery': pub(BatteryState, wire.BATTERY_STATE.name, STREAM_QOS),
            'obs': pub(String, wire.HUMAN_OBSERVATION.name, OBSERVATION_QOS)}

    def _stamp(self, topic):
        return lambda m, info: self.arrived[topic].append(
            (self.clock(), info['received_timestamp'], info['source_timestamp'], m))

    def matched(self) -> bool:
        """Every input publisher has a subscriber (discovery done)."""
        return all(p.get_subscription_count() > 0 for p in self.pubs.values())

    def spin_until(self, condition, what: str, timeout: float, alive=lambda: True) -> None:
        """Spin until ``condition()``; RuntimeError naming ``what`` on timeout or death."""
        deadline = time.monotonic() + timeout
        while not condition():
            if not alive():
                raise RuntimeError(f'switcher_node exited while waiting for {what}')
            if time.monotonic() > deadline:
                raise RuntimeError(f'timed out waiting for {what}')
            self.executor.spin_once(timeout_sec=0.001)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.005)

    def belief(self, labels, values) -> None:
        self.pubs['belief'].publish(to_msg(list(labels), [float(v) for v in values]))

    def pose(self, x: float, y: float, frame: str = 'map') -> None:
        msg = Odometry()
        msg.header.frame_id = frame
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
        self.pubs['odom'].publish(msg)

    def battery(self, fraction: float) -> None:
        self.pubs['battery'].publish(BatteryState(percentage=float(fraction)))

    def observation(self, room: str, seen: bool) -> None:
        self.pubs['obs'].publish(String(data=wire.format_observation(room, seen)))

    def decisions(self) -> list[dict]:
        """The /decision records received so far, parsed."""
        return [wire.parse_decision_record(m.data) for *_, m in self.arrived['decision']]

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
