"""Rounds, time to find, Theorem-1 bounds and mission violations from a loop's records.

Shared by the in-process engine and the report built from an MCAP, so both count the same
way.  A round starts at t = 0 and at every game step into the round-start state (docked,
full battery, paper §V-A); the human is found at the first ``seen`` observation after it.
The time to find is the measured C(ρ, e_j): round start → arrival at the look pose.

The liveness check reads the worst case, not C: with sensing misses C(ρ, e_j) is an expected
time, and a round the game allows (up to ``max_misses`` misses per room) can take longer
than it; W(ρ, e_j) (``ServiceRobot.worst_costs``, ``core.costs.worst_cost``) is the longest
such round, so only a stall or a broken assumption trips the bound.  A round in which the
human's room was missed more than ``max_misses`` times broke the game's assumption (the
simulated misses are independent draws, not bounded): it is an *assumption breach*,
counted apart, and its length is no violation — the guarantee was never given for it.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from rsr_ros.errors import UsageError

#: Liveness: a round must find the human within this factor of the active strategy's
#: worst-case time to find, max_j W(ρ_i, e_j) (the longest play the environment assumption
#: allows; perfect sensing: max_j C(ρ_i, e_j)), plus LIVENESS_SLACK_S.  The simulated robot
#: drives 0.92–1.06 × the floor plan's travel times (docs/sim.md), so 1.25 × + 10 s only
#: trips on a real stall or a round outside the assumption (more misses than it allows).
LIVENESS_FACTOR = 1.25
LIVENESS_SLACK_S = 10.0


@dataclass
class Round:
    """One round of the mission: when it started, who was where, how long the search took."""

    index: int
    start: float                    # sim s
    active: int                     # 0-based strategy playing the round
    p: list | None                  # belief at round start (what τ used)
    human: str | None = None        # true room (sim truth)
    found_room: str | None = None
    found_at: float | None = None
    time_to_find: float | None = None
    predicted: float | None = None  # C(ρ_active, e_human) from the cost table
    expected: float | None = None   # C(ρ_active, p) = C[i]·p
    bounds: list | None = None      # Theorem 1: [C[i]·p − ε, C[i]·p] ∋ C*(p), if p ∈ S_i
    optimum: float | None = None    # exact C*(p) by re-synthesis (when asked for)
    switched: bool = False          # the strategy changed at this round's start
    liveness_bound: float | None = None   # LIVENESS_FACTOR · max_j W(ρ_active, e_j) + slack
    misses: int | None = None       # not-seen looks into the human's room before the sighting
    assumption_breach: bool = False     # misses > the game's max_misses (no bound applies)

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class Violations:
    """Mission violations: must all be 0 (G battery > 0, inside the plan, GF found).

    ``assumption_breaches`` counts the rounds the environment played outside the game's
    assumption (more misses than ``max_misses`` in the human's room); they are not in
    ``total``: no guarantee covers them."""

    battery_empty: int = 0
    outside_floorplan: int = 0
    liveness: int = 0
    details: list = field(default_factory=list)
    assumption_breaches: int = 0
    breach_details: list = field(default_factory=list)

    @property
    def total(self) -> int:
        return self.battery_empty + self.outside_floorplan + self.liveness

    def as_dict(self) -> dict:
        d = asdict(self)
        d['total'] = self.total
        return d


def split_rounds(decisions, observations, truths, round_start: int, costs, labels,
                 members=None, epsilon=None, row_of=None, worst=None,
                 max_misses: int | None = None, beliefs=None) -> list[Round]:
    """Rounds from decision dicts (runtime ``Decision.as_dict()``), observations
    ``(t, room, seen)`` and human truths ``(t, room)`` (each in time order).

    ``costs`` is C[i, j] (strategy i, room j) of the strategies the decisions name; with
    ``members(p) -> bool[N]`` and ``epsilon`` the Theorem-1 interval is filled in.
    ``worst`` is W[i, j], the worst-case time to find (rows like ``costs``): the liveness
    bound is LIVENESS_FACTOR · max_j W[i, j] + LIVENESS_SLACK_S (without it: C, which is
    the worst case only under perfect sensing).
    ``row_of(round, active)`` picks the cost row of a round (default: ``active``).
    ``max_misses``: the game's bound on misses per room and round; a round whose human was
    missed more often is an assumption breach (None: not classified).
    ``beliefs[k]``: p at round k's start, for rounds whose decisions carry none (policies
    fed no belief): it fills ``Round.p`` and ``expected``.
    """
    starts = []     # (time, active, p, switched) per round
    stepped = False
    for d in decisions:
        entry = (d['time'], d['active'], d['p'], d['switched'])
        if d['kind'] == 'start' and starts and not stepped:
            starts[-1] = entry      # a restart before the first step: the round starts here
        elif d['kind'] == 'start' and starts:
            # a restart inside the current round (first belief, re-synthesis): the round
            # keeps its start time and is played by the restarted strategy
            starts[-1] = (starts[-1][0], d['active'], d['p'], starts[-1][3] or d['switched'])
        elif d['kind'] == 'start' or d['g_next'] == round_start:
            starts.append(entry)
        stepped = stepped or d['kind'] == 'step'
    C = np.asarray(costs, dtype=float)
    W = C if worst is None else np.asarray(worst, dtype=float)
    if W.shape != C.shape:
        raise UsageError(f'worst has shape {W.shape}, costs {C.shape}: one row per strategy')
    rounds = []
    for k, (t0, active, p, switched) in enumerate(starts):
        if k > 0:       # the strategy that plays this round differs from the last round's
            switched = int(active) != int(starts[k - 1][1])
        if p is None and beliefs is not None and k < len(beliefs):
            p = beliefs[k]
        r = Round(k, float(t0), int(active), None if p is None else list(p), switched=switched)
        t1 = starts[k + 1][0] if k + 1 < len(starts) else float('inf')
        r.human = _at(truths, t0)
        seen = [(t, room) for t, room, s in observations if s and t0 <= t < t1]
        if seen:
            r.found_at, r.found_room = float(seen[0][0]), seen[0][1]
            r.time_to_find = r.found_at - r.start
        if r.human is not None:
            end = r.found_at if r.found_at is not None else t1
            r.misses = sum(1 for t, room, s in observations
                           if room == r.human and not s and t0 <= t < end)
            r.assumption_breach = max_misses is not None and r.misses > max_misses
        i = int(active) if row_of is None else int(row_of(k, active))
        if i < C.shape[0]:
            row = C[i]
            r.liveness_bound = LIVENESS_FACTOR * float(W[i].max()) + LIVENESS_SLACK_S
            if r.human in labels:
                r.predicted = float(row[list(labels).index(r.human)])
            if p is not None:
                r.expected = float(row @ np.asarray(p, float))
                if epsilon is not None and members is not None and members(p)[i]:
                    r.bounds = [r.expected - float(epsilon), r.expected]
        rounds.append(r)
    return rounds


def _at(series, t):
    """The value of a (time, value) series in force at time t (last one at or before)."""
    value = None
    for ts, v in series:
        if ts <= t + 1e-9:
            value = v
        else:
            break
    return value


def violations(rounds, battery, poses, region_of, end_time: float) -> Violations:
    """Count violations: battery readings at 0, poses outside the floor plan, rounds that
    did not find the human within their liveness bound (an unfinished last round counts only
    if its bound has already passed at ``end_time``); rounds that broke the game's miss
    assumption are counted apart (``assumption_breaches``), whatever their length."""
    v = Violations()
    empty = [t for t, percent in battery if percent <= 0.0]
    if empty:
        v.battery_empty = 1
        v.details.append(f'battery empty at t = {empty[0]:.2f} s')
    for t, x, y in poses:
        if region_of((x, y)) is None:
            v.outside_floorplan += 1
            if v.outside_floorplan == 1:
                v.details.append(f'pose ({x:.2f}, {y:.2f}) outside the floor plan at '
                                 f't = {t:.2f} s')
    for r in rounds:
        took = r.time_to_find if r.time_to_find is not None else end_time - r.start
        if r.assumption_breach:
            v.assumption_breaches += 1
            what = 'found after' if r.time_to_find is not None else 'not found in'
            v.breach_details.append(f'round {r.index}: {r.misses} misses in {r.human} (the '
                                    f'game allows fewer), {what} {took:.1f} s')
            continue
        if r.liveness_bound is None:
            continue
        if took > r.liveness_bound:
            v.liveness += 1
            what = 'found after' if r.time_to_find is not None else 'not found in'
            v.details.append(f'round {r.index}: {what} {took:.1f} s > bound '
                             f'{r.liveness_bound:.1f} s')
    return v


def completed(rounds) -> list[Round]:
    """The rounds in which the human was found."""
    return [r for r in rounds if r.time_to_find is not None]
