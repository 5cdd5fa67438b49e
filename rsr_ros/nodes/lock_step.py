"""Lock-step on simulated time: the simulator steps on only when the loop has consumed its
last outputs, so the loop's decisions do not depend on CPU load (docs/demo.md "Lock-step").

Consumers (switcher_node, belief_node) publish on ``/lock_step`` (std_msgs/String,
``wire.format_ack``) which pose and battery readings (1 + header stamp in ns) and how many
observations they have processed, and the last belief sequence number they consumed /
published, after every input they handled.  sim_node, with ``lock_step`` on, holds its
physics after each output until :meth:`Barrier.ready`: the switcher has processed the
last pose and battery reading and every observation sent so far, belief_node every
observation, and the switcher the belief belief_node last published.  Sensor streams may
be best effort (the switcher's SENSOR_QOS): a reading not acknowledged within RESEND_S
wall seconds is sent again, the same reading with the same stamp (a duplicate changes
nothing in the runtime), and belief_node re-sends a belief the switcher lacks.  The
acknowledgements are latched (``nodes.qos.ACK_QOS``), so a late subscriber gets each
node's latest.
"""
from __future__ import annotations

import time

from std_msgs.msg import String

from rsr_ros.nodes.qos import ACK_QOS, publisher, subscription
from rsr_ros.runtime import wire

#: Wall seconds the simulator waits for an acknowledgement before it warns (once per wait).
STALL_WARNING_S = 10.0
#: Wall seconds without the acknowledgement of a reading / belief before it is re-sent.
RESEND_S = 1.0


class Acker:
    """A consumer's side: publish ``counts`` on /lock_step after each handled input."""

    def __init__(self, node, name: str):
        self.name = name
        self._pub = publisher(node, String, wire.LOCK_STEP.name, ACK_QOS)

    def ack(self, counts: dict) -> None:
        """Publish what this node has processed so far (LOCK_STEP_KEYS counts)."""
        self._pub.publish(String(data=wire.format_ack(self.name, counts)))


class Barrier:
    """The simulator's side: the latest acknowledgement per node and what was sent."""

    def __init__(self, node, on_ready, sent: dict):
        self._node, self._on_ready = node, on_ready
        self.acks: dict[str, dict] = {}
        #: what was sent (the node keeps it): 'stamp' (ns of the last pose + battery
        #: reading, None before the first), 'observation' (how many)
        self.sent = sent
        self._resent_at = None
        self.rejected = 0
        self._waiting_since = None
        self._warned = False
        subscription(node, String, wire.LOCK_STEP.name, self._on_ack, ACK_QOS)

    def _on_ack(self, msg: String) -> None:
        try:
            rec = wire.parse_ack(msg.data)
        except wire.WireError as exc:
            self.rejected += 1
            self._node.get_logger().warning(f'ignoring {exc}', throttle_duration_sec=5.0)
            return
        self.acks[rec['node']] = rec
        if self.ready():
            self._on_ready()

    def ready(self) -> bool:
        """Every consumer acknowledged everything sent (and the belief it caused)."""
        sw, bn = self.acks.get('switcher_node'), self.acks.get('belief_node')
        ok = (sw is not None and bn is not None and self.state_acknowledged()
              and sw['observation'] >= self.sent['observation']
              and bn['observation'] >= self.sent['observation']
              and sw['belief'] >= bn['belief'])
        now = time.monotonic()
        if ok:
            self._waiting_since, self._warned, self._resent_at = None, False, None
        elif self._waiting_since is None:
            self._waiting_since = now
        elif not self._warned and now - self._waiting_since > STALL_WARNING_S:
            self._warned = True
            self._node.get_logger().warning(
                f'lock-step: no acknowledgement for {STALL_WARNING_S:.0f} s: sent '
                f'{self.sent}, acknowledged {self.acks}')
        return ok

    def state_acknowledged(self) -> bool:
        """The switcher processed the last pose and battery reading sent."""
        sw, stamp = self.acks.get('switcher_node'), self.sent['stamp']
        return stamp is None or (sw is not None and sw['pose'] > stamp
                                 and sw['battery'] > stamp)

    def resend_due(self) -> bool:
        """The last reading is unacknowledged for RESEND_S (lost on a best-effort stream)."""
        now = time.monotonic()
        if self.state_acknowledged() or self._waiting_since is None:
            return False
        if now - (self._resent_at or self._waiting_since) < RESEND_S:
            return False
        self._resent_at = now
        return True
