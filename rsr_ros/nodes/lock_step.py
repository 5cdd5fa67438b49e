"""Lock-step on simulated time: the simulator holds only where a consumer could act, so
the loop's decisions do not depend on CPU load (docs/demo.md "Lock-step").

The handshake runs on ``/lock_step`` (std_msgs/String JSON, :mod:`rsr_ros.runtime.handshake`):
sim_node publishes *marks* (where it is in its output stream, whether it holds there, a
belief re-publication due), switcher_node and belief_node publish *acknowledgements* (what
they have processed, and their :class:`~rsr_ros.runtime.horizon.Horizon`).  The
:class:`Barrier` is the simulator's side: it keeps each consumer's latest acknowledgement
and horizon, holds at a mark until the consumers it names have acknowledged it (and the
switcher has consumed belief_node's latest belief), takes the switcher's goal from its
acknowledgement, and checks that every decision fell where it held (else an ERROR: the
horizon missed a case), except the free steps the switcher's horizon declared (a charge
that neither switches nor changes the goal: ``Horizon.free``).  ``mode`` ``step`` holds at
every output (the per-step reference); ``horizon`` only where a horizon is met.
:class:`Follower` is a consumer's side.

Acknowledgements are RELIABLE + TRANSIENT_LOCAL (``nodes.qos.ACK_QOS``): a late subscriber
gets each node's latest.  A hold not acknowledged within RESEND_S wall seconds re-sends
the last reading and the mark (a best-effort sensor subscription may have lost them).
"""
from __future__ import annotations

from collections import Counter, deque
import math
import time

from std_msgs.msg import String

from rsr_ros.nodes.qos import ACK_QOS, publisher, subscription
from rsr_ros.runtime import handshake, wire
from rsr_ros.runtime.horizon import Horizon

#: Wall seconds the simulator waits for an acknowledgement before it warns (once per wait).
STALL_WARNING_S = 10.0
#: Wall seconds without the acknowledgement of a hold before its reading and mark go again.
RESEND_S = 1.0
#: Lock-step modes: hold where a horizon is met, or at every output.
MODES = ('horizon', 'step')
#: Simulated seconds the simulator may run ahead of the switcher's acknowledged reading
#: (bounds the switcher's queues: 100 publish steps at 20 Hz).
WINDOW_S = 5.0
#: Held stamps remembered for the decision check (a decision is acknowledged within
#: WINDOW_S of its input: far fewer holds than this).
HELD_MEMORY = 4096
SWITCHER, BELIEF = handshake.CONSUMERS
#: How a mark names its sender (its own marks come back to the simulator's subscription).
_SIM_MARK = handshake.node_field(handshake.SIMULATOR)


class Barrier:
    """The simulator's side of the lock-step (see the module docstring).

    ``on_ready()`` is called when an acknowledgement releases a hold or the window;
    ``on_goal(x, y)`` when the switcher's acknowledgement carries a goal it had not sent
    before (the simulator takes goals from there: at a known step).
    """

    def __init__(self, node, mode: str, on_ready, on_goal):
        self._node, self.mode = node, mode
        self._on_ready, self._on_goal = on_ready, on_goal
        self.acks: dict[str, dict] = {}
        self.horizons = {name: Horizon(now=True) for name in handshake.CONSUMERS}
        #: what was sent: 1 + the last pose / battery stamp (ns), observations, events
        self.sent = dict.fromkeys(handshake.POSITION_KEYS, 0)
        self.mark = 0
        self.hold: tuple | None = None          # (mark, the nodes it waits for, its text)
        self.rejected = self.missed = 0
        self.free = 0                           # the switcher's free steps (not held)
        self.holds: Counter[str] = Counter()    # holds per reason (docs/demo.md tables them)
        self.held_s = 0.0                       # wall seconds spent in holds
        self._goal_sent = 0
        self._decisions = 0
        self._held: deque = deque(maxlen=HELD_MEMORY)
        self._held_set: set[int] = {0}          # the start: decisions before any output
        self._readings: deque = deque()         # (stamp ns, percent) since the switcher's
        self._low = math.inf                    # acknowledged battery reading, their min
        self.republish: list | None = None      # belief_node's [next due s, period s]
        self._pub = publisher(node, String, wire.LOCK_STEP.name, ACK_QOS)
        self._resent_at = self._waiting_since = None
        self._warned = False
        subscription(node, String, wire.LOCK_STEP.name, self._on_message, ACK_QOS)

    # -- acknowledgements --------------------------------------------------------------------
    def _on_message(self, msg: String) -> None:
        if _SIM_MARK in msg.data:
            return                      # this node's own marks
        try:
            rec = handshake.parse(msg.data)
        except wire.WireError as exc:
            self.rejected += 1
            self._node.get_logger().warning(f'ignoring {exc}', throttle_duration_sec=5.0)
            return
        name = rec['node']
        if name == handshake.SIMULATOR:
            return
        self.acks[name] = rec
        if rec['horizon'] is not None:
            self.horizons[name] = rec['horizon']
        if name == SWITCHER:
            self._from_switcher(rec)
        elif self.republish is None and rec['horizon'] is not None and \
                rec['horizon'].republish is not None:
            self.republish = list(rec['horizon'].republish)
        if self.ready() and not self.ahead():
            self._on_ready()

    def _from_switcher(self, rec: dict) -> None:
        self.free = max(self.free, rec['free'])
        if rec['goal'] is not None and rec['goal'][2] > self._goal_sent:
            self._goal_sent = rec['goal'][2]
            self._on_goal(rec['goal'][0], rec['goal'][1])
        if rec['decisions'] > self._decisions:
            self._decisions = rec['decisions']
            stamp = max(rec['decided'] - 1, 0)
            if stamp not in self._held_set:
                self.missed += 1
                self._node.get_logger().error(
                    f'lock-step: switcher_node decided at t = {stamp * 1e-9:.3f} s where '
                    f'sim_node did not hold: its horizon missed a case (docs/demo.md '
                    f'"Lock-step")')
        position = rec['battery'] - 1
        while self._readings and self._readings[0][0] <= position:
            self._readings.popleft()
        self._low = min((p for _, p in self._readings), default=math.inf)

    # -- what the simulator asks -------------------------------------------------------------
    def started(self) -> bool:
        """Every consumer has acknowledged once (its start)."""
        return set(self.acks) >= set(handshake.CONSUMERS)

    def ready(self) -> bool:
        """No hold, or the nodes it waits for have acknowledged it and the switcher has
        consumed belief_node's latest belief."""
        if self.hold is None:
            return True
        mark, wait_for, _, since = self.hold
        sw, bn = self.acks.get(SWITCHER), self.acks.get(BELIEF)
        ok = (all(n in self.acks and self.acks[n]['mark'] >= mark for n in wait_for)
              and sw is not None and bn is not None and sw['belief'] >= bn['belief'])
        now = time.monotonic()
        if ok:
            self.held_s += now - since
            self.hold, self._waiting_since, self._warned, self._resent_at = None, None, \
                False, None
        elif self._waiting_since is None:
            self._waiting_since = now
        elif not self._warned and now - self._waiting_since > STALL_WARNING_S:
            self._warned = True
            self._node.get_logger().warning(
                f'lock-step: no acknowledgement for {STALL_WARNING_S:.0f} s: holding at '
                f'mark {mark} for {", ".join(wait_for)}, sent {self.sent}, acknowledged '
                f'{ {n: {k: a[k] for k in handshake.ACK_KEYS} for n, a in self.acks.items()} }')
        return ok

    def ahead(self) -> bool:
        """The last reading sent is more than WINDOW_S ahead of the switcher's."""
        sw = self.acks.get(SWITCHER)
        if sw is None or not self.sent['pose']:
            return False
        return self.sent['pose'] - max(sw['pose'], 1) > WINDOW_S * 1e9

    def resend_due(self) -> bool:
        """A hold unacknowledged for RESEND_S: send its reading and mark again."""
        now = time.monotonic()
        if self.hold is None or self._waiting_since is None:
            return False
        if now - (self._resent_at or self._waiting_since) < RESEND_S:
            return False
        self._resent_at = now
        return True

    # -- what the simulator tells ------------------------------------------------------------
    def reading(self, stamp_ns: int, percent: float) -> None:
        """A battery reading went out (the projection's lower bound)."""
        self._readings.append((stamp_ns, percent))
        self._low = min(self._low, percent)

    def state_meets(self, x: float, y: float, frame: str, percent: float) -> str | None:
        """Why the pose (in ``frame``) or battery reading just sent meets the switcher's
        horizon (its pose as the switcher reads it; the reading as a float32 percent)."""
        h = self.horizons[SWITCHER]
        return h.pose_meets(*h.pose.map_xy(frame, x, y), low=self._low) or \
            h.battery_meets(percent)

    def wants(self, what: str) -> bool:
        """A consumer's horizon holds at every ``what`` (observation, navigation, belief),
        or the mode holds everywhere."""
        return self.mode == 'step' or any(getattr(h, what) for h in self.horizons.values())

    def belief_due(self, t: float) -> bool:
        """A belief re-publication is due at this publish step (t s); the schedule moves on."""
        if self.republish is None or t + 1e-9 < self.republish[0]:
            return False
        while self.republish[0] <= t + 1e-9:
            self.republish[0] += self.republish[1]
        return True

    def publish_mark(self, t: float, hold: str | None, wait_for=(), belief: bool = False,
                     held=()) -> None:
        """A mark at simulated time t; ``hold`` (why, or None): wait for ``wait_for`` and
        record the stamps ``held`` as held outputs."""
        self.mark += 1
        text = handshake.format_mark(self.mark, t, self.sent, bool(hold), belief, wait_for)
        self._pub.publish(String(data=text))
        if hold:
            self.holds[hold] += 1
            self.hold = (self.mark, tuple(wait_for), text, time.monotonic())
            for stamp in held:
                if len(self._held) == self._held.maxlen:
                    self._held_set.discard(self._held[0])
                self._held.append(stamp)
                self._held_set.add(stamp)

    def publish_again(self) -> None:
        """The current hold's mark once more (after a re-sent reading)."""
        if self.hold is not None:
            self._pub.publish(String(data=self.hold[2]))


class Follower:
    """A consumer's side: its acknowledgements out, the marks and the other consumer's
    acknowledgements in (``on_message(rec)``, handshake.parse records; their horizons
    only with ``horizons``)."""

    def __init__(self, node, name: str, on_message, horizons: bool = True):
        self.name, self._node, self._on_message = name, node, on_message
        self._horizons = horizons
        self._own = handshake.node_field(name)
        self._pub = publisher(node, String, wire.LOCK_STEP.name, ACK_QOS)
        subscription(node, String, wire.LOCK_STEP.name, self._receive, ACK_QOS)

    def ack(self, counts: dict, goal=None, horizon=None) -> None:
        """Publish what this node has processed (handshake.ACK_KEYS), its goal and horizon."""
        self._pub.publish(String(data=handshake.format_ack(self.name, counts, goal, horizon)))

    def _receive(self, msg: String) -> None:
        if self._own in msg.data:
            return              # this node's own acknowledgement, back from the topic
        try:
            rec = handshake.parse(msg.data, horizon=self._horizons)
        except wire.WireError:
            return              # sim_node warns about bad handshake messages
        if rec['node'] != self.name:
            self._on_message(rec)
