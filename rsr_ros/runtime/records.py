"""What the mission runtime hands out: a :class:`Decision` record per game step (with the
:class:`Goal` it sends the robot to and the :class:`Wait` that follows it) and an
:class:`Update` per input.  Frozen values: a node publishes them, a log stores
:meth:`Decision.as_dict`, a replay compares them.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

#: Fields of a start record only (absent from the others' ``as_dict``).
START_ONLY = ('domain', 'fingerprint', 'bundle_sha256')
#: A wait is overdue (a warning) after WAIT_FACTOR × the game's time for it + WAIT_SLACK s.
WAIT_FACTOR = 1.5
WAIT_SLACK = 10.0


@dataclass(frozen=True)
class Goal:
    """A waypoint goal: index and name in the floor plan, its room, its map position (m)."""

    node: int
    name: str
    room: str       # room name, or the waypoint's name outside rooms ('dock')
    x: float
    y: float


@dataclass(frozen=True)
class Wait:
    """What the next step waits for: ``kind`` 'arrival' (at the goal), 'observation' (of a
    room), 'battery' (a level), 'stuck' or 'restore' (a reading to restart from);
    ``target`` its waypoint / room / level / state; since when (s) and the game's time for
    it (``expected``, s: travel or charging time)."""

    kind: str
    target: str
    text: str
    since: float
    expected: float

    def limit(self) -> float:
        """Seconds after which the wait is overdue: WAIT_FACTOR × expected + WAIT_SLACK."""
        return WAIT_FACTOR * self.expected + WAIT_SLACK

    def overdue(self, now: float) -> bool:
        """The wait has lasted longer than the game's time for it allows (a warning)."""
        return self.kind != 'stuck' and now - self.since > self.limit()


@dataclass(frozen=True)
class Decision:
    """One game step, or the start choice (``kind == 'start'``, then e = a = -1, g' = g);
    also a re-anchor, a safety alarm or a recovery step (``kind`` says which)."""

    time: float
    kind: str                   # 'step', 'start', 'reanchor', 'alarm' or 'recovery'
    g: int
    e: int
    a: int
    g_next: int
    state: str                  # names of g, e, a, g' (for logs)
    input_name: str
    output_name: str
    state_next: str
    previous: int               # active strategy before the step, 0-based
    active: int                 # active strategy after the step, 0-based
    switched: bool
    reason: str
    goal: Goal
    p: tuple | None             # the belief θ/τ used (None: absent or stale)
    wait: Wait | None = None    # what the runtime waits for after this decision
    # start records only, what made the log (rsr replay rebuilds it): the domain played,
    # its bundle's game fingerprint and content digest (bundle.format.content_digest)
    domain: str | None = None
    fingerprint: str | None = None
    bundle_sha256: str | None = None
    library: dict | None = None     # with the strategy library only (RuntimeLibrary.record)

    def as_dict(self) -> dict:
        """JSON-able record (1-based strategy numbers as in the paper, as ``from``/``to``;
        with the strategy library they index the set as it stands after this decision's
        adoptions, and ``library`` names the strategies by their stable ids)."""
        d = asdict(self)
        for key in (*START_ONLY, 'library'):
            if d[key] is None:
                del d[key]
        d['from'], d['to'] = self.previous + 1, self.active + 1
        d['goal'] = asdict(self.goal)
        d['p'] = None if self.p is None else list(self.p)
        return d


@dataclass(frozen=True)
class Update:
    """What an input did: the decisions it triggered, or why it was ignored."""

    decisions: tuple = ()
    rejected: str | None = None     # the input was invalid and ignored (node: warning)
    notice: str | None = None       # something worth an info log (belief absent, ...)
    warning: str | None = None      # a breach episode began or an alarm (node: one warning)
    library: tuple = ()             # strategy library messages (dicts), one per outcome
