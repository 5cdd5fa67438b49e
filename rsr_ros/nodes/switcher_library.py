"""switcher_node's strategy library: its outcomes out, belief_node's forecast in, the hold.

With the ``library`` parameter the switcher's runtime grows its strategy set at runtime
(:mod:`rsr_ros.runtime.library`).  This part of the node publishes every library message
(``Update.library``: an adoption, a duplicate, a failure) on ``strategy_library``, feeds
belief_node's ``belief_forecast`` to the runtime's ``forecast`` input, and polls the worker
on a steady-clock timer (``MissionRuntime.poll_library``, non-blocking).

Under lock-step (deterministic mode) a strategy due at a legal switching point makes the
runtime hold; then the switcher handles no further input (its ordered inputs pause), its
horizon is ``now`` (``hold_requests``), and sim_node stays held at the input that is due,
so the adoption point depends on the inputs, not on the worker's speed.  The timer's poll
releases the hold; the decisions go out and the inputs are pumped again.

A forecast changes which requests are open at a checkpoint, so under lock-step it is
handled at a defined place too: belief_node publishes one forecast before each belief whose
values changed (a round's end, the start), and the switcher feeds it right after handling
that belief, pausing its inputs until it has arrived.  Every decision record counts the
forecasts consumed (``consumed.forecast``), so replay feeds each where the switcher did.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, String

from rsr_ros.nodes.qos import DECISION_QOS, publisher, subscription
from rsr_ros.nodes.switcher_parameters import LIBRARY_POLL_S
from rsr_ros.runtime import wire

#: The switcher's ``hold_requests`` reason while a strategy is due (its horizon: ``now``).
HOLD_REASON = 'strategy library'
#: ``strategy_library``: RELIABLE + TRANSIENT_LOCAL, depth 100, as the decision records: a
#: recorder that joins late still gets the last 100 outcomes (every adoption of a run that
#: requested fewer).  A deeper history would not make a later joiner's log replayable: it
#: would miss decision records (depth 100) all the same.
LIBRARY_QOS = DECISION_QOS
#: ``belief_forecast`` subscription: RELIABLE + TRANSIENT_LOCAL (belief_node's is latched:
#: the switcher gets the start's forecast, published before it joined), depth 10 so that no
#: forecast is overwritten before it is read (one per round).
FORECAST_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)


class SwitcherLibrary:
    """The library side of switcher ``node`` (see the module); ``lock``: its
    :class:`~rsr_ros.nodes.switcher_inputs.OrderedInputs`, None without lock-step."""

    def __init__(self, node, lock):
        self._node, self._lock = node, lock
        self._pub = publisher(node, String, wire.STRATEGY_LIBRARY.name, LIBRARY_QOS)
        self.published = 0              # library messages published
        self._pending: list = []        # lock-step: forecasts received, not fed yet
        self._due = 0                   # lock-step: beliefs with new values whose forecast
        #                                 is not fed yet
        self._values = None             # lock-step: the last belief's (labels, values)
        self._trigger = None            # the input kind that was due when the hold began
        if lock is not None:
            lock.paused = self.paused

    def activate(self) -> list:
        """The forecast subscription and the poll timer (the node destroys them)."""
        node = self._node
        return [subscription(node, Float64MultiArray, wire.BELIEF_FORECAST.name,
                             self._on_forecast, FORECAST_QOS),
                node.create_timer(LIBRARY_POLL_S, self.poll, clock=node._steady)]

    def paused(self) -> bool:
        """Lock-step: no input is handled while a strategy is due or a forecast awaited."""
        rt = self._node.runtime
        return rt is not None and (rt.holding or (self._due > 0 and not self._pending))

    # -- outcomes ------------------------------------------------------------------------------
    def publish(self, messages) -> None:
        """Every library message of an Update, in order, on ``strategy_library``."""
        for m in messages:
            self._pub.publish(String(data=wire.library_record(m)))
            self.published += 1

    def after_input(self) -> None:
        """After an input was handled: a hold that began asks the lock-step for ``now``."""
        rt = self._node.runtime
        if rt.holding and HOLD_REASON not in rt.hold_requests:
            rt.hold_requests.add(HOLD_REASON)
            self._trigger = self._node._consumed.trigger
            self._node.get_logger().info(f'strategy library: holding for {rt.waiting}')

    def poll(self) -> None:
        """The steady timer: the worker's outcomes; a held runtime resumes when they are in,
        its decisions go out and the inputs are pumped again."""
        node, rt = self._node, self._node.runtime
        if rt is None or not node.active:
            return
        held = rt.holding
        if held and self._trigger is not None:
            node._consumed.trigger = self._trigger      # the records name the due input
        update = rt.poll_library()
        if held and not rt.holding:
            rt.hold_requests.discard(HOLD_REASON)
            self._trigger = None
        if update.decisions or update.library or update.warning or update.notice:
            node._handle('library', update)
            node._publish_diagnostics()
        if held and not rt.holding and self._lock is not None:
            self._lock.pump()

    # -- forecasts -----------------------------------------------------------------------------
    def _on_forecast(self, msg: Float64MultiArray) -> None:
        if self._lock is None:
            self._feed(msg)
            return
        self._pending.append(msg)
        if self._due:
            self._feed_due()
            self._lock.pump()

    def on_belief(self, msg: Float64MultiArray) -> None:
        """Lock-step, after a belief was handled: one with new values has a forecast (sent
        before it); fed now, or once it arrives (the inputs pause until then)."""
        if self._lock is None:
            return
        values = (tuple(d.label for d in msg.layout.dim[:1]), tuple(msg.data))
        if values != self._values:
            self._values = values
            self._due += 1
        self._feed_due()

    def _feed_due(self) -> None:
        while self._due and self._pending:
            self._due -= 1
            self._feed(self._pending.pop(0))

    def _feed(self, msg: Float64MultiArray) -> None:
        node = self._node
        node._consumed.count('forecast', msg)
        try:
            rows, labels = wire.decode_forecast(msg)
        except wire.WireError as exc:
            node._warn('forecast', f'ignoring forecast: {exc}')
            return
        node._handle('forecast', node.runtime.forecast(rows, node._now(), labels))
