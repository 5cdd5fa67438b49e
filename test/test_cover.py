"""Coverage LP, expansion, ε_min and the triangulation lower bound (synthetic oracle)."""
import json

from conftest import optimum, synthetic
import numpy as np
import pytest

from rsr_ros.apps.cli import main
from rsr_ros.core import cover
from rsr_ros.core import polytopes as pt
from rsr_ros.errors import UsageError

GAP_TOL = 1e-7


def samples(n, m=10_000, seed=0):
    rng = np.random.default_rng(seed)
    return np.vstack([np.eye(n), rng.dirichlet(np.ones(n), size=m)])


@pytest.mark.parametrize('n,seed', [(3, 0), (3, 1), (4, 2), (5, 3)])
def test_gap_dominates_sampled_gap_and_is_attained(n, seed):
    _, C, ell, _, _ = synthetic(n=n, K=20, N=5, seed=seed)
    gap, worst = cover.coverage_gap(C, ell)
    X = samples(n, seed=seed)
    sampled = np.max(np.min(X @ C.T, axis=1) - X @ ell)
    assert gap >= sampled - GAP_TOL
    assert np.isclose(np.min(C @ worst) - ell @ worst, gap, atol=GAP_TOL)
    assert worst.min() >= 0 and np.isclose(worst.sum(), 1.0)


def test_covered_iff_every_point_in_some_polytope():
    _, C, ell, _, _ = synthetic(n=3, K=20, N=6, seed=5)
    gap, worst = cover.coverage_gap(C, ell)
    X = samples(3, m=3000, seed=5)
    for eps, expect in [(gap + 1e-6, True), (gap - 1e-3, False)]:
        assert cover.covered(C, ell, eps) is expect
        ch = pt.Chooser(pt.halfspaces(C, ell, eps), tol=1e-6)
        if expect:
            assert all(ch.first(p) is not None for p in X)
        else:
            assert ch.first(worst) is None


@pytest.mark.parametrize('n,seed', [(3, 0), (3, 4), (4, 1), (6, 2)])
def test_epsilon_min_is_max_of_exact_gap(n, seed):
    R, C, ell, cand, oracle = synthetic(n=n, K=25, N=3, seed=seed)
    eps_min, p_star, rows = cover.epsilon_min(ell, oracle, C)
    brute, _ = cover.coverage_gap(R, ell)               # all strategies known
    assert np.isclose(eps_min, brute, atol=1e-6)
    assert np.isclose(optimum(R, p_star) - ell @ p_star, eps_min, atol=1e-9)
    assert eps_min >= pt.proposition1_epsilon(C, ell, cand) - 1e-9
    X = samples(n, m=5000, seed=seed)
    assert eps_min >= np.max(np.min(X @ R.T, axis=1) - X @ ell) - 1e-9


@pytest.mark.parametrize('seed', range(4))
def test_expand_covers_at_epsilon_min(seed):
    R, C, ell, cand, oracle = synthetic(n=3, K=25, N=2, seed=seed)
    eps_min, _, _ = cover.epsilon_min(ell, oracle, C)
    rep = cover.expand(C, ell, cand, eps_min, oracle)
    assert rep.reason == 'covered' and rep.gap <= eps_min + cover.COVER_TOL
    # every added candidate carries an optimal strategy and a row not seen before
    for k in rep.added:
        assert np.isclose(rep.costs[k] @ rep.candidates[k], optimum(R, rep.candidates[k]))
    assert len({tuple(r) for r in rep.costs[rep.added]}) == len(rep.added)
    polys = pt.halfspaces(rep.costs, ell, eps_min)
    ch = pt.Chooser(polys, tol=1e-6)
    X = samples(3, m=3000, seed=seed)
    assert all(ch.first(p) is not None for p in X)
    for p in X[:300]:                                    # Theorem 1 on the expanded set
        i = ch.first(p)
        lo, up = pt.bounds(rep.costs, i, p, eps_min)
        assert lo - 1e-6 <= optimum(R, p) <= up + 1e-9


@pytest.mark.parametrize('seed', range(3))
def test_expand_below_epsilon_min_reports_no_new_strategy(seed):
    R, C, ell, cand, oracle = synthetic(n=4, K=25, N=2, seed=seed)
    eps_min, _, _ = cover.epsilon_min(ell, oracle, C)
    eps = 0.7 * eps_min
    rep = cover.expand(C, ell, cand, eps, oracle)
    assert rep.reason == 'no new strategy' and not rep.covered
    p = rep.worst_p
    assert rep.gap > eps
    # the uncovered point is intrinsically uncoverable: C*(p) − ℓ·p > ε
    assert optimum(R, p) - ell @ p > eps
    assert pt.Chooser(pt.halfspaces(rep.costs, ell, eps)).first(p) is None
    assert rep.to_dict()['reason'] == 'no new strategy'


def test_expand_max_rounds():
    R, C, ell, cand, oracle = synthetic(n=4, K=40, N=1, seed=9)
    eps_min, _, _ = cover.epsilon_min(ell, oracle, C)
    rep = cover.expand(C, ell, cand, eps_min, oracle, max_rounds=1)
    assert rep.reason in ('max rounds', 'covered')
    assert len(rep.added) <= 1


@pytest.mark.parametrize('n,seed', [(2, 0), (3, 1), (3, 2), (4, 3)])
def test_triangulation_bound_between_linear_bound_and_optimum(n, seed):
    R, C, ell, cand, _ = synthetic(n=n, K=20, N=6, seed=seed)
    tb = cover.TriangulationBound.from_candidates(C, ell, cand)
    X = samples(n, m=2000, seed=seed)
    gain = 0.0
    for p in np.vstack([X, cand]):
        lo = tb.lower(p)
        assert ell @ p - 1e-9 <= lo <= optimum(R, p) + 1e-9
        gain = max(gain, lo - ell @ p)
    assert gain > 0.1                                    # strictly tighter somewhere
    for p, c in zip(cand, C):                            # exact at the candidates
        assert np.isclose(tb.lower(p), c @ p)


@pytest.mark.parametrize('n,seed', [(2, 0), (3, 1), (4, 3)])
def test_envelope_bound_dominates_triangulation_and_stays_below_optimum(n, seed):
    """On a line the interpolant of concave data is its envelope; above, strictly less."""
    R, C, ell, cand, _ = synthetic(n=n, K=20, N=6, seed=seed)
    tb = cover.TriangulationBound.from_candidates(C, ell, cand)
    env = cover.ConcaveEnvelopeBound.from_candidates(C, ell, cand)
    gain = 0.0
    for p in np.vstack([samples(n, m=300, seed=seed), cand]):
        lo = env.lower(p)
        assert tb.lower(p) - 1e-7 <= lo <= optimum(R, p) + 1e-7
        gain = max(gain, lo - tb.lower(p))
    assert gain > 1e-3 or n == 2                         # strictly tighter somewhere
    with pytest.raises(UsageError, match='corners'):
        cover.ConcaveEnvelopeBound(cand, C.min(axis=1))


def test_triangulation_with_corners_only_is_paper_bound():
    _, _, ell, _, _ = synthetic(n=3, seed=2)
    tb = cover.TriangulationBound(np.eye(3), ell)
    for p in samples(3, m=200):
        assert np.isclose(tb.lower(p), ell @ p)


def test_cover_command(synthetic_cli, capsys):
    path, R, C, ell, cand, eps = synthetic_cli
    assert main(['cover', '--bundle', path, '--expand', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    gap, _ = cover.coverage_gap(C, ell)
    assert np.isclose(out['gap'], gap) and out['covered'] == (gap <= eps + cover.COVER_TOL)
    assert np.isclose(out['epsilon_min'], cover.coverage_gap(R, ell)[0], atol=1e-6)
    want = 'covered' if eps >= out['epsilon_min'] else 'no new strategy'
    assert out['expansion']['reason'] == want
    assert main(['cover', '--bundle', path, '--epsilon', str(out['epsilon_min']),
                 '--expand']) == 0
    text = capsys.readouterr().out
    assert 'stopped: covered' in text and 'ε_min' in text
    assert main(['cover', '--bundle', path, '--epsilon', '-1']) == 2
