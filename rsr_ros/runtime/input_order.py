"""The switcher's inputs in one deterministic order under lock-step, whatever their arrival.

The simulator publishes, per physics step, its observations, then its navigation events,
then (every publish period) the pose and the battery reading, all stamped with the step's
time; between them it sends marks (:mod:`rsr_ros.runtime.handshake`) saying what it has
sent so far.  Arrival order across topics varies with load, so the switcher buffers its
inputs and releases them merged by (stamp, kind rank: observation < navigation < pose <
battery), which is the order they were published in:

* a pose or battery reading when both reading queues hold one (the publisher sends one of
  each per publish step, so nothing earlier is still in flight), or when a mark covers it;
* an observation or navigation event only through the mark that follows it (the simulator
  holds right after its events, before any later reading, so while one is in flight no
  later reading exists);
* a mark once everything it covers has been released; a belief due at a mark (a periodic
  re-publication) right after it, once belief_node has said which sequence number it
  published there (its acknowledgement), and until then nothing after the mark.  A belief
  belief_node publishes at a hold (a sighting's) is consumed at that hold's mark; the
  start (mark 0) waits for belief_node's first belief.

The simulator does not hold where a re-publication is due, so a later reading may overtake
that mark: the order knows belief_node's schedule (:meth:`InputOrder.schedule`, from its
acknowledgement; the simulator marks the first publish step at or after each due time) and
releases no reading from DUE_GUARD_NS before the next due time until a mark covers it.

Readings re-sent by the simulator (same stamp) and beliefs re-sent by belief_node (same
sequence number) are dropped.  Items are opaque: ``pop`` returns what was added.
"""
from __future__ import annotations

from collections import deque
import math

#: Kind ranks within one stamp (the simulator's publication order).
RANKS = {'observation': 0, 'navigation': 1, 'pose': 2, 'battery': 3}
#: Readings: every publish step sends one of each, keyed by their header stamp.
READINGS = ('pose', 'battery')
#: Events: counted, sent only before a mark that holds.
EVENTS = ('observation', 'navigation')
#: Readings this close (ns) before a re-publication's due time wait for a mark: the
#: simulator compares float seconds, the order integer stamps.
DUE_GUARD_NS = 1_000_000
#: The simulator's tolerance (s) when it compares a step's time with a due time.
DUE_TOLERANCE_S = 1e-9


class InputOrder:
    """Buffers of the switcher's inputs and marks; :meth:`pop` gives the next to handle."""

    def __init__(self):
        self._queues = {kind: deque() for kind in RANKS}     # (stamp ns, index, item)
        self._received = dict.fromkeys(RANKS, 0)             # events: how many arrived
        self._newest = dict.fromkeys(READINGS, -1)           # readings: newest stamp seen
        self._marks: deque = deque()
        self._last_mark = 0
        self._beliefs: deque = deque()          # (seq, item), not consumed yet
        self._published: dict[int, int] = {}    # mark -> belief seq published there
        self.consumed = 0                       # the last belief seq released
        self.at_mark = 0                        # the last mark released (0: the start)
        self.moved = False                      # an input after that mark was released
        self.now_ns = 0                         # the newest stamp released
        self._due: int | None = 0               # a mark whose belief is not consumed yet:
        #                                         the start's (belief_node's first belief)
        self._next_due = -math.inf              # s; -inf until belief_node's schedule
        self._period = math.inf

    # -- arrivals ----------------------------------------------------------------------------
    def add(self, kind: str, stamp_ns: int | None, item) -> bool:
        """An input of ``kind``; False for a re-sent reading (dropped).  An event without a
        stamp is placed at the newest reading's."""
        if kind in READINGS:
            if stamp_ns is None or stamp_ns <= self._newest[kind]:
                return False
            self._newest[kind] = stamp_ns
            self._queues[kind].append((stamp_ns, 0, item))
            return True
        self._received[kind] += 1
        if stamp_ns is None:
            stamp_ns = max(self._newest.values())
        self._queues[kind].append((stamp_ns, self._received[kind], item))
        return True

    def add_mark(self, mark: dict) -> bool:
        """A simulator mark (handshake.parse); False for one already seen."""
        if mark['mark'] <= self._last_mark:
            return False
        self._last_mark = mark['mark']
        self._marks.append(mark)
        return True

    def add_belief(self, seq: int | None, item) -> bool:
        """A belief with its sequence number; False for one already consumed (re-sent).
        A belief without one can be placed nowhere: it is consumed at the next mark."""
        seq = self.consumed + 1 if seq is None else seq
        if seq <= self.consumed or any(s == seq for s, _ in self._beliefs):
            return False
        self._beliefs.append((seq, item))
        return True

    def schedule(self, at: float | None, period: float | None) -> None:
        """belief_node's re-publication schedule (first due time, period; None: never),
        from its first acknowledgement; readings wait until it is known."""
        if self._next_due == -math.inf:
            self._next_due = math.inf if at is None else float(at)
            self._period = math.inf if period is None else float(period)

    def published(self, mark: int, seq: int) -> None:
        """belief_node's acknowledgement: it has published up to belief ``seq`` at ``mark``."""
        if seq > self._published.get(mark, 0):
            self._published[mark] = seq

    # -- release -----------------------------------------------------------------------------
    def pop(self):
        """The next thing to handle, or None to wait: ('input', kind, stamp ns, item),
        ('belief', seq, item) or ('mark', mark)."""
        belief = self._belief()
        if belief is not None:
            return belief
        if self._belief_due():
            return None                 # nothing after a due belief's mark before it
        mark = self._marks[0] if self._marks else None
        kind = self._first()
        if kind is not None:
            stamp, index, _ = self._queues[kind][0]
            covered = mark is not None and self._covers(mark, kind, stamp, index)
            if covered or mark is None:
                readings_ready = all(self._queues[k] for k in READINGS) and (
                    covered or stamp < self._next_due * 1e9 - DUE_GUARD_NS)
                if (kind in READINGS and readings_ready) or \
                        (covered and self._complete(mark)):
                    return self._release(kind)
                return None
        if mark is not None and self._complete(mark):
            self._marks.popleft()
            self.at_mark, self.moved = mark['mark'], False
            self._due = mark['mark'] if mark['belief'] else None
            while mark['belief'] and self._next_due <= mark['time'] + DUE_TOLERANCE_S:
                self._next_due += self._period      # the simulator's schedule, same sums
            return 'mark', mark
        return None

    def _first(self) -> str | None:
        """The kind whose head comes first in (stamp, rank) order, None if all are empty."""
        best, key = None, None
        for kind, queue in self._queues.items():
            if queue:
                k = (queue[0][0], RANKS[kind])
                if key is None or k < key:
                    best, key = kind, k
        return best

    def _covers(self, mark: dict, kind: str, stamp: int, index: int) -> bool:
        if kind in READINGS:
            return stamp < mark[kind]       # the mark holds 1 + the last stamp sent
        return index <= mark[kind]

    def _complete(self, mark: dict) -> bool:
        """Everything the mark covers has arrived (readings arrive in order per topic)."""
        for kind in READINGS:
            if mark[kind] and self._newest[kind] < mark[kind] - 1:
                return False
        return all(self._received[kind] >= mark[kind] for kind in EVENTS)

    def _release(self, kind: str):
        stamp, _, item = self._queues[kind].popleft()
        self.moved = True
        self.now_ns = max(self.now_ns, stamp)
        return 'input', kind, stamp, item

    def _belief(self):
        """A belief published at the mark the switcher is at, before anything after it."""
        if self.moved or not self._beliefs:
            return None
        seq, item = self._beliefs[0]
        if seq > self._published.get(self.at_mark, 0):
            return None
        self._beliefs.popleft()
        self.consumed = max(self.consumed, seq)
        return 'belief', seq, item

    def _belief_due(self) -> bool:
        """The last mark released had a belief due that is not consumed yet."""
        mark = self._due
        if mark is None or self.at_mark != mark:
            return False
        seq = self._published.get(mark)
        if seq is not None and self.consumed >= seq:
            self._due = None
            return False
        return True
