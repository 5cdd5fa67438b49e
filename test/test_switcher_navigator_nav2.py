"""switcher_node's ``goal_output: action`` with rclpy's real ActionClient against a real
rclpy ActionServer of ``nav2_msgs/action/NavigateToPose`` (issue 19, item 7): accepted,
feedback, succeeded; aborted → re-sent, and the give-up after ``goal_attempts``; the goal
canceled on shutdown.  The server runs in its own context and thread (as bt_navigator runs
in its own process), and the last two tests run the switcher as a separate process.

nav2_msgs is Nav2's NavigateToPose as ``make venv`` builds it (tools/build_nav2_msgs.py),
or a ROS install's; where neither is importable these tests skip with the reason the
build wrote (e.g. no C compiler), never silently.
"""
import importlib.util
import math
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

from conftest import read_until, RosHarness, SIGINT_EXIT_SECONDS
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
import rclpy
from rclpy.action import ActionServer, CancelResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter

from rsr_ros.nodes.goal_output import ACTION_NAME, ActionGoalOutput, CANCEL_WAIT_S
from rsr_ros.nodes.qos import EVENT_QOS
from rsr_ros.nodes.switcher_node import goal_yaw, SwitcherNode

WAIT_S = 30.0
#: The stamp make writes beside .venv's build when it could not build nav2_msgs.
SKIPPED_STAMP = Path(sys.prefix) / '.nav2_msgs.skipped'
#: The feedback the server sends for every goal: m to go, recoveries so far.
REMAINING_M, RECOVERIES = 2.5, 1
#: The error the server's aborts carry (a planner's "no valid path").
ERROR_CODE, ERROR_MSG = 204, 'no valid path'


def nav2_skip_reason() -> str | None:
    """None where nav2_msgs imports; else why not, as make venv recorded it."""
    if importlib.util.find_spec('nav2_msgs') is not None:
        return None
    if SKIPPED_STAMP.is_file():
        return SKIPPED_STAMP.read_text().strip()
    return ('nav2_msgs is not importable: `make venv` builds it into .venv '
            '(tools/build_nav2_msgs.py); a ROS install has ros-jazzy-nav2-msgs')


pytestmark = pytest.mark.skipif(nav2_skip_reason() is not None,
                                reason=nav2_skip_reason() or '')


class NavServer:
    """A NavigateToPose server in its own context, spun by its own thread.

    Goal ``i`` publishes one feedback, waits for ``release`` (set unless ``gated``), then
    ends as ``outcomes[i]`` (the last one repeats): ``succeed``, ``abort`` (with ERROR_CODE)
    or ``hold`` (until canceled).  ``goals`` are the poses received, ``canceled`` the
    indices of the goals that ended canceled.
    """

    def __init__(self, outcomes, gated=False):
        from nav2_msgs.action import NavigateToPose
        self.action, self.outcomes = NavigateToPose, list(outcomes)
        self.goals, self.canceled = [], []
        self.behavior_trees = []
        self.release = threading.Event()
        if not gated:
            self.release.set()
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('fake_bt_navigator', context=self.context)
        self.server = ActionServer(
            self.node, NavigateToPose, ACTION_NAME, self._execute,
            cancel_callback=lambda handle: CancelResponse.ACCEPT,
            callback_group=ReentrantCallbackGroup())
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        try:
            self.executor.spin()
        except Exception:     # the context going down at close
            if self.context.ok():
                raise

    def _execute(self, handle):
        index = len(self.goals)
        self.goals.append(handle.request.pose)
        self.behavior_trees.append(handle.request.behavior_tree)
        feedback = self.action.Feedback(number_of_recoveries=RECOVERIES,
                                        distance_remaining=REMAINING_M)
        feedback.current_pose = handle.request.pose
        handle.publish_feedback(feedback)
        outcome = self.outcomes[min(index, len(self.outcomes) - 1)]
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline and not handle.is_cancel_requested and not (
                outcome != 'hold' and self.release.is_set()):
            time.sleep(0.01)
        if handle.is_cancel_requested:
            handle.canceled()
            self.canceled.append(index)
        elif outcome == 'succeed':
            handle.succeed()
        else:
            handle.abort()
            return self.action.Result(error_code=ERROR_CODE, error_msg=ERROR_MSG)
        return self.action.Result()

    def close(self):
        self.release.set()
        self.executor.shutdown(timeout_sec=5.0)
        self.server.destroy()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self.thread.join(timeout=5.0)


@pytest.fixture
def ros(files):
    r = RosHarness(WAIT_S)
    r.config, r.bundle = files
    r.servers = []

    def switcher(**params):
        values = {'bundle': r.bundle, 'config': r.config, 'belief_timeout': 0.0,
                  'goal_output': 'action', 'goal_period': 0.0,
                  'action_server_timeout': 10.0, **params}
        return r.add(SwitcherNode(
            context=r.context,
            parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]))

    def server(outcomes, gated=False):
        r.servers.append(NavServer(outcomes, gated))
        return r.servers[-1]
    r.switcher, r.server = switcher, server
    r.probe = r.add(rclpy.create_node('navigator_probe', context=r.context))
    r.diagnostics = []
    r.probe.create_subscription(DiagnosticArray, '/diagnostics', r.diagnostics.append, EVENT_QOS)
    yield r
    r.close()
    for s in r.servers:
        s.close()


def navigation(ros, level):
    """The texts of the switcher's ``navigation`` statuses at ``level`` received so far."""
    return [s.message for a in ros.diagnostics for s in a.status
            if s.name.endswith('navigation') and s.level == level]


def test_accepted_feedback_succeeded(ros):
    server = ros.server(['succeed'], gated=True)
    node = ros.switcher(behavior_tree='bt.xml')
    output = node._output
    assert isinstance(output, ActionGoalOutput)
    ros.spin_until(lambda: output.state == 'active' and output.feedback is not None,
                   'the goal accepted and its feedback')
    assert output.feedback.distance_remaining == pytest.approx(REMAINING_M)
    level, text = output.status()
    assert level == 'OK' and f'goal active ({RECOVERIES} Nav2 recoveries)' in text
    [pose] = server.goals
    goal = node.runtime.goal
    assert (pose.pose.position.x, pose.pose.position.y) == (goal.x, goal.y)
    assert pose.header.frame_id == 'map' and server.behavior_trees == ['bt.xml']
    q = pose.pose.orientation
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(goal_yaw(node.runtime.fp, goal.node))
    server.release.set()
    ros.spin_until(lambda: output.results == ['succeeded'], 'the goal succeeded')
    ros.spin_until(lambda: any('goal succeeded' in t for t in navigation(
        ros, DiagnosticStatus.OK)), 'the success on /diagnostics')
    assert len(server.goals) == 1 and node.resends['abort'] == 0


def test_aborted_is_resent_then_succeeds(ros):
    server = ros.server(['abort', 'succeed'])
    node = ros.switcher()
    ros.spin_until(lambda: node._output.results == ['aborted', 'succeeded'],
                   'abort, re-send, success')
    assert len(server.goals) == 2 and node.resends['abort'] == 1
    assert server.goals[1].pose.position.x == node.runtime.goal.x
    assert node._output.failures == 0 and node._output.status()[0] == 'OK'


def test_gives_up_after_goal_attempts(ros):
    server = ros.server(['abort'])
    node = ros.switcher(goal_attempts=3)
    ros.spin_until(lambda: node._output.error is not None, 'the give-up')
    assert node._output.results == ['aborted'] * 3 and node.resends['abort'] == 2
    ros.spin_until(lambda: navigation(ros, DiagnosticStatus.ERROR), 'an ERROR diagnostic')
    [text] = set(navigation(ros, DiagnosticStatus.ERROR))
    assert f'aborted (error {ERROR_CODE}: {ERROR_MSG})' in text
    assert 'gave up after 3 failed attempts' in text
    end = time.monotonic() + 2.0                # four ticks: nothing is sent any more
    while time.monotonic() < end:
        ros.executor.spin_once(timeout_sec=0.05)
    assert len(server.goals) == 3


def test_cancel_on_shutdown(ros):
    server = ros.server(['hold'])
    node = ros.switcher()
    ros.spin_until(lambda: node._output.state == 'active', 'the goal accepted')
    ros.executor.remove_node(node)
    ros.nodes.remove(node)
    start = time.monotonic()
    node.destroy_node()
    assert time.monotonic() - start < CANCEL_WAIT_S     # the server's answer, not a timeout
    deadline = time.monotonic() + WAIT_S
    while not server.canceled and time.monotonic() < deadline:
        time.sleep(0.02)
    assert server.canceled == [0] and node._output.state == 'canceled'


def start_switcher(ros, *params):
    """switcher_node as its own process (``goal_output action``), output piped."""
    args = [f'bundle:={ros.bundle}', f'config:={ros.config}', 'goal_output:=action',
            'goal_period:=0.0', 'belief_timeout:=0.0', 'action_server_timeout:=20.0', *params]
    cmd = [sys.executable, '-m', 'rsr_ros.nodes.switcher_node', '--ros-args']
    for arg in args:
        cmd += ['-p', arg]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def stop(proc) -> tuple[int, str, float]:
    """SIGINT the process: (exit code, the rest of its output, seconds it took)."""
    start = time.monotonic()
    proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=SIGINT_EXIT_SECONDS + 5.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out.decode(errors='replace'), time.monotonic() - start


def test_other_process_abort_resend_feedback_cancel_on_sigint(ros):
    server = ros.server(['abort', 'hold'])
    proc = start_switcher(ros)
    try:
        seen = read_until(proc, 'NavigateToPose server', WAIT_S)
        seen = read_until(proc, 're-sending it', WAIT_S, seen)    # the abort's warning
        deadline = time.monotonic() + WAIT_S
        while len(server.goals) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(server.goals) == 2, seen
    finally:
        code, out, took = stop(proc)
    out = seen + out
    assert code == 0 and 'Traceback' not in out, out[-3000:]
    assert took < SIGINT_EXIT_SECONDS, out[-3000:]
    assert f'aborted (error {ERROR_CODE}: {ERROR_MSG})' in out
    assert 'NavigateToPose goal canceled (shutdown)' in out, out[-3000:]
    assert server.canceled == [1]


def test_other_process_gives_up(ros):
    server = ros.server(['abort'])
    proc = start_switcher(ros, 'goal_attempts:=2')
    try:
        seen = read_until(proc, 'gave up after 2 failed attempts', WAIT_S)
        time.sleep(1.0)                         # two ticks: no third goal
        assert len(server.goals) == 2, seen
    finally:
        code, out, _ = stop(proc)
    assert code == 0 and 'Traceback' not in seen + out, (seen + out)[-3000:]
    assert 'canceled (shutdown)' not in out     # nothing was being pursued
