"""C(ρ, e_j) by executing plays (paper §III, eq. (3)), not by reading optimiser values.

For a domain where the information vector p is a distribution over n fixed environment
behaviours (the human sits in room j for the whole round), the play of a strategy ρ is
determined by ρ and j, so C(ρ, p) = Σ_j q_j C(ρ, e_j) (Assumption 2 holds by
construction) and C(ρ, e_j) is the cost of one executed play.
"""
from __future__ import annotations

import numpy as np

from rsr_ros.core.game import Game, GR1, play
from rsr_ros.errors import VerificationError


def play_cost(game: Game, spec: GR1, strategy, cost: np.ndarray, start: int,
              env_input: np.ndarray, target: np.ndarray) -> tuple[float, list]:
    """Total cost from ``start`` until the play first enters ``target``, and the trace.

    ``env_input[s]`` is the (memoryless) environment's input at state s.  Raises
    VerificationError if the environment input is not allowed, the strategy has no legal
    output, or the play repeats a (memory, state) pair before reaching ``target`` (then
    it never does).
    """
    env_input = np.asarray(env_input, dtype=np.int64)
    target = np.asarray(target, dtype=bool)
    limit = strategy.num_memory * game.num_states + 1

    def env(s, _t):
        e = int(env_input[s])
        if not spec.env_safe[s, e]:
            raise VerificationError(f'environment input {e} is not allowed at '
                                    f'{game.state_name(s)}')
        return e

    total, trace, seen = 0.0, [], set()
    m = strategy.initial_memory
    try:
        for s, e, a, s_next in play(game, strategy, start, env, limit):
            if (m, s) in seen:
                raise VerificationError(f'the play from {game.state_name(start)} loops at '
                                        f'{game.state_name(s)} without reaching the target')
            seen.add((m, s))
            if not spec.sys_safe[s, e, a]:
                raise VerificationError(f'output {a} is not allowed at {game.state_name(s)}')
            total += float(cost[s, e, a])
            trace.append((s, e, a, s_next))
            m = int(strategy.memory[m, s, e])
            if target[s_next]:
                return total, trace
    except ValueError as exc:                 # game.play: strategy undefined
        raise VerificationError(str(exc)) from None
    raise VerificationError(f'the play from {game.state_name(start)} does not reach the target')


def vertex_costs(game: Game, spec: GR1, strategy, cost: np.ndarray, start: int,
                 env_inputs, target: np.ndarray) -> np.ndarray:
    """[C(ρ, e_1), …, C(ρ, e_n)]: one executed play per environment behaviour."""
    return np.array([play_cost(game, spec, strategy, cost, start, env, target)[0]
                     for env in env_inputs])
