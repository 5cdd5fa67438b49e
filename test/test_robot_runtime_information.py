"""Issue 3 on the real service-robot bundle: S_i, Theorem 1, coverage, expansion, ε_min."""
from conftest import REPO
import numpy as np
import pytest
from scipy.sparse import csr_matrix, identity
from scipy.sparse.linalg import spsolve

from rsr_ros import domains
from rsr_ros.bundle import format as bundles
from rsr_ros.core import cover, polytopes

#: Seconds; costs are travel and charging times of order 10-200 s.
COST_TOL = 1e-6


@pytest.fixture(scope='module')
def robot():
    return domains.get('service_robot')


@pytest.fixture(scope='module')
def bundle():
    return bundles.load(str(REPO / 'strategies' / 'service_robot' / 'bundle.json'))


def random_simplex(rng, k, n=3):
    return rng.dirichlet(np.ones(n), size=k)


def markov_cost(robot, strategy, p):
    """E[time to find] of a memoryless strategy under the stochastic reveals for p.

    Solved as an absorbing Markov chain (I - Q) t = c, independently of the executed
    per-room plays that C(ρ, e_j) is computed from.
    """
    S = robot.game.num_states
    P = robot.env_probabilities(p)
    rows, cols, vals, c = [], [], [], np.zeros(S)
    for s in range(S):
        if robot.found[s]:
            continue  # absorbing: the human has been found
        for e in np.flatnonzero(P[s] > 0):
            a = strategy.action[0, s, e]
            if a < 0:
                continue
            rows.append(s)
            cols.append(int(robot.game.delta[s, e, a]))
            vals.append(P[s, e])
            c[s] += P[s, e] * robot.cost[s, e, a]
    Q = csr_matrix((vals, (rows, cols)), shape=(S, S))
    keep = ~robot.found
    Q = Q[keep][:, keep]
    t = spsolve((identity(Q.shape[0], format='csc') - Q).tocsc(), c[keep])
    return float(t[np.flatnonzero(keep) == robot.round_start][0])


def test_assumption2_holds_numerically_for_each_strategy(robot, bundle):
    rng = np.random.default_rng(3)
    for i in range(len(bundle.strategies)):
        strategy = bundle.strategy(i)
        for p in [*np.eye(3) * 0.998 + 0.001 / 1.5, *random_simplex(rng, 3)]:
            p = p / p.sum()
            assert markov_cost(robot, strategy, p) == pytest.approx(bundle.C[i] @ p, abs=1e-6)


def test_candidates_lie_in_their_polytopes_and_h_is_recomputed(bundle):
    polys = polytopes.halfspaces(bundle.C, bundle.ell, bundle.epsilon)
    for i, ((H, b), stored) in enumerate(zip(polys, bundle.polytope_arrays())):
        np.testing.assert_allclose(H, stored[0], atol=1e-12)
        np.testing.assert_allclose(b, stored[1], atol=1e-12)
        assert polytopes.contains(H, b, bundle.P[i])
    assert bundle.epsilon == pytest.approx(
        polytopes.proposition1_epsilon(bundle.C, bundle.ell, bundle.P))


def test_theorem1_bounds_hold_against_exact_resynthesis(robot, bundle):
    """≥ 200 random p inside ∪S_i: C(ρ_i,p) − ε ≤ C*(p) ≤ C(ρ_i,p) for the chosen i."""
    rng = np.random.default_rng(7)
    polys = bundle.polytope_arrays()
    checked = 0
    while checked < 200:
        p = random_simplex(rng, 1)[0]
        regions = polytopes.region_of(polys, p)
        if not regions:
            continue
        star = robot.optimum(p)
        for i in regions:
            lo, hi = polytopes.bounds(bundle.C, i, p, bundle.epsilon)
            assert lo - COST_TOL <= star <= hi + COST_TOL, (p, i, lo, star, hi)
        checked += 1


def test_epsilon_min_covers_by_expansion_and_smaller_stops_honestly(robot, bundle):
    eps_min, p_star, _ = cover.epsilon_min(bundle.ell, robot.optimal_costs, bundle.C)
    assert eps_min >= bundle.epsilon - COST_TOL  # at least Proposition 1's ε
    assert robot.optimum(p_star) - bundle.ell @ p_star == pytest.approx(eps_min, abs=1e-6)
    # at ε_min (+ the LP tolerance) expansion ends covered
    report = cover.expand(bundle.C, bundle.ell, bundle.P, eps_min + 1e-6, robot.optimal_costs)
    assert report.reason == 'covered'
    gap, _ = cover.coverage_gap(report.costs, bundle.ell)
    assert gap <= eps_min + 1e-6
    # below ε_min no candidate set can cover: the loop says so and names the point
    report = cover.expand(bundle.C, bundle.ell, bundle.P, 0.9 * eps_min, robot.optimal_costs)
    assert report.reason == 'no new strategy'
    assert robot.optimum(report.worst_p) - bundle.ell @ report.worst_p > 0.9 * eps_min


def test_triangulation_bound_is_tighter_on_table1_points(robot, bundle):
    tri = cover.TriangulationBound.from_candidates(bundle.C, bundle.ell, bundle.P)
    for p in ([0.1, 0.8, 0.1], [0.0, 0.1, 0.9], [0.6, 0.3, 0.1]):
        p = np.array(p)
        star = robot.optimum(p)
        assert bundle.ell @ p - COST_TOL <= tri.lower(p) <= star + COST_TOL
    assert tri.lower(np.array([0.1, 0.8, 0.1])) > bundle.ell @ np.array([0.1, 0.8, 0.1]) + 1.0


def test_envelope_bound_on_table1_points(bundle):
    """The LP concave envelope of the same values (no re-synthesis): 33.32 and 42.01 where
    the candidate triangulation gives 32.65 and 38.67 (docs/polytopes.md)."""
    env = cover.ConcaveEnvelopeBound.from_candidates(bundle.C, bundle.ell, bundle.P)
    tri = cover.TriangulationBound.from_candidates(bundle.C, bundle.ell, bundle.P)
    got = [env.lower(p) for p in ([0.1, 0.8, 0.1], [0.0, 0.1, 0.9], [0.6, 0.3, 0.1])]
    assert np.round(got, 2).tolist() == [33.32, 26.78, 42.01]
    assert tri.lower([0.6, 0.3, 0.1]) < got[2] - 3.0
