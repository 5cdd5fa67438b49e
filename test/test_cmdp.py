"""core.cmdp: column generation for min_policy max_k E[cost_k] against a direct occupation LP
on random MDPs, its certified bounds, the rounding, and the multichain refusal."""
import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.sparse import coo_matrix

from rsr_ros.core import cmdp, rounding

#: Two exact solutions of the same LP agree this closely.
TOL = 1e-9


def random_mdp(seed, V=14, E=3, A=3, K=3):
    """Input 0 (probability 0.25) sends every node to node 0: every policy is unichain."""
    rng = np.random.default_rng(seed)
    succ = rng.integers(0, V, (V, E, A))
    succ[:, 0, :] = 0
    allowed = rng.random((V, E, A)) < 0.6
    allowed[:, :, 0] = True
    q = np.tile([0.25, 0.35, 0.4], (V, 1))
    cost = rng.random((V, K)) * rng.choice([0.1, 1.0, 3.0], K)
    return succ, allowed, q, cost


def direct_lp(succ, allowed, q, cost):
    """Solve min t, Σ x·C_k ≤ t over occupation measures x(v, e, a) (flow, split, Σx = 1)."""
    V, E, A = succ.shape
    v, e, a = np.nonzero(allowed)
    n, K = len(v), cost.shape[1]
    rows, cols, vals = [], [], []
    for j in range(n):                                  # flow: out of v minus into succ
        rows += [v[j], succ[v[j], e[j], a[j]]]
        cols += [j, j]
        vals += [1.0, -1.0]
        for e2 in range(E):                             # split: Σ_a x(v, e2) − q(e2) Σ x(v)
            rows.append(V + v[j] * E + e2)
            cols.append(j)
            vals.append((1.0 if e2 == e[j] else 0.0) - q[v[j], e2])
    A_eq = coo_matrix((vals, (rows, cols)), shape=(V + V * E, n + 1)).toarray()
    A_eq = np.vstack([A_eq, np.r_[np.ones(n), 0.0]])
    A_ub = np.c_[cost[v].T, -np.ones(K)]
    res = linprog(np.r_[np.zeros(n), 1.0], A_ub=A_ub, b_ub=np.zeros(K), A_eq=A_eq,
                  b_eq=np.r_[np.zeros(V + V * E), 1.0], bounds=(0, None), method='highs',
                  options={'primal_feasibility_tolerance': 1e-10,
                           'dual_feasibility_tolerance': 1e-10})
    assert res.status == 0
    return res.fun


@pytest.mark.parametrize('seed', range(6))
def test_column_generation_matches_the_direct_lp(seed):
    succ, allowed, q, cost = random_mdp(seed)
    mdp = cmdp.InputMDP(succ, allowed, q, cost, np.ones(len(succ), dtype=bool), 0)
    sol = cmdp.solve_minmax(mdp, np.zeros(q.shape, dtype=np.int64))
    assert abs(sol.value - direct_lp(succ, allowed, q, cost)) < TOL
    assert sol.lower <= sol.value + TOL and sol.value - sol.lower < TOL
    assert abs(sol.weights.sum() - 1) < TOL and (sol.weights >= -TOL).all()
    mix = sum(w * ev.cost for w, ev in zip(sol.weights, sol.evaluations))
    assert mix.max() <= sol.value + TOL                   # the mixture attains the value
    pol, ev, _mixed = rounding.round_mixture(mdp, sol, steps=10, tol=1e-9)
    assert mdp.valid(pol) and ev.cost.max() >= sol.value - TOL
    used = [e.cost.max() for w, e in zip(sol.weights, sol.evaluations) if w > 0]
    assert ev.cost.max() <= min(used) + TOL              # no worse than a mixed policy


def test_evaluation_against_power_iteration():
    succ, allowed, q, cost = random_mdp(11)
    mdp = cmdp.InputMDP(succ, allowed, q, cost, np.ones(len(succ), dtype=bool), 0)
    rng = np.random.default_rng(1)
    pol = np.array([[rng.choice(np.flatnonzero(allowed[v, e])) for e in range(3)]
                    for v in range(len(succ))])
    P = np.zeros((len(succ), len(succ)))
    for v in range(len(succ)):
        for e in range(3):
            P[v, succ[v, e, pol[v, e]]] += q[v, e]
    pi = np.linalg.matrix_power(P, 4096)[0]
    ev = mdp.evaluate(pol)
    assert np.abs(ev.mass - pi).max() < TOL and np.abs(ev.cost - pi @ cost).max() < TOL
    # the bias solves the Poisson equation g + h = C + P h with h(start) = 0
    assert np.abs(ev.cost + ev.bias - cost - P @ ev.bias).max() < TOL


def test_multichain_policy_is_refused():
    """Two absorbing nodes: the chain from node 0 never meets node 1's class."""
    succ = np.array([[[0]], [[1]]])
    mdp = cmdp.InputMDP(succ, np.ones((2, 1, 1), dtype=bool), np.ones((2, 1)),
                        np.ones((2, 1)), np.ones(2, dtype=bool), 0)
    with pytest.raises(cmdp.MultichainError):
        mdp.evaluate(np.zeros((2, 1), dtype=np.int64))


@pytest.mark.parametrize('seed', range(4))
def test_warm_and_cold_paths_reach_the_same_certified_value(seed):
    """The previous loop (cold) and the seeded one give the direct LP's value; seeds that are
    not policies here (wrong shape, a disallowed or missing action) are skipped."""
    succ, allowed, q, cost = random_mdp(seed)
    mdp = cmdp.InputMDP(succ, allowed, q, cost, np.ones(len(succ), dtype=bool), 0)
    start = np.zeros(q.shape, dtype=np.int64)
    exact = direct_lp(succ, allowed, q, cost)
    cold = cmdp.solve_minmax(mdp, start, cold=True)
    v, e, a = np.argwhere(~allowed)[0]
    disallowed = start.copy()
    disallowed[v, e] = a
    bad = [np.zeros((2, 2), dtype=np.int64), np.full(q.shape, -1), disallowed]
    warm = cmdp.solve_minmax(mdp, start, warm=bad + cold.policies)
    for sol in (cold, warm):
        assert abs(sol.value - exact) < TOL and sol.value - sol.lower < TOL
        mix = sum(w * ev.cost for w, ev in zip(sol.weights, sol.evaluations))
        assert mix.max() <= sol.value + TOL
        assert all(mdp.valid(pol) for pol in sol.policies)
    assert len(warm.policies) >= len(cold.policies)           # every cold column was a seed


@pytest.mark.parametrize('seed', range(4))
def test_face_holds_the_mixture_and_both_roundings_are_valid(seed):
    """Every policy of the optimal mixture plays greedy actions (the face) where it has mass,
    the face's own policy has the LP value as its λ-weighted gain, and both roundings return
    an allowed policy between the value and the best mixed policy."""
    succ, allowed, q, cost = random_mdp(seed)
    mdp = cmdp.InputMDP(succ, allowed, q, cost, np.ones(len(succ), dtype=bool), 0)
    sol = cmdp.solve_minmax(mdp, np.zeros(q.shape, dtype=np.int64))
    greedy, base = rounding.face(mdp, sol)
    for w, pol, ev in zip(sol.weights, sol.policies, sol.evaluations):
        if w > 1e-9:
            played = ev.mass[mdp.vv] > 1e-12
            assert greedy[np.arange(len(mdp.vv)), pol[mdp.vv, mdp.ee]][played].all()
    assert abs(sol.lam @ mdp.evaluate(base).cost - sol.value) < TOL
    used = min(e.cost.max() for w, e in zip(sol.weights, sol.evaluations) if w > 0)
    for how in (rounding.round_mixture, rounding.round_mixture_lp):
        pol, ev, _mixed = how(mdp, sol, 10, 1e-9)
        assert mdp.valid(pol) and sol.value - TOL <= ev.cost.max() <= used + TOL
        assert np.allclose(ev.cost, mdp.evaluate(pol).cost)


def chain_mdp(transient_cycle: bool):
    """One action per input: {0, 1, 2} recurrent (0 the start); 3 → 4 → 5 transient, 5 with a
    self-loop (and 4 → 3 with ``transient_cycle``), each also leaking to the recurrent part."""
    succ = np.array([[1, 2], [0, 2], [0, 1], [4, 0], [3 if transient_cycle else 5, 1],
                     [5, 2]])[:, :, None]
    q = np.tile([0.6, 0.4], (6, 1))
    cost = np.random.default_rng(3).random((6, 2))
    return cmdp.InputMDP(succ, np.ones(succ.shape, dtype=bool), q, cost,
                         np.ones(6, dtype=bool), 0), succ[:, :, 0], q, cost


@pytest.mark.parametrize('transient_cycle', [False, True])
def test_block_triangular_evaluation_solves_the_poisson_equation(transient_cycle):
    """The recurrent class is solved alone and the acyclic transient rest by a triangular
    solve (``_chain_blocks``); a transient cycle takes the whole-chain solve.  Either way the
    mass is the chain's stationary distribution and the bias solves g + h = C + P h."""
    mdp, succ, q, cost = chain_mdp(transient_cycle)
    pol = np.zeros(q.shape, dtype=np.int64)
    N = len(succ)
    src, dst = mdp.index[mdp.vv], mdp.index[succ[mdp.vv, mdp.ee]]
    blocks = cmdp._chain_blocks(N, src, dst, mdp.w, 0)
    if transient_cycle:
        assert blocks is None
    else:
        rec, order = blocks
        assert rec.tolist() == [0, 1, 2] and order.tolist() == [5, 4, 3]   # successors first
    P = np.zeros((N, N))
    np.add.at(P, (np.repeat(np.arange(N), 2), succ.ravel()), q.ravel())
    pi = np.linalg.matrix_power(P, 4096)[0]
    ev = mdp.evaluate(pol)
    assert np.abs(ev.mass - pi).max() < TOL and np.abs(ev.cost - pi @ cost).max() < TOL
    assert np.abs(ev.mass[3:]).max() == 0.0 and ev.bias[0].tolist() == [0.0, 0.0]
    assert np.abs(ev.cost + ev.bias - cost - P @ ev.bias).max() < TOL


def test_block_and_whole_solves_agree_on_random_policies(monkeypatch):
    """On random MDPs whose policies keep the cycle 0-3 recurrent and leave the rest an
    acyclic transient part, the block-triangular evaluation and the one LU on the whole chain
    give the same gain, biases and mass."""
    split = 0
    for seed in range(6):
        succ, allowed, q, cost = random_mdp(seed, V=40)
        succ[4:] %= np.arange(4, len(succ))[:, None, None]  # nodes 4+ lead to lower ones
        succ[:4, :, 0] = (np.arange(4)[:, None] + 1) % 4    # action 0 cycles through 0-3
        mdp = cmdp.InputMDP(succ, allowed, q, cost, np.ones(len(succ), dtype=bool), 0)
        rng = np.random.default_rng(seed)
        pol = np.array([[rng.choice(np.flatnonzero(allowed[v, e])) for e in range(3)]
                        for v in range(len(succ))])
        pol[:4] = 0
        src, dst = mdp.index[mdp.vv], mdp.index[succ[mdp.vv, mdp.ee, pol[mdp.vv, mdp.ee]]]
        split += cmdp._chain_blocks(len(succ), src, dst, mdp.w, 0) is not None
        ev = mdp.evaluate(pol)
        with monkeypatch.context() as m:
            m.setattr(cmdp, '_chain_blocks', lambda *args: None)
            whole = mdp.evaluate(pol)
        assert np.abs(ev.cost - whole.cost).max() < TOL
        assert np.abs(ev.bias - whole.bias).max() < TOL
        assert np.abs(ev.mass - whole.mass).max() < TOL
    assert split == 6                                        # the block path was taken
