"""Over ROS: a spoofed or stale BatteryState does not make switcher_node certify a charge.

Issue 10, finding 2, end to end through the node's subscription, its runtime and its
``/diagnostics``; then two consistent docked readings do certify the charge, so the test
tells the two apart.  Issue 19, probe 2: stamps forged ahead of the switcher's clock, and
a burst of readings, certify nothing the receiver's clock does not allow.
"""
import json
import time

from conftest import RosHarness
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
import pytest
import rclpy
from sensor_msgs.msg import BatteryState
from std_msgs.msg import String

from rsr_ros.nodes.qos import EVENT_QOS, OBSERVATION_QOS, STREAM_QOS
from rsr_ros.runtime import wire
from rsr_ros.runtime.battery import NOISE_TOL

#: Seconds to wait for discovery or a message.
WAIT_S = 15.0
#: battery_timeout of the node under test (s, wall clock).
TIMEOUT_S = 1.0
#: How far ahead of the switcher's clock issue 19's spoofs are stamped (s).
FORGED_S = 100.0
#: Seconds waited beyond what the charger needs for a rise (the node's clock runs on).
CLOCK_MARGIN_S = 0.5


@pytest.fixture
def ros(files):
    r = RosHarness(WAIT_S, files)
    r.node = r.switcher(battery_timeout=TIMEOUT_S, pose_source='map')
    probe = r.add(rclpy.create_node('battery_probe', context=r.context))
    r.decisions, r.diagnostics = [], []
    probe.create_subscription(String, 'decision', lambda m: r.decisions.append(
        json.loads(m.data)), EVENT_QOS)
    probe.create_subscription(DiagnosticArray, '/diagnostics', r.diagnostics.append,
                              EVENT_QOS)
    r.odom = probe.create_publisher(Odometry, 'odom', STREAM_QOS)
    r.battery = probe.create_publisher(BatteryState, 'battery_state', STREAM_QOS)
    r.obs = probe.create_publisher(String, 'human_observation', OBSERVATION_QOS)
    r.spin_until(lambda: all(p.get_subscription_count() > 0
                             for p in (r.odom, r.battery, r.obs)), 'discovery')
    yield r
    r.close()


def reading(percent: float, stamp_s: float) -> BatteryState:
    msg = BatteryState()
    msg.percentage = percent / 100.0
    msg.header.stamp.sec = int(stamp_s)
    msg.header.stamp.nanosec = int(round((stamp_s - int(stamp_s)) * 1e9))
    return msg


def charges(ros) -> int:
    return sum(d.get('output_name') == 'charge' for d in ros.decisions)


def drive_to_charge_need(ros):
    """Poses and looks over ROS until the node waits to charge at the dock."""
    rt = ros.node.runtime
    for _ in range(50):
        kind, arg = rt.need
        if kind == 'battery':
            return
        n = len(ros.decisions)
        if kind == 'arrival':
            msg = Odometry()
            msg.header.frame_id = 'map'
            msg.pose.pose.position.x, msg.pose.pose.position.y = \
                (float(v) for v in rt.fp.positions[arg])
            ros.odom.publish(msg)
        else:
            assert kind == 'observation', rt.waiting
            ros.obs.publish(String(data=wire.format_observation(arg, False)))
        ros.spin_until(lambda: len(ros.decisions) > n, f'a step after {kind}')
    raise AssertionError('no charge need')


def test_spoofed_and_stale_readings_certify_no_charge_over_ros(ros):
    drive_to_charge_need(ros)
    rt = ros.node.runtime
    need = rt.need[1] * rt.domain.battery.resolution
    real = float(rt.states.level[rt.g]) * rt.domain.battery.resolution
    base = 1000.0                                   # the battery driver's clock (s)
    ros.battery.publish(reading(real, base))
    ros.battery.publish(reading(100.0, base + 0.1))             # 4 %/s cannot do that
    ros.spin_until(lambda: ros.node.rejected['battery'] >= 1, 'the spoof rejected')
    # physically possible in the time the receiver saw (its clock, not the stamps), alone
    until = time.monotonic() + (need + 0.5 - real) / rt.gate.charge_per_second + CLOCK_MARGIN_S
    ros.spin_until(lambda: time.monotonic() > until, "the charger's time")
    ros.battery.publish(reading(need + 0.5, base + 60.0))
    ros.spin_until(lambda: rt.gate.accepted >= 2, 'the lone reading')
    ros.spin_until(lambda: rt.gate.measured(rt.now) is None, 'the reading expired')
    assert charges(ros) == 0 and rt.need[0] == 'battery'
    ros.spin_until(lambda: any(
        s.name.endswith('battery input') and s.level == DiagnosticStatus.WARN
        for a in ros.diagnostics for s in a.status), 'a WARN on /diagnostics')
    # the same charge, certified the way a real dock reports it: two consistent readings
    ros.battery.publish(reading(need + 0.5, base + 61.0))
    ros.battery.publish(reading(need + 0.5, base + 61.5))
    ros.spin_until(lambda: charges(ros) >= 1, 'a certified charge step')


def now_s(ros) -> float:
    return ros.node.get_clock().now().nanoseconds * 1e-9


def readings_handled(ros, n: int) -> None:
    """Spin until the switcher has accepted or rejected ``n`` readings in all."""
    ros.spin_until(lambda: ros.node.runtime.gate.accepted + ros.node.rejected['battery'] >= n,
                   f'{n} readings handled')


def test_forged_stamps_certify_no_charge_over_ros(ros):
    """Issue 19, probe 2, through the subscription: spoofs stamped 100 s ahead of the
    switcher's clock are rejected; the node passes its own time, not the sender's."""
    drive_to_charge_need(ros)
    rt = ros.node.runtime
    real = float(rt.states.level[rt.g]) * rt.domain.battery.resolution
    level = rt.state['battery_level']
    assert rt.gate.accepted == ros.node.rejected['battery'] == 0
    t = now_s(ros)
    for k in range(2):
        ros.battery.publish(reading(real, t + 0.01 * k))
    readings_handled(ros, 2)
    for k in range(2):                              # the spoofs: 100 %, 100 s in the future
        ros.battery.publish(reading(100.0, t + FORGED_S + 0.01 * k))
    readings_handled(ros, 4)
    assert ros.node.rejected['battery'] == 2
    assert 'ahead of the receiver' in rt.gate.last_rejection[1]
    ros.battery.publish(reading(100.0, 0.0))        # unstamped: the receiver's Δt judges it
    readings_handled(ros, 5)
    assert 'charge_per_second' in rt.gate.last_rejection[1]
    for k in range(4):                              # the real battery again
        ros.battery.publish(reading(real, now_s(ros)))
    readings_handled(ros, 9)
    assert rt.gate.accepted == 6 and ros.node.rejected['battery'] == 3
    assert charges(ros) == 0 and rt.state['battery_level'] == level
    assert rt.need[0] == 'battery' and rt.goal.node == rt.domain.dock
    ros.spin_until(lambda: any(
        s.name.endswith('battery input') and s.level == DiagnosticStatus.WARN
        and 'rejected' in s.message for a in ros.diagnostics for s in a.status),
        'a WARN naming the rejection')


@pytest.mark.parametrize('n', [20])
def test_a_burst_of_readings_certifies_no_charge_over_ros(ros, n):
    """N readings, each a noise step above the last, published at once: on main the last
    two certified real + (N - 1) × 0.5 % (a charge step); now the ceiling holds."""
    drive_to_charge_need(ros)
    rt = ros.node.runtime
    real = float(rt.states.level[rt.g]) * rt.domain.battery.resolution
    need = rt.need[1] * rt.domain.battery.resolution
    assert real + (n - 1) * NOISE_TOL >= need + 1.0, 'the burst would certify the need'
    t = now_s(ros)
    ros.battery.publish(reading(real, t))
    ros.battery.publish(reading(real, t + 0.001))
    readings_handled(ros, 2)
    for k in range(1, n + 1):
        ros.battery.publish(reading(real + k * NOISE_TOL, t + 0.002 + 1e-4 * k))
    ros.spin_until(lambda: rt.gate.last.raw > real + (n - 1) * NOISE_TOL - 1e-3,
                   'the burst received')
    assert charges(ros) == 0 and rt.need[0] == 'battery'
    assert rt.gate.certified_level(rt.now) < rt.need[1]
