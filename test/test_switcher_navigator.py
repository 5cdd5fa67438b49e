"""switcher_node's NavigateToPose output (issue 11, item 2): ``goal_output: action`` behind
the same interface as the goal_pose topic, with an injected fake action client (rclpy's
futures, the goal handle's and result's fields as rclpy and nav2_msgs have them), so each
answer of the server comes exactly when the test says; the give-up after ``goal_attempts``
failures, for both outputs; the one-line error without nav2_msgs (its import blocked).
rclpy's real ActionClient against a real NavigateToPose server, in this process and in
another: test_switcher_navigator_nav2.py.
"""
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
from std_msgs.msg import String

from rsr_ros.errors import ConfigError
from rsr_ros.nodes.goal_output import ACTION_NAME, GOAL_ATTEMPTS, navigate_to_pose
from rsr_ros.nodes.qos import EVENT_QOS
from rsr_ros.nodes.switcher_node import goal_yaw
from rsr_ros.runtime import wire

WAIT_S = 20.0
SUCCESS = TransitionCallbackReturn.SUCCESS
#: Makes ``import nav2_msgs`` fail as where it is not installed (a None in sys.modules).
BLOCK_NAV2 = "import sys; sys.modules['nav2_msgs'] = sys.modules['nav2_msgs.action'] = None; "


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
        handle.feedback = feedback_callback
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


def test_gives_up_after_goal_attempts_with_an_error(ros):
    client = FakeClient()
    node = ros.switcher(client, goal_attempts=3)
    for attempt in range(3):
        assert len(client.goals) == attempt + 1
        client.goals[-1].finish(GoalStatus.STATUS_ABORTED, 204, 'no valid path')
    assert len(client.goals) == 3 and node.resends['abort'] == 2
    output = node._output
    level, text = output.status()
    assert level == 'ERROR' and 'gave up after 3 failed attempts' in text
    assert 'aborted (error 204: no valid path)' in text
    ros.spin_until(lambda: DiagnosticStatus.ERROR in navigation_levels(ros),
                   'the give-up as a /diagnostics ERROR')
    for reason in ('overdue', 'period', 'replan', 'abort'):   # nothing goes out any more
        node._resend(reason)
    assert len(client.goals) == 3
    assert node.trigger_deactivate() == SUCCESS and node.trigger_activate() == SUCCESS
    assert len(client.goals) == 4 and output.status()[0] == 'OK'   # the goal, anew
    client.goals[-1].finish(GoalStatus.STATUS_ABORTED)
    assert len(client.goals) == 5 and output.failures == 1


def test_success_resets_the_count_and_feedback_is_kept(ros):
    client = FakeClient()
    node = ros.switcher(client, goal_attempts=2)
    client.goals[0].finish(GoalStatus.STATUS_ABORTED)
    feedback = navigate_feedback(recoveries=2, remaining=1.5)
    client.goals[1].feedback(feedback)
    assert node._output.feedback is feedback.feedback
    assert '2 Nav2 recoveries' not in node._output.status()[1]     # the abort's WARN first
    client.goals[1].finish(GoalStatus.STATUS_SUCCEEDED)
    assert node._output.failures == 0 and '2 Nav2 recoveries' in node._output.status()[1]
    client.goals[0].feedback(navigate_feedback(recoveries=5))   # an old goal's: ignored
    assert node._output.feedback is feedback.feedback
    node._resend('overdue')
    client.goals[2].finish(GoalStatus.STATUS_ABORTED)
    assert len(client.goals) == 4                   # one failure since the success


def test_topic_output_gives_up_too(ros):
    node = ros.switcher(goal_output='topic', goal_attempts=2)
    goal = node.runtime.goal
    aborted = String(data=wire.format_navigation_status(1.0, (goal.x, goal.y), 'aborted',
                                                        'stuck'))
    sent = node._output.goals
    node._on_navigation(aborted)
    assert node._output.goals == sent + 1           # re-published once
    node._on_navigation(aborted)
    level, text = node._output.status()
    assert node._output.goals == sent + 1 and level == 'ERROR' and 'aborted (stuck)' in text
    node._resend('period')
    assert node._output.goals == sent + 1


def test_destroy_cancels_the_active_goal(ros):
    client = FakeClient()
    node = ros.switcher(client)
    [first] = client.goals
    ros.executor.remove_node(node)
    ros.nodes.remove(node)
    node.destroy_node()
    assert first.canceled and client.destroyed and node._output.state == 'canceled'


def navigate_feedback(recoveries=0, remaining=0.0):
    """What rclpy hands a feedback callback: a FeedbackMessage (``feedback``)."""
    class Feedback:
        number_of_recoveries, distance_remaining = recoveries, remaining

    class Message:
        feedback = Feedback()
    return Message()


def test_action_without_nav2_msgs_is_a_one_line_error(ros, monkeypatch):
    monkeypatch.setitem(sys.modules, 'nav2_msgs', None)
    monkeypatch.setitem(sys.modules, 'nav2_msgs.action', None)
    with pytest.raises(ConfigError, match='nav2_msgs'):
        navigate_to_pose()
    with pytest.raises(ConfigError, match="goal_output 'action' needs nav2_msgs"):
        ros.switcher()
    out = subprocess.run(
        [sys.executable, '-c', BLOCK_NAV2 + 'from rsr_ros.nodes.switcher_node import main; '
         'sys.exit(main())', '--ros-args', '-p', f'bundle:={ros.bundle}', '-p',
         f'config:={ros.config}', '-p', 'goal_output:=action'],
        capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert lines == [lines[-1]] and 'nav2_msgs' in lines[-1] and 'Traceback' not in out.stderr


def test_goal_output_is_checked(ros):
    with pytest.raises(ConfigError, match='goal_output must be one of topic, action'):
        ros.switcher(goal_output='nav2')
    with pytest.raises(ConfigError, match='action_server_timeout'):
        ros.switcher(FakeClient(), action_server_timeout=-1.0)
    with pytest.raises(ConfigError, match='goal_attempts must be >= 1, got 0'):
        ros.switcher(FakeClient(), goal_attempts=0)
    assert ros.switcher(FakeClient())._output.attempts == GOAL_ATTEMPTS
