"""The switching automaton of §IV-B: state (V, i), transition function θ, choice τ.

V ⊆ {0..n-1} (a bitmask int) are the liveness guarantees F_j visited since the last
reset, i the active strategy.  θ (paper §IV-B, both bullets):

    θ((V, i), ((g, e, a, g'), S_j)) = (∅, j)                if V = full and g' ∈ W_j
                                     (V ∪ {k | g ∈ F_k}, i)  otherwise

and τ feeds θ the region i_j = min{i | p ∈ S_i and g' ∈ W_i}.  Reading of the edge
cases (docs/switching.md): the visit update uses g, the *source* of the transition;
on a reset the goals of g are dropped, which is harmless because V was already full,
and the next interval starts counting at g', where the new strategy starts (in its
initial memory).  j = i: the paper's first bullet (no j ≠ i) resets V without a switch,
so the belief is ignored until all goals are visited again; by default V instead stays
full until a real switch (``reset_on_stay=False``), which is as sound — every interval
between two switches still visits all goals, and without switches one winning strategy
plays on — and lets the belief at the next decision point count.  ``reset_on_stay=True``
is the paper's literal reading.  When no S_i with g' ∈ W_i contains p,
τ falls back to the dominating strategy argmin C[i]·p among those with g' ∈ W_i (the
paper uses N); any strategy winning from g' keeps φ, dominance only affects cost.

Everything here is pure and deterministic; ``theta_many`` is the vectorised θ the
verifier (``rsr_ros.core.verify_switching``) explores, tested equal to ``theta``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np

from rsr_ros.core.polytopes import Chooser, MEMBERSHIP_TOL
from rsr_ros.errors import BundleError

#: Up to this many guarantees, the names of every visited set V are precomputed.
NAME_TABLE_GOALS = 12


class SwitchState(NamedTuple):
    """A state q = (V, i) of the switching automaton: V as a bitmask, i 0-based."""

    visited: int
    active: int


@dataclass(frozen=True)
class SwitchDecision:
    """What one step decided: the strategy to use from now on, and why."""

    active: int                 # 0-based index of the strategy to play now
    switched: bool              # True iff ``active`` changed: restart it in its initial memory
    reason: str                 # one human-readable line
    region: int | None          # τ's region i_j fed to θ (None: no strategy wins from g')
    visited: frozenset          # V after the step (0-based guarantee indices)


class Tables:
    """θ's precomputed data: W_i as bool [N, S], the goal bitmask of each state, full V."""

    def __init__(self, winning: Sequence[np.ndarray], guarantees: Sequence[np.ndarray],
                 reset_on_stay: bool = False, reuse: 'Tables | None' = None):
        """``reuse``: tables whose W_i sets may be shared (by the identity of the W array:
        a grown strategy set rebuilds only the new strategies' sets)."""
        W = np.array([np.asarray(w, dtype=bool) for w in winning])
        F = np.array([np.asarray(f, dtype=bool) for f in guarantees])
        if W.ndim != 2 or W.shape[0] == 0:
            raise ValueError(f'winning must be N >= 1 bool [S] masks, got shape {W.shape}')
        if F.ndim != 2 or F.shape[0] == 0 or F.shape[1] != W.shape[1]:
            raise ValueError(f'guarantees must be n >= 1 bool [{W.shape[1]}] masks, '
                             f'got shape {F.shape}')
        if F.shape[0] > 62:
            raise ValueError('at most 62 guarantees fit the V bitmask')
        self.winning = W                                         # [N, S]
        self.N, self.S = W.shape
        self.n = F.shape[0]
        self.full = (1 << self.n) - 1
        self.goal_bits = (F.astype(np.int64) << np.arange(self.n)[:, None]).sum(axis=0)
        # plain-Python copies: scalar θ without numpy scalar overhead
        self._bits = self.goal_bits.tolist()
        known = {} if reuse is None else {id(w): k for k, w in enumerate(reuse._sources)}
        self._sources = list(winning)
        self._win = [reuse._win[known[id(w)]] if id(w) in known else
                     set(np.flatnonzero(W[k]).tolist()) for k, w in enumerate(winning)]
        self.winners = W.T.copy()                                # [S, N]: who wins from s
        self.reset_on_stay = bool(reset_on_stay)                 # the paper's j = i reset


def theta(state: SwitchState, transition, region: int | None, tables: Tables) -> SwitchState:
    """θ((V, i), ((g, e, a, g'), S_region)) of §IV-B; region None = p in no usable S_j."""
    V, i = state
    g, _e, _a, g_next = transition
    if V == tables.full and region is not None and g_next in tables._win[region] \
            and (region != i or tables.reset_on_stay):
        return SwitchState(0, int(region))                       # first bullet: reset, switch
    return SwitchState(V | tables._bits[g], i)                   # second bullet: record g


def theta_many(tables: Tables, V, i, g, g_next, region):
    """Vectorised θ over arrays; ``region`` < 0 means None.  Returns (V', i')."""
    V, i, g, g_next, region = (np.asarray(x, dtype=np.int64) for x in (V, i, g, g_next, region))
    has = region >= 0
    reset = (V == tables.full) & has & tables.winning[np.where(has, region, 0), g_next]
    if not tables.reset_on_stay:
        reset &= region != i
    return (np.where(reset, 0, V | tables.goal_bits[g]), np.where(reset, region, i))


def naive_theta(state: SwitchState, transition, region: int | None,
                tables: Tables) -> SwitchState:
    """The NAIVE switcher (for contrast, not for use): follow the current region at once.

    Switches whenever the region's strategy differs from the active one and wins from g',
    ignoring V (kept at 0).  ``rsr_ros.core.verify_switching`` shows it can violate φ.
    """
    i = state.active
    g_next = transition[3]
    if region is not None and region != i and g_next in tables._win[region]:
        return SwitchState(0, int(region))
    return SwitchState(0, i)


def naive_theta_many(tables: Tables, V, i, g, g_next, region):
    """Vectorised ``naive_theta``; ``region`` < 0 means None.  Returns (V', i')."""
    i, g_next, region = (np.asarray(x, dtype=np.int64) for x in (i, g_next, region))
    has = region >= 0
    go = has & (region != i) & tables.winning[np.where(has, region, 0), g_next]
    return np.zeros_like(i), np.where(go, region, i)


def _bundle_arrays(b, tol: float = MEMBERSHIP_TOL):
    """(polytopes, winning, guarantees, costs, chooser) from a loaded bundle dict or Bundle.

    With ``vertex_optimum`` and ``epsilon`` present the chooser tests (6)–(7) in the
    O(N·n) form ``Chooser.from_costs``; which S_i is reported never affects φ (the
    verifier lets the region be anything), only cost.
    """
    try:
        game = b['game']
        S = int(game['num_states'])
        polys = [(np.asarray(q['H'], float), np.asarray(q['b'], float))
                 for q in b.get('polytopes', [])]
        winning, guarantees = [], []
        for s in b['strategies']:
            w = np.zeros(S, dtype=bool)
            w[np.asarray(s['winning'], dtype=np.int64)] = True
            winning.append(w)
        for states in game['guarantees']:
            f = np.zeros(S, dtype=bool)
            f[np.asarray(states, dtype=np.int64)] = True
            guarantees.append(f)
        costs = np.asarray(b['costs'], dtype=float)
        chooser = None
        if 'vertex_optimum' in b and 'epsilon' in b:
            chooser = Chooser.from_costs(costs, b['vertex_optimum'], float(b['epsilon']), tol)
        elif not polys:
            raise BundleError('bundle: the switcher needs polytopes or vertex_optimum and '
                              'epsilon (a domain without Assumption 2 has no S_i)')
    except KeyError as exc:
        raise BundleError(f'bundle: missing key {exc.args[0]!r} needed by the switcher') from None
    except (TypeError, ValueError, IndexError) as exc:
        raise BundleError(f'bundle: malformed switching data ({exc})') from None
    return polys, winning, guarantees, costs, chooser


class Switcher:
    """The runtime switching function τ over the automaton θ (§IV-B), one step at a time.

    ``Switcher(polytopes, winning, guarantees, costs)`` from arrays: polytopes [(H_i, b_i)],
    winning/guarantees bool [S] masks and C (N×n); or ``Switcher.from_bundle(bundle)``.
    ``reset(g0, p0)`` then ``step(g, e, a, g', p)`` after every transition.  Strategies and
    their memory are :class:`rsr_ros.core.controller.SwitchedController`'s business.
    """

    def __init__(self, polytopes, winning, guarantees, costs=None, *,
                 tol: float = MEMBERSHIP_TOL, goal_names: Sequence[str] = (),
                 chooser: Chooser | None = None, reset_on_stay: bool = False,
                 reuse: Tables | None = None):
        self.tables = Tables(winning, guarantees, reset_on_stay, reuse)
        self.chooser = Chooser(polytopes, tol=tol) if chooser is None else chooser
        if self.chooser.N != self.tables.N:
            raise ValueError(f'{self.chooser.N} polytopes but {self.tables.N} winning regions')
        self.C = None if costs is None else np.asarray(costs, dtype=float)
        if self.C is not None and self.C.shape != (self.tables.N, self.chooser.n):
            raise ValueError(f'costs must be {self.tables.N}×{self.chooser.n}, got {self.C.shape}')
        self.n, self.N = self.tables.n, self.tables.N
        names = list(goal_names) or [f'F{j + 1}' for j in range(self.n)]
        self._goal_names = names
        self._vsets = ([frozenset(j for j in range(self.n) if V >> j & 1)
                        for V in range(1 << self.n)] if self.n <= NAME_TABLE_GOALS else None)
        self._vtext = ([self._set_text(V) for V in range(1 << self.n)]
                       if self.n <= NAME_TABLE_GOALS else None)
        self.state: SwitchState | None = None

    @classmethod
    def from_bundle(cls, bundle, tol: float = MEMBERSHIP_TOL, **kw) -> 'Switcher':
        """From a loaded bundle (dict or ``rsr_ros.bundle.format.Bundle``)."""
        polys, winning, guarantees, costs, chooser = _bundle_arrays(bundle, tol)
        return cls(polys, winning, guarantees, costs, tol=tol, chooser=chooser, **kw)

    def regrown(self, winning, costs, chooser: Chooser) -> 'Switcher':
        """θ/τ over another strategy set (the runtime library grew or shrank): the same
        guarantees, goal names and θ reading; W_k, C and the S_k test of the new set.  The
        automaton state is the caller's to carry over (indices may have shifted)."""
        goals = [(self.tables.goal_bits >> j & 1).astype(bool) for j in range(self.n)]
        return Switcher([], winning, goals, costs, goal_names=self._goal_names,
                        chooser=chooser, reset_on_stay=self.tables.reset_on_stay,
                        reuse=self.tables)

    # -- helpers -------------------------------------------------------------------------
    def _set_text(self, V: int) -> str:
        return '{' + ', '.join(self._goal_names[j] for j in range(self.n) if V >> j & 1) + '}'

    def _vset(self, V: int) -> frozenset:
        if self._vsets is not None:
            return self._vsets[V]
        return frozenset(j for j in range(self.n) if V >> j & 1)

    def region(self, g: int, p) -> tuple[int | None, str]:
        """τ's region index for p at state g: min{i | p ∈ S_i, g ∈ W_i}, else the fallback.

        Returns (index or None, how) with how ∈ {'region', 'fallback', 'none'}.
        """
        p = np.asarray(p, dtype=float)
        wins = self.tables.winners[g]
        mask = self.chooser.members(p) & wins
        i = int(mask.argmax())
        if mask[i]:
            return i, 'region'
        if not wins.any():
            return None, 'none'
        if self.C is None:
            return int(wins.argmax()), 'fallback'
        return int(np.where(wins, self.C @ p, np.inf).argmin()), 'fallback'  # dominating

    def theta(self, state: SwitchState, transition, region: int | None) -> SwitchState:
        """θ with this switcher's tables (pure)."""
        return theta(state, transition, region, self.tables)

    # -- the runtime interface -------------------------------------------------------------
    def reset(self, g0: int, p0=None) -> SwitchDecision:
        """q0 = ({all}, τ(ε, p0)): the first strategy, chosen as τ at g0 (with fallback).

        Without a belief (p0 None) τ has no region: start with ρ1 until one arrives."""
        if p0 is None:
            self.state = SwitchState(self.tables.full, 0)
            return SwitchDecision(0, False, 'no belief yet: start with ρ1 (strategy 1) until '
                                  'one arrives', None, self._vset(self.tables.full))
        j, how = self.region(int(g0), p0)
        if j is None:   # no strategy wins from g0: the paper's min({i | p0 ∈ S_i} ∪ {N})
            j = self.chooser.choose(np.asarray(p0, dtype=float))
            reason = (f"start: no strategy wins from state {g0}; the paper's rule "
                      f'min({{i | p ∈ S_i}} ∪ {{N}}) gives ρ{j + 1}')
        elif how == 'region':
            reason = f'start: p ∈ S_{j + 1} and g0 ∈ W_{j + 1} → ρ{j + 1}'
        else:
            reason = (f'start: p in no S_i with g0 ∈ W_i → dominating ρ{j + 1} '
                      f'among the strategies winning from g0')
        self.state = SwitchState(self.tables.full, j)
        return SwitchDecision(j, False, reason, j, self._vset(self.tables.full))

    def step(self, g: int, e: int, a: int, g_next: int, p=None) -> SwitchDecision:
        """One θ transition for (g, e, a, g') with τ's region for p at g'.

        Without a belief (p None, absent or stale) τ has no region: θ's second bullet keeps
        ρ_i and records the visit."""
        if self.state is None:
            raise RuntimeError('Switcher.step before reset')
        V, i = self.state
        if p is None:
            self.state = theta(self.state, (g, e, a, g_next), None, self.tables)
            return SwitchDecision(i, False, f'no belief (absent or older than belief_timeout): '
                                  f'keep ρ{i + 1}', None, self._vset(self.state.visited))
        j, how = self.region(g_next, p)
        new = theta(self.state, (g, e, a, g_next), j, self.tables)
        self.state = new
        V2, i2 = new
        if V == self.tables.full:
            done = f'all {self.n} goals visited under ρ{i + 1}'
            if j is None:
                reason = f"{done}; no strategy wins from g' → keep ρ{i + 1}"
            else:
                why = (f"p ∈ S_{j + 1} and g' ∈ W_{j + 1}" if how == 'region' else
                       f"p in no S_i with g' ∈ W_i, dominating winner is ρ{j + 1}")
                reason = (f'{done}; {why} → switch to ρ{j + 1}' if i2 != i else
                          f'{done}; {why}: already active → keep ρ{i + 1}, '
                          + ('restart visit tracking' if self.tables.reset_on_stay else
                             'all goals still count as visited'))
        else:
            vt = self._vtext[V2] if self._vtext is not None else self._set_text(V2)
            reason = (f'visited {vt} of {self.n} goals under ρ{i + 1}; '
                      f'no switch before all are visited')
            if j is not None and j != i:
                reason += f' (τ prefers ρ{j + 1})'
        return SwitchDecision(i2, i2 != i, reason, j, self._vset(V2))
