"""switcher_node as a lifecycle node (issue 11, item 6): configure loads and verifies the
bundle, activate publishes goals, deactivate stops, cleanup drops the runtime."""
from conftest import RosHarness
from geometry_msgs.msg import PoseStamped
import pytest
import rclpy
from rclpy.lifecycle import TransitionCallbackReturn

from rsr_ros.errors import BundleError
from rsr_ros.nodes.belief_node import to_msg
from rsr_ros.nodes.qos import STATE_QOS

WAIT_S = 20.0
SUCCESS = TransitionCallbackReturn.SUCCESS


@pytest.fixture
def ros(files):
    r = RosHarness(WAIT_S, files)
    yield r
    r.close()


def test_transitions(ros):
    node = ros.switcher(autostart=False, goal_period=0.0)
    probe = ros.add(rclpy.create_node('lifecycle_probe', context=ros.context))
    goals = []
    probe.create_subscription(PoseStamped, 'goal_pose', goals.append, STATE_QOS)
    belief = probe.create_publisher(type(to_msg(['R1'], [1.0])), 'belief', STATE_QOS)
    assert node.runtime is None and not node.active
    for _ in range(20):
        ros.executor.spin_once(timeout_sec=0.01)
    assert goals == [] and belief.get_subscription_count() == 0     # unconfigured: silent

    assert node.trigger_configure() == SUCCESS
    assert node.runtime is not None and not node.active and goals == []
    assert node.trigger_activate() == SUCCESS
    ros.spin_until(lambda: goals and belief.get_subscription_count() == 1, 'goal, inputs')
    assert (goals[-1].pose.position.x, goals[-1].pose.position.y) == \
        (node.runtime.goal.x, node.runtime.goal.y)

    assert node.trigger_deactivate() == SUCCESS
    ros.spin_until(lambda: belief.get_subscription_count() == 0, 'inputs unsubscribed')
    n = len(goals)
    belief.publish(to_msg(['R1', 'R4', 'R8'], [0.1, 0.8, 0.1]))
    node._resend('period')
    for _ in range(20):
        ros.executor.spin_once(timeout_sec=0.01)
    assert len(goals) == n and node.runtime.p is None      # nothing consumed or sent

    assert node.trigger_activate() == SUCCESS
    ros.spin_until(lambda: len(goals) > n, 'the goal again on re-activation')
    assert node.trigger_deactivate() == SUCCESS
    assert node.trigger_cleanup() == SUCCESS and node.runtime is None


def test_configure_fails_on_a_bad_bundle_and_autostart_raises(ros, tmp_path):
    missing = str(tmp_path / 'none.json')
    node = ros.switcher(bundle=missing, autostart=False)
    assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
    assert isinstance(node.configure_error, BundleError) and 'none.json' in str(
        node.configure_error)
    with pytest.raises(BundleError, match='none.json'):
        ros.switcher(bundle=missing)
