"""belief_node and switcher_node as installed processes (colcon), driven over ROS by this test.

The test plays the robot: it publishes odom, battery and observations answering what the
switcher waits for, and checks every decision and the goal sequence against the core
runtime fed the same inputs (and the beliefs belief_node published).  It relays each new
belief to the switcher once the switcher has acknowledged it, so both runtimes see the
inputs in one order.
"""
import json
import subprocess
import time

from conftest import assert_clean_exit, install_env, stop, switcher_args
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import BatteryState
from std_msgs.msg import Float64MultiArray, String

from rsr_ros.bundle import format as bundles
from rsr_ros.domains.service_robot import ServiceRobot
from rsr_ros.runtime import wire
from rsr_ros.runtime.mission import MissionRuntime

#: Seconds to wait for discovery, for the nodes to start, or for a message.
WAIT_S = 20.0
#: Where the human is in each round the test plays.
HUMANS = ('R8', 'R4')
#: A probe subscription deep enough to see every goal of a burst.
GOALS_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
EVENTS_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
#: Seconds waited beyond what the charger needs for a rise (delivery jitter: the switcher
#: receives each reading a little after it is published).
RISE_MARGIN_S = 0.1
#: The switcher's belief subscription (state: latched, depth 1), fed by this test.
RELAY_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)


def start(install, exe, *ros_args, log):
    path = install / 'rsr_ros' / 'lib' / 'rsr_ros' / exe
    share = install / 'rsr_ros' / 'share' / 'rsr_ros' / 'config'
    return subprocess.Popen([str(path), '--ros-args', '--params-file', str(share / f'{exe}.yaml'),
                             *ros_args], env=install_env(install), stdout=log,
                            stderr=subprocess.STDOUT)


def test_belief_and_switcher_processes_follow_the_core(colcon_install, files, tmp_path):
    config, bundle_path = files
    logs = {n: open(tmp_path / f'{n}.log', 'w+') for n in ('belief_node', 'switcher_node')}
    procs = {'belief_node': start(colcon_install, 'belief_node', log=logs['belief_node']),
             'switcher_node': start(colcon_install, 'switcher_node',
                                    *switcher_args(files, pose_source='map'),
                                    '-r', 'belief:=belief_relay',
                                    log=logs['switcher_node'])}
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    node = rclpy.create_node('multiprocess_probe', context=context)
    executor.add_node(node)
    got = {'goal': [], 'decision': [], 'belief': []}
    node.create_subscription(PoseStamped, 'goal_pose', got['goal'].append, GOALS_QOS)
    node.create_subscription(String, 'decision', got['decision'].append, EVENTS_QOS)
    node.create_subscription(Float64MultiArray, 'belief', got['belief'].append, GOALS_QOS)
    stream = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
    odom_pub = node.create_publisher(Odometry, 'odom', stream)
    battery_pub = node.create_publisher(BatteryState, 'battery_state', stream)
    obs_pub = node.create_publisher(String, 'human_observation', EVENTS_QOS)
    relay_pub = node.create_publisher(Float64MultiArray, 'belief_relay', RELAY_QOS)

    def relay(msg):
        """Give belief_node's ``msg`` to the switcher; return once its reader has it."""
        relay_pub.publish(msg)
        assert relay_pub.wait_for_all_acked(Duration(seconds=WAIT_S)), 'belief not acked'

    def spin_until(condition, what):
        deadline = time.monotonic() + WAIT_S
        while not condition():
            for name, proc in procs.items():
                assert proc.poll() is None, f'{name} exited early: {read(name)}'
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            executor.spin_once(timeout_sec=0.01)

    def read(name):
        logs[name].flush()
        logs[name].seek(0)
        return logs[name].read()[-3000:]

    try:
        spin_until(lambda: odom_pub.get_subscription_count() > 0
                   and obs_pub.get_subscription_count() > 1
                   and battery_pub.get_subscription_count() > 0
                   and relay_pub.get_subscription_count() > 0, 'discovery')
        spin_until(lambda: got['belief'] and got['goal'], 'the first belief and goal')
        local = MissionRuntime(bundles.load(bundle_path), ServiceRobot.from_config(config),
                               belief_timeout=0.0)
        labels = list(local.labels)
        last_p = list(wire.decode_belief(got['belief'][-1]).values())
        before = local.goal             # strategy 1's goal: latched until the belief came
        relay(got['belief'][-1])
        local.on_belief(last_p, labels=labels)  # the start choice
        spin_until(lambda: got['goal'] and (got['goal'][-1].pose.position.x,
                                            got['goal'][-1].pose.position.y)
                   == (local.goal.x, local.goal.y), 'the goal of the start choice')
        expected = []
        clock = {'t': None, 'last': 100.0}     # the last reading (steady s) and its percent
        t0 = time.monotonic()

        def reading(fraction):
            """Two stamped readings, as a docked charger gives them: the rise takes its time
            at charge_per_second on the receiver's clock (the switcher's battery gate
            measures rates on its own steady clock, never on the stamps, and certifies
            nothing faster), so the test waits that long."""
            percent = 100.0 * float(np.float32(fraction))
            rise = max(0.0, percent - clock['last'])
            if clock['t'] is not None:
                ready = clock['t'] + rise / local.domain.battery.charge_per_second + RISE_MARGIN_S
                spin_until(lambda: time.monotonic() >= ready, "the charger's time")
            clock['t'] = time.monotonic()
            out = []
            for _ in range(2):
                msg = BatteryState(percentage=fraction)
                msg.header.stamp = node.get_clock().now().to_msg()
                battery_pub.publish(msg)
                out += local.on_battery(percent, now=time.monotonic() - t0).decisions
            clock['last'] = percent
            return out
        expected += reading(1.0)
        goals = [local.goal]
        for human in HUMANS:
            rounds = sum(d.g_next == local.domain.round_start for d in expected)
            while sum(d.g_next == local.domain.round_start for d in expected) == rounds:
                kind, arg = local.need
                if kind == 'arrival':
                    x, y = (float(v) for v in local.fp.positions[arg])
                    msg = Odometry()
                    msg.header.frame_id = 'map'
                    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
                    odom_pub.publish(msg)
                    new = local.on_pose(x, y).decisions
                elif kind == 'battery':
                    # half a level above the need: float32 rounding keeps the level
                    fraction = (arg + 0.5) * local.domain.battery.resolution / 100
                    new = reading(fraction)
                else:
                    assert kind == 'observation', local.waiting
                    seen = arg == human
                    n_beliefs = len(got['belief'])
                    obs_pub.publish(String(data=wire.format_observation(arg, seen)))
                    new = local.on_observation(arg, seen).decisions
                expected += new
                goals += [d.goal for d in new]
                spin_until(lambda: steps(got['decision']) >= len(expected), 'decisions')
                if kind == 'observation' and seen:  # belief_node ends the round: a new p
                    spin_until(lambda: any(
                        list(wire.decode_belief(m).values()) != last_p
                        for m in got['belief'][n_beliefs:]), 'the new belief')
                    last_p = list(wire.decode_belief(got['belief'][-1]).values())
                    relay(got['belief'][-1])    # after the switcher's steps for the sighting
                    local.on_belief(last_p, labels=labels)
        spin_until(lambda: len(got['goal']) >= len(dedupe(goals)), 'goals')
        executor.spin_once(timeout_sec=0.1)
        keys = ('kind', 'g', 'e', 'a', 'g_next', 'active', 'switched')
        published = [d for d in map(json.loads, (m.data for m in got['decision']))
                     if d['kind'] == 'step']
        assert [{k: d[k] for k in keys} for d in published] == \
            [{k: d.as_dict()[k] for k in keys} for d in expected]
        # the relay orders each new p after the sighting that caused it, as here: τ's
        # aside "(τ prefers ρj)" is the same too
        assert [d['reason'] for d in published] == [d.reason for d in expected]
        # the switcher re-sends its goal (new subscriber, period): repeats are one goal
        received = dedupe([(g.pose.position.x, g.pose.position.y) for g in got['goal']])
        want = [(g.x, g.y) for g in dedupe(goals)]
        if len(received) == len(want) + 1:  # the start choice moved strategy 1's goal
            assert received[0] == (before.x, before.y)
            received = received[1:]
        assert received == want
        rooms = [g.room for g in dedupe(goals)]
        assert {'R8', 'R4', 'dock'} <= set(rooms)
    finally:
        results = {name: stop(proc) for name, proc in procs.items()}
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
    for name, stopped in results.items():
        assert_clean_exit(stopped, name, log=read(name))


def steps(messages) -> int:
    return sum(json.loads(m.data)['kind'] == 'step' for m in messages)


def dedupe(goals):
    out = []
    for g in goals:
        if not out or out[-1] != g:
            out.append(g)
    return out
