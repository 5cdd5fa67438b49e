"""Explicit game structures, GR(1) conditions and finite-memory strategies (paper §II).

A game structure is G = (G, g0, Σ_E × Σ_A, δ) with a complete transition function
δ: G × Σ_E × Σ_A → G.  Everything is stored as dense numpy arrays indexed by
integers: states 0..S-1, environment inputs 0..E-1, agent outputs 0..A-1.  At each
step the environment picks an input e, then the agent, seeing e, picks an output a.

Safety is given on transitions (the usual GR(1) reading of G S_E and G S_A):
``env_safe[s, e]`` says input e is allowed at s; ``sys_safe[s, e, a]`` says output a
is allowed at s after e.  A state where the environment has no allowed input is won
by the agent (the assumption G S_E is already violated).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Marks "no action" in a strategy table (state not in the strategy's domain).
NO_ACTION = -1


@dataclass(frozen=True)
class Game:
    """An explicit game structure (§II): ``delta[s, e, a]`` is the successor state."""

    delta: np.ndarray                      # int32 [S, E, A]
    init: np.ndarray                       # bool  [S]   initial states
    state_names: tuple[str, ...] = ()      # optional, for messages and counterexamples
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()

    def __post_init__(self):
        delta = np.asarray(self.delta)
        if delta.ndim != 3:
            raise ValueError(f'delta must be [S, E, A], got shape {delta.shape}')
        n = delta.shape[0]
        if delta.size and (delta.min() < 0 or delta.max() >= n):
            raise ValueError('delta: successor index out of range 0..S-1')
        if np.asarray(self.init).shape != (n,):
            raise ValueError(f'init must have shape ({n},), got {np.asarray(self.init).shape}')
        object.__setattr__(self, 'delta', delta.astype(np.int32, copy=False))
        object.__setattr__(self, 'init', np.asarray(self.init, dtype=bool))

    @property
    def num_states(self) -> int:
        return self.delta.shape[0]

    @property
    def num_inputs(self) -> int:
        return self.delta.shape[1]

    @property
    def num_outputs(self) -> int:
        return self.delta.shape[2]

    def state_name(self, s: int) -> str:
        return self.state_names[s] if self.state_names else f's{s}'


@dataclass(frozen=True)
class GR1:
    """A GR(1) condition (G S_E ∧ ⋀ GF E_i) → (G S_A ∧ ⋀ GF F_j), m ≥ 0, n ≥ 1."""

    env_safe: np.ndarray                         # bool [S, E]
    sys_safe: np.ndarray                         # bool [S, E, A]
    assumptions: tuple[np.ndarray, ...] = ()     # E_i, each bool [S]
    guarantees: tuple[np.ndarray, ...] = ()      # F_j, each bool [S]
    assumption_names: tuple[str, ...] = ()
    guarantee_names: tuple[str, ...] = ()

    def __post_init__(self):
        object.__setattr__(self, 'env_safe', np.asarray(self.env_safe, dtype=bool))
        object.__setattr__(self, 'sys_safe', np.asarray(self.sys_safe, dtype=bool))
        object.__setattr__(self, 'assumptions',
                           tuple(np.asarray(a, dtype=bool) for a in self.assumptions))
        object.__setattr__(self, 'guarantees',
                           tuple(np.asarray(g, dtype=bool) for g in self.guarantees))
        if not self.guarantees:
            raise ValueError('a GR(1) condition needs at least one guarantee GF F_j (n >= 1)')

    def validate(self, game: Game) -> None:
        """Raise ValueError naming the first array whose shape does not fit ``game``."""
        S, E, A = game.delta.shape
        if self.env_safe.shape != (S, E):
            raise ValueError(f'env_safe must have shape {(S, E)}, got {self.env_safe.shape}')
        if self.sys_safe.shape != (S, E, A):
            raise ValueError(f'sys_safe must have shape {(S, E, A)}, got {self.sys_safe.shape}')
        for kind, sets in (('assumption', self.assumptions), ('guarantee', self.guarantees)):
            for k, x in enumerate(sets):
                if x.shape != (S,):
                    raise ValueError(f'{kind} {k} must have shape ({S},), got {x.shape}')

    @property
    def m(self) -> int:
        return len(self.assumptions)

    @property
    def n(self) -> int:
        return len(self.guarantees)


@dataclass
class Strategy:
    """A finite-memory agent strategy (a Mealy machine over the game).

    In state s with memory m, after input e, the agent plays ``action[m, s, e]`` and
    its memory becomes ``memory[m, s, e]``.  ``NO_ACTION`` marks entries outside the
    strategy's domain.  A memoryless strategy has M = 1.
    """

    action: np.ndarray            # int32 [M, S, E]
    memory: np.ndarray            # int32 [M, S, E]
    initial_memory: int = 0
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.action = np.asarray(self.action, dtype=np.int32)
        self.memory = np.asarray(self.memory, dtype=np.int32)
        if self.action.ndim != 3 or self.action.shape != self.memory.shape:
            raise ValueError('strategy action and memory must both be [M, S, E] arrays')

    @property
    def num_memory(self) -> int:
        return self.action.shape[0]

    @classmethod
    def memoryless(cls, action: np.ndarray, **kw) -> 'Strategy':
        """Wrap an [S, E] action table as a strategy with one memory value."""
        action = np.asarray(action, dtype=np.int32)[None]
        return cls(action=action, memory=np.zeros_like(action), **kw)

    def move(self, m: int, s: int, e: int) -> tuple[int, int]:
        """One step of the Mealy machine: (output, next memory)."""
        return int(self.action[m, s, e]), int(self.memory[m, s, e])


def play(game: Game, strategy: Strategy, start: int, env, steps: int,
         memory: int | None = None):
    """Run ``strategy`` from ``start`` for ``steps`` steps with inputs chosen by ``env``.

    ``env(state, t)`` returns the input at time t.  Yields (s, e, a, s') transitions;
    stops early (raising ValueError) if the strategy has no action for (m, s, e).
    """
    m = strategy.initial_memory if memory is None else memory
    s = start
    for t in range(steps):
        e = env(s, t)
        a, m_next = strategy.move(m, s, e)
        if a == NO_ACTION:
            raise ValueError(f'strategy undefined at state {game.state_name(s)} '
                             f'(memory {m}, input {e})')
        s_next = int(game.delta[s, e, a])
        yield s, e, a, s_next
        s, m = s_next, m_next
