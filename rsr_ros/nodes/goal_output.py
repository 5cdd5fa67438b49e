"""Where switcher_node sends the room goal: a PoseStamped on ``goal_pose`` (default, any
navigator) or a Nav2 ``NavigateToPose`` action goal (``goal_output: action``).

Both take the same PoseStamped and answer the same calls (:class:`GoalOutput`): ``send``
a new goal, ``resend`` the current one (a reason: ``period``, ``subscriber``, ``abort``,
``overdue``), ``poll`` on the node's tick, ``activate`` / ``deactivate`` with the node's
lifecycle, and ``status`` for ``/diagnostics``.  The action output reports a goal that ends
aborted or canceled through ``on_failed``, as ``navigation_status`` does for the topic; the
node asks ``failed`` whether to re-send it: after ``attempts`` failures in a row the output
gives up (an ERROR, no re-sends until the goal changes).  On ``destroy`` the action output
cancels the goal it pursues, so a stopped switcher does not leave Nav2 driving on.
"""
from __future__ import annotations

import time

from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
import rclpy
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import SingleThreadedExecutor

from rsr_ros.errors import ConfigError
from rsr_ros.nodes.qos import publisher, STATE_QOS
from rsr_ros.runtime import wire

#: The ``goal_output`` parameter's values.
GOAL_OUTPUTS = ('topic', 'action')
#: Nav2's bt_navigator serves NavigateToPose under this name (remappable with -r).
ACTION_NAME = 'navigate_to_pose'
#: Default of the ``goal_attempts`` parameter: goals of one room goal that may fail in a row
#: (the first and four re-sends; bt_navigator has run its own recoveries inside each).
GOAL_ATTEMPTS = 5
#: Wall s ``destroy`` waits for the server to accept a pending goal and answer its cancel.
CANCEL_WAIT_S = 2.0
#: CancelGoal.Response.return_code → its name (action_msgs/srv/CancelGoal).
CANCEL_CODES = {0: 'ERROR_NONE', 1: 'ERROR_REJECTED', 2: 'ERROR_UNKNOWN_GOAL_ID',
                3: 'ERROR_GOAL_TERMINATED'}
#: GoalStatus value → the name logged.
STATUS_NAMES = {GoalStatus.STATUS_SUCCEEDED: 'succeeded', GoalStatus.STATUS_ABORTED: 'aborted',
                GoalStatus.STATUS_CANCELED: 'canceled', GoalStatus.STATUS_UNKNOWN: 'unknown'}


def navigate_to_pose():
    """``nav2_msgs.action.NavigateToPose``, or a one-line ConfigError when it cannot be
    imported (nav2_msgs is in full ROS installs only, not on PyPI)."""
    try:    # optional: only goal_output 'action' needs Nav2's interfaces
        from nav2_msgs.action import NavigateToPose
    except ImportError:
        raise ConfigError("goal_output 'action' needs nav2_msgs (NavigateToPose), which is "
                          'not importable here: install ros-<distro>-nav2-msgs or use '
                          'goal_output topic') from None
    return NavigateToPose


class GoalOutput:
    """The interface both outputs offer; ``warning`` (a text) makes ``status`` a WARN,
    ``error`` (set when ``attempts`` goals in a row failed) an ERROR."""

    name = ''
    kind = ''           # what a goal is called in the logs

    def __init__(self, node, attempts: int = GOAL_ATTEMPTS):
        self._node = node
        self.attempts = int(attempts)
        self.warning: str | None = None
        self.error: str | None = None
        self.goals = 0              # goals sent (new ones and re-sends)
        self.failures = 0           # failed goals in a row since the last new goal

    def failed(self, why: str) -> bool:
        """The navigator gave the current goal up (``why``): True to re-send it; False,
        with ``error`` set and logged, once ``attempts`` goals in a row failed (nothing
        is sent again until a new goal: the goal changes, or the node is activated)."""
        self.failures += 1
        if self.failures < self.attempts:
            return True
        self.error = f'{self.kind} goal {why}: gave up after {self.failures} failed ' \
                     f'attempts in a row (goal_attempts {self.attempts}); no re-send until ' \
                     'the goal changes'
        self._node.get_logger().error(self.error)
        return False

    def _new_goal(self) -> None:
        """A new goal: the failure count and the give-up end."""
        self.warning = self.error = None
        self.failures = 0

    def activate(self) -> None:
        """The node became active (goals may be sent)."""

    def deactivate(self) -> None:
        """The node is going inactive: no goal is pursued any longer."""

    def send(self, msg: PoseStamped) -> bool:
        """A new goal; True if it went out."""
        raise NotImplementedError

    def resend(self, msg: PoseStamped, reason: str) -> bool:
        """The current goal again (``reason``); True if it went out."""
        raise NotImplementedError

    def poll(self) -> None:
        """Called on the node's tick (send what waits for a server)."""

    def status(self) -> tuple[str, str]:
        """('OK' | 'WARN', text) for the node's ``navigation`` diagnostic."""
        raise NotImplementedError

    def destroy(self) -> None:
        """Free what the node does not free itself (an action client)."""


class TopicGoalOutput(GoalOutput):
    """PoseStamped on ``goal_pose`` (STATE_QOS, overridable): every send publishes, and a
    new subscriber calls ``on_subscriber`` (Nav2's bt_navigator subscribes volatile: it
    gets no latched goal)."""

    name = 'topic'
    kind = wire.GOAL_POSE.name

    def __init__(self, node, on_subscriber, attempts: int = GOAL_ATTEMPTS):
        super().__init__(node, attempts)
        self._pub = publisher(node, PoseStamped, wire.GOAL_POSE.name, STATE_QOS,
                              event_callbacks=PublisherEventCallbacks(matched=on_subscriber))

    def send(self, msg: PoseStamped) -> bool:
        self._new_goal()
        return self.resend(msg, 'new')

    def resend(self, msg: PoseStamped, reason: str) -> bool:
        if self.error:
            return False                # gave up: each goal_pose would restart Nav2
        self._pub.publish(msg)
        self.goals += 1
        return True

    def status(self) -> tuple[str, str]:
        if self.error:
            return 'ERROR', self.error
        if self.warning:
            return 'WARN', self.warning
        return 'OK', f'goal_pose: {self.goals} goals published, ' \
                     f'{self._pub.get_subscription_count()} subscribers'


class ActionGoalOutput(GoalOutput):
    """Nav2's NavigateToPose action: each new goal preempts the last (bt_navigator aborts
    the preempted one: a result of any goal but the current one is ignored); a result
    ABORTED or CANCELED of the current goal calls ``on_failed(why)`` (the node asks
    ``failed`` and warns and re-sends, or gives up); a rejected goal is a warning and is
    tried again on the ``period`` re-send.  Feedback of the current goal is kept
    (``feedback``) and a new Nav2 recovery logged; ``destroy`` cancels the current goal.

    ``client``: rclpy's ``ActionClient`` for NavigateToPose, or an object with its
    ``wait_for_server``, ``server_is_ready``, ``send_goal_async`` and ``destroy`` (tests;
    the futures and goal handles as rclpy's); ``goal_class``
    builds the goal (``NavigateToPose.Goal``: ``pose``, ``behavior_tree``).
    """

    name = 'action'
    kind = 'NavigateToPose'

    def __init__(self, node, client, goal_class, on_failed, *, server_timeout: float,
                 behavior_tree: str = '', action_name: str = ACTION_NAME,
                 attempts: int = GOAL_ATTEMPTS):
        super().__init__(node, attempts)
        self.client, self._goal_class, self._on_failed = client, goal_class, on_failed
        self.server_timeout, self.behavior_tree = float(server_timeout), behavior_tree
        self.action_name = action_name
        self._msg: PoseStamped | None = None    # the goal to pursue
        self._token = 0                         # counts sends: older responses are stale
        self._handle = None                     # the current goal's handle, once accepted
        self._pending = None                    # the current goal's send_goal_async future
        self.feedback = None                    # the current goal's last feedback
        self.state = 'idle'     # idle | waiting (for the server) | sent | active | succeeded
        #                         | aborted | canceled | rejected
        self.results: list[str] = []            # every current goal's end, in order

    def activate(self) -> None:
        """Wait up to ``server_timeout`` s (wall) for the server; say if it is not there."""
        log = self._node.get_logger()
        if self.server_timeout > 0.0 and self.client.wait_for_server(
                timeout_sec=self.server_timeout):
            log.info(f'NavigateToPose server {self.action_name!r} ready')
        elif not self.client.server_is_ready():
            log.warning(f'NavigateToPose server {self.action_name!r} not available after '
                        f'{self.server_timeout:.1f} s (is Nav2 active?): the goal is sent '
                        'once it is')

    def deactivate(self) -> None:
        """Cancel the goal being pursued (its result is then ignored)."""
        handle, self._handle = self._handle, None
        self._token += 1
        self._msg = None
        if handle is not None and self.state in ('sent', 'active'):
            handle.cancel_goal_async()
            self._node.get_logger().info('NavigateToPose goal canceled (inactive)')
        self.state = 'idle'

    def send(self, msg: PoseStamped) -> bool:
        self._new_goal()
        self._msg = msg
        return self._send()

    def resend(self, msg: PoseStamped, reason: str) -> bool:
        """``abort`` and ``overdue``: a new goal (preempting a stuck one); ``period`` only
        when no goal is being pursued (rejected, or never sent); never for ``subscriber``
        (a topic matter), nor after giving up."""
        self._msg = msg
        if self.error:
            return False
        if reason in ('abort', 'overdue'):
            return self._send()
        if reason == 'period' and self.state in ('rejected', 'waiting'):
            return self._send()
        return False

    def poll(self) -> None:
        """A goal that waited for the server goes out once the server is there."""
        if self.state == 'waiting' and self._msg is not None:
            self._send()

    def _send(self) -> bool:
        if not self.client.server_is_ready():
            self.state = 'waiting'
            return False
        if self.state == 'waiting':
            self._node.get_logger().info(f'NavigateToPose server {self.action_name!r} ready')
        goal = self._goal_class()
        goal.pose = self._msg
        goal.behavior_tree = self.behavior_tree
        self._token += 1
        token, self._handle, self.state = self._token, None, 'sent'
        self.goals += 1
        self.feedback = None
        self._pending = self.client.send_goal_async(
            goal, feedback_callback=lambda msg: self._on_feedback(token, msg))
        self._pending.add_done_callback(lambda future: self._on_response(token, future))
        return True

    def _on_feedback(self, token: int, msg) -> None:
        """Keep NavigateToPose feedback (``msg.feedback``); log a new Nav2 recovery."""
        if token != self._token:
            return
        last, self.feedback = self.feedback, msg.feedback
        recoveries = self.feedback.number_of_recoveries
        if recoveries > (last.number_of_recoveries if last is not None else 0):
            self._node.get_logger().info(
                f'NavigateToPose: Nav2 recovery {recoveries}, '
                f'{self.feedback.distance_remaining:.2f} m to go')

    def _on_response(self, token: int, future) -> None:
        handle = future.result()
        if token != self._token:
            # a newer goal was sent meanwhile (it preempts this one), or the node went
            # inactive before the server answered: then cancel what it accepted
            if self.state == 'idle' and handle is not None and handle.accepted:
                handle.cancel_goal_async()
            return
        if handle is None or not handle.accepted:
            self.state = 'rejected'
            self.warning = 'NavigateToPose goal rejected: tried again every goal_period'
            self._node.get_logger().warning(self.warning)
            return
        self._handle, self.state = handle, 'active'
        handle.get_result_async().add_done_callback(
            lambda result: self._on_result(token, result))

    def _on_result(self, token: int, future) -> None:
        if token != self._token:
            return                      # preempted by our newer goal, or canceled by us
        response = future.result()
        self._handle = None
        status = STATUS_NAMES.get(response.status, f'status {response.status}')
        self.state = status if status in ('succeeded', 'aborted', 'canceled') else 'aborted'
        self.results.append(status)
        if self.state == 'succeeded':
            self.warning = None
            self.failures = 0
            return
        result = getattr(response, 'result', None)
        code, text = getattr(result, 'error_code', 0), getattr(result, 'error_msg', '')
        why = f'{status} (error {code}: {text})' if code or text else status
        self.warning = f'NavigateToPose goal {why}: re-sent'
        self._on_failed(why)

    def status(self) -> tuple[str, str]:
        if self.error:
            return 'ERROR', self.error
        if self.state == 'waiting':
            return 'WARN', f'NavigateToPose server {self.action_name!r} not available: the ' \
                           'goal is sent once it is'
        if self.warning:
            return 'WARN', self.warning
        recoveries = self.feedback.number_of_recoveries if self.feedback is not None else 0
        return 'OK', f'NavigateToPose {self.action_name}: goal {self.state}' \
                     + (f' ({recoveries} Nav2 recoveries)' if recoveries else '') \
                     + f', {self.goals} goals sent'

    def destroy(self) -> None:
        """Cancel the goal being pursued (a switcher that stops must not leave Nav2
        driving to its last goal), then destroy the client: rclpy's Node.destroy_node
        leaves action clients (nav2_simple_commander destroys its own too)."""
        if self.state in ('sent', 'active') and self._node.context.ok():
            self._cancel_on_shutdown()
        self.client.destroy()

    def _cancel_on_shutdown(self) -> None:
        """Cancel the current goal, waiting up to CANCEL_WAIT_S (wall) in all for a goal
        still being sent to be accepted and for the server's answer to the cancel."""
        log = self._node.get_logger()
        wait = _FutureWait(self._node, time.monotonic() + CANCEL_WAIT_S)
        handle = self._handle
        if self.state == 'sent':        # the server has not answered yet
            if not wait(self._pending):
                log.warning(f'NavigateToPose goal not accepted within {CANCEL_WAIT_S:.1f} s '
                            'of shutdown: not canceled')
                return
            handle = self._pending.result()
        if handle is None or not handle.accepted:
            return
        self._handle, self.state = None, 'canceled'
        self._token += 1                # its result, if any, is ours
        future = handle.cancel_goal_async()
        if not wait(future):
            log.warning(f'NavigateToPose goal cancel sent at shutdown, no answer within '
                        f'{CANCEL_WAIT_S:.1f} s')
            return
        code = getattr(future.result(), 'return_code', 0)
        if code == 0:
            log.info('NavigateToPose goal canceled (shutdown)')
        else:
            log.warning(f'NavigateToPose goal cancel at shutdown answered '
                        f'{CANCEL_CODES.get(code, code)}')


class _FutureWait:
    """Spin ``node`` alone (its executor has stopped at shutdown) until a future is done or
    ``deadline`` (time.monotonic) passes; True if it is done."""

    def __init__(self, node, deadline: float):
        self._node, self._deadline = node, deadline

    def __call__(self, future) -> bool:
        if future is None or future.done():
            return future is not None
        left = self._deadline - time.monotonic()
        if left > 0.0:
            executor = SingleThreadedExecutor(context=self._node.context)
            try:
                rclpy.spin_until_future_complete(self._node, future, executor=executor,
                                                 timeout_sec=left)
            finally:
                executor.shutdown()
        return future.done()
