"""switcher_node's NavigateToPose output (issue 11, item 2): ``goal_output: action`` behind
the same interface as the goal_pose topic.  nav2_msgs is not installable here (not on
PyPI), so the node runs with an injected fake action client (rclpy's futures, the goal
handle's and result's fields as rclpy and nav2_msgs have them); the real client's test at
the end runs only where nav2_msgs is importable (docs/ros.md).
"""
import importlib.util
import math
import subprocess
import sys

from action_msgs.msg import GoalStatus
from conftest import RosHarness
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
import rclpy
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.task import Future

from rsr_ros.errors import ConfigError
from rsr_ros.nodes.common import EVENT_QOS
from rsr_ros.nodes.goal_output import ACTION_NAME, ActionGoalOutput, navigate_to_pose
from rsr_ros.nodes.switcher_node import goal_yaw

WAIT_S = 20.0
SUCCESS = TransitionCallbackReturn.SUCCESS
HAVE_NAV2 = importlib.util.find_spec('nav2_msgs') is not None


class FakeGoal:
    """NavigateToPose.Goal's fields."""

    def __init__(self):
        self.pose, self.behavior_tree = None, ''


class FakeResult:
    """NavigateToPose.Result's fields (Jazzy: error_code, error_msg)."""

    def __init__(self, error_code=0, error_msg=''):
        self.error_code, self.error_msg = error_code, error_msg


class FakeResponse:
    """What rclpy's get_result_async future holds: ``status`` and ``result``."""

    def __init__(self, status, result=None):
        self.status, self.result = status, result or FakeResult()


class FakeHandle:
    """A ClientGoalHandle: ``accepted``, ``get_result_async``, ``cancel_goal_async``."""

    def __init__(self, goal, accepted=True):
        self.goal, self.accepted, self.canceled = goal, accepted, False
        self.result = Future()

    def get_result_async(self):
        return self.result

    def cancel_goal_async(self):
        self.canceled = True
        done = Future()
        done.set_result(None)
        return done

    def finish(self, status, code=0, text=''):
        self.result.set_result(FakeResponse(status, FakeResult(code, text)))


class FakeClient:
    """An ActionClient that a test answers: goals are kept, responses held or accepted."""

    def __init__(self, ready=True, accept=True):
        self.ready, self.accept = ready, accept
        self.waited, self.goals, self.responses = [], [], []
        self.destroyed = False

    def wait_for_server(self, timeout_sec=None):
        self.waited.append(timeout_sec)
        return self.ready

    def server_is_ready(self):
        return self.ready

    def send_goal_async(self, goal, feedback_callback=None):
        handle = FakeHandle(goal, self.accept is not False)
        self.goals.append(handle)
        response = Future()
        self.responses.append(response)
        if self.accept is not None:         # None: the test answers later
            response.set_result(handle)
        return response

    def destroy(self):
        self.destroyed = True


class Ros(RosHarness):
    """The harness whose switcher sends NavigateToPose goals through ``client`` (a fake)."""

    def switcher(self, client=None, **params):
        return super().switcher(action_client=None if client is None else (client, FakeGoal),
                                **{'goal_output': 'action', 'goal_period': 0.0, **params})


@pytest.fixture
def ros(files):
    r = Ros(WAIT_S, files)
    r.probe = r.add(rclpy.create_node('navigator_probe', context=r.context))
    r.diagnostics = []
    r.probe.create_subscription(DiagnosticArray, '/diagnostics', r.diagnostics.append, EVENT_QOS)
    yield r
    r.close()


def navigation_levels(ros):
    return [s.level for a in ros.diagnostics for s in a.status if s.name.endswith('navigation')]


def test_goal_abort_cancel_resend_and_success(ros):
    client = FakeClient()
    node = ros.switcher(client, action_server_timeout=2.5, behavior_tree='bt.xml')
    assert client.waited == [2.5]                   # wait_for_server at activation
    assert '/goal_pose' not in {p.topic_name for p in node.publishers}   # no second goal
    [first] = client.goals
    goal = node.runtime.goal
    pose = first.goal.pose
    assert (pose.pose.position.x, pose.pose.position.y) == (goal.x, goal.y)
    assert pose.header.frame_id == 'map' and first.goal.behavior_tree == 'bt.xml'
    q = pose.pose.orientation                       # the same pose as the topic's
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(goal_yaw(node.runtime.fp, goal.node))
    ros.spin_until(lambda: DiagnosticStatus.OK in navigation_levels(ros), 'an OK status')

    first.finish(GoalStatus.STATUS_ABORTED, 999, 'no valid path')
    assert len(client.goals) == 2 and node.resends['abort'] == 1      # re-sent at once
    assert client.goals[1].goal.pose.pose.position.x == goal.x
    level, text = node._output.status()
    assert level == 'WARN' and 'aborted (error 999: no valid path)' in text
    ros.spin_until(lambda: DiagnosticStatus.WARN in navigation_levels(ros),
                   'the abort as a /diagnostics WARN')

    client.goals[1].finish(GoalStatus.STATUS_CANCELED)  # canceled by someone else
    assert len(client.goals) == 3 and node.resends['abort'] == 2
    client.goals[2].finish(GoalStatus.STATUS_SUCCEEDED)
    assert len(client.goals) == 3 and node._output.status()[0] == 'OK'
    assert node._output.results == ['aborted', 'canceled', 'succeeded']


def test_a_preempted_goal_is_ignored_and_a_rejected_one_retried(ros):
    client = FakeClient()
    node = ros.switcher(client)
    [first] = client.goals
    node._resend('overdue')                         # a new goal preempts the first
    assert len(client.goals) == 2
    first.finish(GoalStatus.STATUS_ABORTED)         # bt_navigator aborts a preempted goal
    assert len(client.goals) == 2 and node.resends['abort'] == 0
    node._resend('period')                          # an active goal is not re-sent
    node._resend('subscriber')
    assert len(client.goals) == 2

    client.accept = False                           # the server rejects the next goal
    node._resend('overdue')
    assert node._output.state == 'rejected' and node._output.status()[0] == 'WARN'
    client.accept = True
    node._resend('period')                          # tried again on the period
    assert len(client.goals) == 4 and node._output.state == 'active'


def test_no_server_at_activation_then_the_goal_goes_out(ros):
    client = FakeClient(ready=False)
    node = ros.switcher(client, action_server_timeout=0.0)
    assert client.waited == [] and client.goals == []       # 0: no wait
    level, text = node._output.status()
    assert level == 'WARN' and 'not available' in text and ACTION_NAME in text
    client.ready = True
    ros.spin_until(lambda: client.goals, 'the goal once the server is there (tick)')
    assert node._output.status()[0] == 'OK'


def test_deactivate_cancels_and_activate_sends_again(ros):
    client = FakeClient()
    node = ros.switcher(client, autostart=False)
    assert node.trigger_configure() == SUCCESS and client.goals == []
    assert node.trigger_activate() == SUCCESS
    [first] = client.goals
    assert node.trigger_deactivate() == SUCCESS
    assert first.canceled
    first.finish(GoalStatus.STATUS_CANCELED)        # our own cancel: nothing re-sent
    assert len(client.goals) == 1 and node.resends['abort'] == 0
    assert node.trigger_activate() == SUCCESS and len(client.goals) == 2
    client.accept = None                            # the server answers after deactivate
    node._resend('overdue')
    assert node.trigger_deactivate() == SUCCESS
    late = client.goals[-1]
    client.responses[-1].set_result(late)
    assert late.canceled                            # accepted late: canceled at once
    ros.executor.remove_node(node)
    ros.nodes.remove(node)
    node.destroy_node()
    assert client.destroyed


def test_action_without_nav2_msgs_is_a_one_line_error(ros):
    if HAVE_NAV2:
        pytest.skip('nav2_msgs is importable here')
    with pytest.raises(ConfigError, match='nav2_msgs'):
        navigate_to_pose()
    with pytest.raises(ConfigError, match="goal_output 'action' needs nav2_msgs"):
        ros.switcher()
    out = subprocess.run(
        [sys.executable, '-m', 'rsr_ros.nodes.switcher_node', '--ros-args', '-p',
         f'bundle:={ros.bundle}', '-p', f'config:={ros.config}', '-p', 'goal_output:=action'],
        capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert lines == [lines[-1]] and 'nav2_msgs' in lines[-1] and 'Traceback' not in out.stderr


def test_goal_output_is_checked(ros):
    with pytest.raises(ConfigError, match='goal_output must be one of topic, action'):
        ros.switcher(goal_output='nav2')
    with pytest.raises(ConfigError, match='action_server_timeout'):
        ros.switcher(FakeClient(), action_server_timeout=-1.0)


@pytest.mark.skipif(not HAVE_NAV2, reason='nav2_msgs is not importable (not on PyPI)')
def test_real_action_client_against_an_action_server(ros):
    """Full installs only: rclpy's ActionClient and ActionServer with NavigateToPose; the
    server aborts the first goal and lets the re-sent one succeed."""
    from rclpy.action import ActionServer
    NavigateToPose = navigate_to_pose()
    goals = []

    def execute(handle):
        goals.append(handle.request.pose)
        if len(goals) == 1:
            handle.abort()
        else:
            handle.succeed()
        return NavigateToPose.Result()
    server = ActionServer(ros.probe, NavigateToPose, ACTION_NAME, execute)
    node = ros.switcher(action_server_timeout=10.0)
    assert isinstance(node._output, ActionGoalOutput)
    ros.spin_until(lambda: node._output.results == ['aborted', 'succeeded'],
                   'abort, re-send, success')
    assert len(goals) == 2 and node.resends['abort'] == 1
    assert goals[1].pose.position.x == node.runtime.goal.x
    server.destroy()
