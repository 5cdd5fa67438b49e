"""C(ρ, e_j) by executing plays (paper §III, eq. (3)), not by reading optimiser values.

For a domain where the information vector p is a distribution over n fixed environment
behaviours (the human sits in room j for the whole round), the play of a strategy ρ is
determined by ρ and j, so C(ρ, p) = Σ_j q_j C(ρ, e_j) (Assumption 2 holds by
construction) and C(ρ, e_j) is the cost of one executed play.  When behaviour j is itself
random (a look misses the human with some probability), C(ρ, e_j) is the expected cost
under it (:func:`expected_vertex_costs`, one Markov-chain solve) and Assumption 2 holds by
the law of total expectation.  :func:`worst_vertex_costs` is the worst case over the same
behaviours (every input with positive probability may happen): a longest path, the bound a
round respects whatever the environment does within its assumption.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix, identity
from scipy.sparse.linalg import spsolve

from rsr_ros.core.game import Game, GR1, NO_ACTION, play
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


def expected_cost(game: Game, strategy, cost: np.ndarray, start: int, env_prob: np.ndarray,
                  target: np.ndarray) -> float:
    """Expected total cost from ``start`` until ``target`` under a random environment.

    ``env_prob[s, e]`` is P(input e | state s).  The chain runs over the (memory, state)
    pairs reachable with positive probability; (I − M) x = r is solved exactly (sparse).
    Raises VerificationError if the strategy is undefined on a reached pair or the target
    is not reached with probability 1 (the system is then singular).
    """
    env_prob = np.asarray(env_prob, dtype=float)
    target = np.asarray(target, dtype=bool)
    S = game.num_states
    start_node = strategy.initial_memory * S + int(start)
    index, order, rows = {start_node: 0}, [start_node], []
    k = 0
    while k < len(order):
        node = order[k]
        m, s = divmod(node, S)
        for e in np.flatnonzero(env_prob[s] > 0):
            a = int(strategy.action[m, s, e])
            if a == NO_ACTION:
                raise VerificationError(f'the strategy is undefined at {game.state_name(s)} '
                                        f'after input {game.input_names[e]}')
            t = int(game.delta[s, e, a])
            pr, c = float(env_prob[s, e]), float(cost[s, e, a])
            nxt = -1
            if not target[t]:
                nxt_node = int(strategy.memory[m, s, e]) * S + t
                if nxt_node not in index:
                    index[nxt_node] = len(order)
                    order.append(nxt_node)
                nxt = index[nxt_node]
            rows.append((k, nxt, pr, c))
        k += 1
    tr = np.array(rows, dtype=float).reshape(-1, 4)
    src, dst = tr[:, 0].astype(np.int64), tr[:, 1].astype(np.int64)
    n = len(order)
    r = np.bincount(src, weights=tr[:, 2] * tr[:, 3], minlength=n)
    keep = dst >= 0
    M = csr_matrix((tr[keep, 2], (src[keep], dst[keep])), shape=(n, n))
    with np.errstate(all='ignore'):
        x = spsolve((identity(n, format='csc') - M).tocsc(), r)
    value = float(np.atleast_1d(x)[0])
    if not np.all(np.isfinite(x)) or value < 0:
        raise VerificationError(f'the play from {game.state_name(start)} does not reach the '
                                'target with probability 1')
    return value


def expected_vertex_costs(game: Game, strategy, cost: np.ndarray, start: int, env_probs,
                          target: np.ndarray) -> np.ndarray:
    """[C(ρ, e_1), …, C(ρ, e_n)] for random behaviours e_j, as expected costs."""
    return np.array([expected_cost(game, strategy, cost, start, P, target)
                     for P in env_probs])


def worst_cost(game: Game, strategy, cost: np.ndarray, start: int, env_prob: np.ndarray,
               target: np.ndarray) -> float:
    """The worst total cost from ``start`` until ``target`` over the environment's support.

    ``env_prob[s, e]`` > 0 says input e may happen at state s (only the support is read, not
    the probabilities).  The value is the longest path in the (memory, state) graph of the
    strategy reachable from ``start`` on those inputs, a step into ``target`` ending it.
    Raises VerificationError if the strategy is undefined on a reached pair, a reached state
    has no possible input, or a cycle is reachable before ``target`` (the environment can
    then keep the play from it forever: the strategy does not guarantee reaching it).
    """
    env_prob = np.asarray(env_prob, dtype=float)
    target = np.asarray(target, dtype=bool)
    S = game.num_states

    def edges(node):
        """(cost, next node or -1 at the target) per possible input at ``node``."""
        m, s = divmod(node, S)
        inputs = np.flatnonzero(env_prob[s] > 0)
        if not len(inputs):
            raise VerificationError(f'no environment input is possible at '
                                    f'{game.state_name(s)}')
        out = []
        for e in inputs:
            a = int(strategy.action[m, s, e])
            if a == NO_ACTION:
                raise VerificationError(f'the strategy is undefined at {game.state_name(s)} '
                                        f'after input {game.input_names[e]}')
            t = int(game.delta[s, e, a])
            nxt = -1 if target[t] else int(strategy.memory[m, s, e]) * S + t
            out.append((float(cost[s, e, a]), nxt))
        return out

    worst: dict[int, float] = {}        # finished nodes: their worst cost to the target
    root = strategy.initial_memory * S + int(start)
    stack = [[root, edges(root), 0, 0.0]]   # depth-first: node, its edges, next edge, max
    on_path = {root}
    while stack:
        top = stack[-1]
        node, out, k, best = top
        if k == len(out):
            stack.pop()
            on_path.discard(node)
            worst[node] = best
            continue
        c, nxt = out[k]
        if nxt >= 0 and nxt not in worst:
            if nxt in on_path:
                raise VerificationError(
                    f'the play from {game.state_name(start)} can loop at '
                    f'{game.state_name(nxt % S)} without reaching the target')
            on_path.add(nxt)
            stack.append([nxt, edges(nxt), 0, 0.0])
            continue
        top[3] = max(best, c + (worst[nxt] if nxt >= 0 else 0.0))
        top[2] = k + 1
    return worst[root]


def worst_vertex_costs(game: Game, strategy, cost: np.ndarray, start: int, env_probs,
                       target: np.ndarray) -> np.ndarray:
    """[W(ρ, e_1), …, W(ρ, e_n)]: the worst cost over each behaviour e_j's support."""
    return np.array([worst_cost(game, strategy, cost, start, P, target) for P in env_probs])
