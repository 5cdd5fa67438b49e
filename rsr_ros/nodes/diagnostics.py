"""``/diagnostics`` of a node (REP 107's DiagnosticArray): one status per concern, published
when any status's level changes, else at most every DIAGNOSTICS_PERIOD_S (the texts carry
readings and counters that change with every input: one array per input would cost the
switcher a fifth of its time at the loop's input rate)."""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from rsr_ros.nodes.qos import EVENT_QOS, publisher
from rsr_ros.runtime import wire

#: Seconds (steady clock) between two /diagnostics arrays when no level changed.
DIAGNOSTICS_PERIOD_S = 1.0
#: DiagnosticStatus level per level name.
DIAGNOSTIC_LEVELS = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
                     'ERROR': DiagnosticStatus.ERROR}


class Diagnostics:
    """The ``/diagnostics`` publisher of ``node``; ``steady`` times the repeats."""

    def __init__(self, node, steady):
        self._node, self._steady = node, steady
        self._pub = publisher(node, DiagnosticArray, wire.DIAGNOSTICS.name, EVENT_QOS)
        self._published: tuple | None = None    # (name, level) of each status published
        self._published_at = -math.inf

    def publish(self, statuses, counts: dict, hardware_id: str) -> None:
        """``statuses``: (name, 'OK' | 'WARN' | 'ERROR', text) each, named
        "<node>: <name>", with ``counts`` as key/values on every status."""
        now = self._steady.now().nanoseconds * 1e-9
        key = tuple((name, level, text) for name, level, text in statuses)
        levels = tuple((name, level) for name, level, _ in key)
        if levels == self._published and now - self._published_at < DIAGNOSTICS_PERIOD_S:
            return
        self._published, self._published_at = levels, now
        values = [KeyValue(key=k, value=str(v)) for k, v in counts.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [DiagnosticStatus(level=DIAGNOSTIC_LEVELS[level],
                                       name=f'{self._node.get_name()}: {name}', message=text,
                                       hardware_id=hardware_id, values=values)
                      for name, level, text in key]
        self._pub.publish(msg)
