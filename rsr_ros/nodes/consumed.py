"""What a node has consumed of each input: the counts and the last message's identity.

Per input kind (:data:`rsr_ros.runtime.wire.INPUT_KINDS`) the messages received, valid or
not, and the :func:`~rsr_ros.runtime.wire.message_key` of the last one, and the kind being
handled.  Each decision record carries them, so a replay feeds the log's inputs in the
order the node consumed them, whatever order the recorder received them in; the lock-step
acknowledgement reports them (docs/demo.md "Lock-step").
"""
from __future__ import annotations

from rsr_ros.runtime import wire


class Consumed:
    """The inputs a node has consumed so far (see the module docstring)."""

    def __init__(self, extra=()):
        """``extra``: kinds counted beside the inputs (the library's 'forecast')."""
        self.keys = dict.fromkeys((*wire.INPUT_KINDS, *extra), 0)
        self.counts = dict.fromkeys((*wire.INPUT_KINDS, *extra), 0)
        self.trigger = 'start'

    def count(self, kind: str, msg) -> None:
        """A message of input ``kind`` arrived (it is now the one being handled)."""
        self.counts[kind] += 1
        self.keys[kind] = wire.message_key(kind, msg, self.counts[kind])
        self.trigger = kind

    def record(self, decision, seq: int, clock: str | None = None) -> str:
        """The ``/decision`` record of ``decision``, numbered ``seq``, with what it consumed
        (and ``clock``, wire.decision_record)."""
        return wire.decision_record(decision, seq, consumed=self.keys, trigger=self.trigger,
                                    clock=clock)

    def ack(self) -> dict:
        """The lock-step counts: the last pose and battery reading processed (1 + stamp ns,
        0 for none), the observations processed, and the sequence number of the last
        belief consumed (0 for none, or for a belief keyed by its values)."""
        keys, counts = self.keys, self.counts
        belief = keys['belief']
        return {'pose': keys['pose'] + 1 if counts['pose'] else 0,
                'battery': keys['battery'] + 1 if counts['battery'] else 0,
                'observation': counts['observation'],
                'belief': belief if isinstance(belief, int) else 0}
