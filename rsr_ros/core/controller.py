"""The switched controller of §IV-B: strategies ρ_1..ρ_N played under the automaton θ/τ.

It holds the strategies (Mealy machines over the game), the :class:`Switcher` (θ and τ)
and the active strategy's memory.  One step at (g, e) plays a = ρ_i(m, g, e), moves to
g' = δ(g, e, a), steps θ with τ's region for p at g', and — the rule this module is the
only implementation of — **restarts the new strategy in its initial memory at g' when θ
switches** (the strategy ρ_j is winning from g' in its initial memory, since g' ∈ W_j;
any other memory value of ρ_j could be outside its domain).

Both forms use :func:`restart_on_switch`: the scalar ``SwitchedController.step`` (mission
runtime, tests) and the vectorised ``move_many``/``switch_many`` that the UAM experiment
and the closed-loop model check (``verify_switching``) run over arrays of plays/nodes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from rsr_ros.core.game import Game, NO_ACTION, Strategy
from rsr_ros.core.switching import SwitchDecision, Switcher, SwitchState, Tables, theta_many


def restart_on_switch(active, new_active, next_memory, initial_memory):
    """The memory to play with after a step: ρ_i's next memory if i is kept, else the new
    strategy's initial memory (§IV-B).  Works on scalars and on numpy arrays alike."""
    initial_memory = np.asarray(initial_memory)
    out = np.where(np.asarray(new_active) == np.asarray(active), next_memory,
                   initial_memory[np.asarray(new_active)])
    return int(out) if out.ndim == 0 else out


def stack(strategies: Sequence[Strategy]):
    """Strategy tables padded to one memory size: act, mem [N, M, S, E], initial [N], M."""
    if not strategies:
        raise ValueError('a switched controller needs at least one strategy')
    shapes = {s.action.shape[1:] for s in strategies}
    if len(shapes) != 1:
        raise ValueError(f'strategies are over different games: [S, E] shapes {sorted(shapes)}')
    (S, E), = shapes
    M = max(s.num_memory for s in strategies)
    act = np.full((len(strategies), M, S, E), NO_ACTION, dtype=np.int32)
    mem = np.zeros((len(strategies), M, S, E), dtype=np.int32)
    for k, s in enumerate(strategies):
        act[k, :s.num_memory], mem[k, :s.num_memory] = s.action, s.memory
        mem[k] = np.clip(mem[k], 0, s.num_memory - 1)
    initial = np.array([s.initial_memory for s in strategies], dtype=np.int64)
    return act, mem, initial, M


@dataclass(frozen=True)
class ControlStep:
    """What one step did: the output a, the successor g', the memory now held, θ's decision."""

    action: int
    g_next: int
    memory: int                 # memory of the strategy active after the step, at g'
    decision: SwitchDecision


class SwitchedController:
    """ρ_1..ρ_N with θ/τ and the active strategy's memory (paper §IV-B), one step at a time.

    ``reset(g0, p0)`` chooses the first strategy (ρ1 without a belief); ``step(g, e, p)``
    plays one transition; ``peek(g, e)`` tells what the active strategy would play.
    ``fixed`` controllers play one strategy and never switch (uninformed / re-synthesis
    baselines share the same stepping code).  For analyses where p is abstracted (the
    model check lets τ pick any region) θ's :class:`Tables` may stand in for the
    :class:`Switcher`; only the vectorised methods are then available.
    """

    def __init__(self, strategies: Sequence[Strategy], switcher: Switcher | Tables,
                 game: Game, *, fixed: bool = False):
        self.strategies = list(strategies)
        self.game, self.fixed = game, bool(fixed)
        self.switcher = switcher if isinstance(switcher, Switcher) else None
        self._tables = switcher.tables if isinstance(switcher, Switcher) else switcher
        if not fixed and len(self.strategies) != self._tables.N:
            raise ValueError(f'{len(self.strategies)} strategies but the switcher has '
                             f'{self._tables.N} winning regions')
        self.act, self.mem, self.initial, self.M = stack(self.strategies)
        if self.act.shape[2:] != game.delta.shape[:2]:
            raise ValueError(f'strategy tables [S, E] = {self.act.shape[2:]} do not fit the '
                             f'game {game.delta.shape[:2]}')
        self.active, self.memory = 0, int(self.initial[0])

    @classmethod
    def from_bundle(cls, bundle, game: Game, **switcher_kw) -> 'SwitchedController':
        """From a loaded :class:`rsr_ros.bundle.format.Bundle` and the game it was made for."""
        strategies = [bundle.strategy(i) for i in range(len(bundle['strategies']))]
        return cls(strategies, Switcher.from_bundle(bundle, **switcher_kw), game)

    def regrow(self, strategies: Sequence[Strategy], switcher: Switcher, active: int) -> None:
        """Play on over another strategy set (the runtime library adopted or evicted).

        ``active`` is the active strategy's index in the new set: it keeps its memory and
        θ keeps V, so the rule "switch only once every goal was visited" is unaffected;
        only the strategies τ can choose from change.  Never on a fixed controller.
        """
        if self.fixed:
            raise TypeError('a fixed controller plays one strategy: it has no set to regrow')
        active = int(active)
        if not 0 <= active < len(strategies) or len(strategies) != switcher.tables.N:
            raise ValueError(f'{len(strategies)} strategies, {switcher.tables.N} winning '
                             f'regions, active {active}')
        if strategies[active] is not self.strategies[self.active]:
            raise ValueError(f'strategy {active + 1} of the new set is not the active one')
        visited = self.switcher.state.visited if self.switcher.state is not None else None
        self.strategies = list(strategies)
        self.switcher, self._tables = switcher, switcher.tables
        self.act, self.mem, self.initial, self.M = stack(self.strategies)
        self.active = active
        if visited is not None:
            switcher.state = SwitchState(visited, active)

    def with_fixed(self, strategy: Strategy) -> 'SwitchedController':
        """A controller over the same game that plays only ``strategy`` (no switching)."""
        return SwitchedController([strategy], self.switcher, self.game, fixed=True)

    @property
    def tables(self) -> Tables:
        return self._tables

    def _need_switcher(self) -> Switcher:
        if self.switcher is None:
            raise TypeError('this controller has θ tables only (no τ): use the vectorised '
                            'move_many / switch_many')
        return self.switcher

    # -- scalar -----------------------------------------------------------------------------
    def reset(self, g0: int, p0=None) -> SwitchDecision:
        """q0 = (full V, τ(ε, p0)); without a belief (or when fixed) strategy ρ1."""
        if self.fixed:
            d = SwitchDecision(0, False, 'fixed strategy (no switching)', None, frozenset())
        else:
            d = self._need_switcher().reset(int(g0), p0)
        self.active = d.active
        self.memory = int(self.initial[self.active])
        return d

    def switch_to(self, j: int, reason: str) -> SwitchDecision:
        """Make ρ_j active in its initial memory, θ restarted at q = (full V, j).

        The runtime's recovery switch (docs/robot_contract.md): after the game state was
        re-anchored to a measured g ∈ W_j, ρ_j wins from g in its initial memory (the old
        memory belongs to another state), exactly as after a θ switch or at a start.
        """
        j = int(j)
        if not 0 <= j < len(self.strategies):
            raise ValueError(f'no strategy ρ{j + 1} (have {len(self.strategies)})')
        previous = self.active
        self.active, self.memory = j, int(self.initial[j])
        if self.switcher is not None and not self.fixed:
            self.switcher.state = SwitchState(self.tables.full, j)
        return SwitchDecision(j, j != previous, reason, j, frozenset(range(self.tables.n)))

    def peek(self, g: int, e: int) -> tuple[int, int]:
        """(a, m') the active strategy plays at (m, g, e); a = NO_ACTION outside its domain."""
        return int(self.act[self.active, self.memory, g, e]), \
            int(self.mem[self.active, self.memory, g, e])

    def step(self, g: int, e: int, p=None) -> ControlStep:
        """Play (g, e): a = ρ_i(m, g, e), g' = δ(g, e, a), θ/τ with p at g', memory rule."""
        a, m_next = self.peek(g, e)
        if a == NO_ACTION:
            raise ValueError(f'ρ{self.active + 1} has no action at {self.game.state_name(g)} '
                             f'(memory {self.memory}, input {e}): outside its winning region')
        g_next = int(self.game.delta[g, e, a])
        previous = self.active
        if self.fixed:
            d = SwitchDecision(0, False, 'fixed strategy (no switching)', None, frozenset())
        else:
            d = self._need_switcher().step(g, e, a, g_next, p)
        self.active = d.active
        self.memory = restart_on_switch(previous, d.active, m_next, self.initial)
        return ControlStep(a, g_next, self.memory, d)

    # -- vectorised (experiments, model checking) -------------------------------------------
    def move_many(self, i, m, g, e):
        """Vectorised ρ_i(m, g, e): (a, m') arrays for arrays of (i, m, g, e)."""
        return self.act[i, m, g, e], self.mem[i, m, g, e]

    def switch_many(self, V, i, m_next, g, g_next, region,
                    rule: Callable = theta_many):
        """Vectorised θ (or another rule with theta_many's signature) and the memory rule:
        returns (V', i', m') for arrays of steps g → g' with regions (< 0 = none)."""
        V2, i2 = rule(self.tables, V, i, g, g_next, region)
        return V2, i2, restart_on_switch(i, i2, m_next, self.initial)
