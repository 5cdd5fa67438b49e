"""Polytopes (6)–(7), Proposition 1, Theorem 1 and the vectorised choice τ (synthetic data).

The synthetic problem has exactly the real structure: a finite set of strategies with
cost vectors R[k], C*(p) = min_k R[k]·p, and each candidate's strategy optimal at p_i.
"""
import json

from conftest import optimum, REPO, synthetic
import numpy as np
import pytest

from rsr_ros import domains
from rsr_ros.apps.cli import main
from rsr_ros.apps.plots.partition import polygon
from rsr_ros.bundle.format import load
from rsr_ros.core import polytopes as pt
from rsr_ros.errors import UsageError

BUNDLE = REPO / 'strategies' / 'service_robot' / 'bundle.json'


def test_halfspaces_shape_and_rows():
    _, C, ell, _, _ = synthetic()
    polys = pt.halfspaces(C, ell, 2.5)
    N, n = C.shape
    assert len(polys) == N
    for i, (H, b) in enumerate(polys):
        assert H.shape == (N + 1, n) and b.shape == (N + 1,)
        assert np.allclose(H[i], 0.0)                     # k = i: the zero row
        assert np.allclose(H[-1], C[i] - ell)
        assert np.allclose(H[2], C[i] - C[2])
        assert b[-1] == 2.5 and np.all(b[:-1] == 0)


@pytest.mark.parametrize('seed', range(5))
def test_candidates_in_own_polytope_at_prop1_epsilon(seed):
    _, C, ell, cand, _ = synthetic(n=4, N=6, seed=seed)
    eps = pt.proposition1_epsilon(C, ell, cand)
    polys = pt.check_epsilon(C, ell, cand, eps)
    for i, (H, b) in enumerate(polys):
        assert pt.contains(H, b, cand[i])
        assert i in pt.region_of(polys, cand[i])
        assert not pt.is_empty(H, b)


def test_too_small_epsilon_names_polytope_and_minimum():
    _, C, ell, cand, _ = synthetic(n=3, N=5, seed=3)
    eps = pt.proposition1_epsilon(C, ell, cand)
    worst = int(np.argmax(np.einsum('ij,ij->i', C - ell, cand)))
    with pytest.raises(UsageError) as exc:
        pt.check_epsilon(C, ell, cand, 0.5 * eps)
    msg = str(exc.value)
    assert f'S_{worst + 1}' in msg and f'{eps:.6g}' in msg


def test_is_empty_detects_empty_polytope():
    # a strategy that is never dominating: row 1 is row 0 + 1 everywhere
    C = np.array([[1.0, 2.0, 3.0], [2.0, 3.0, 4.0]])
    ell = C[0]
    polys = pt.halfspaces(C, ell, 10.0)
    assert not pt.is_empty(*polys[0])
    assert pt.is_empty(*polys[1])


def test_theorem1_bounds_on_random_points_in_union():
    R, C, ell, cand, _ = synthetic(n=3, K=15, N=5, seed=7)
    eps = 1.2 * pt.proposition1_epsilon(C, ell, cand)
    polys = pt.check_epsilon(C, ell, cand, eps)
    rng = np.random.default_rng(1)
    checked = 0
    for p in rng.dirichlet(np.ones(3), size=3000):
        regions = pt.region_of(polys, p)
        if not regions:
            continue
        exact = optimum(R, p)
        for i in regions:
            lo, up = pt.bounds(C, i, p, eps)
            assert lo - 1e-9 <= exact <= up + 1e-9
        checked += 1
    assert checked >= 200


def test_dominating_ties_and_allowed():
    C = np.array([[1.0, 1.0], [1.0, 1.0], [0.0, 3.0]])
    assert pt.dominating(C, [0.5, 0.5]) == 0
    assert pt.dominating(C, [1.0, 0.0]) == 2
    assert pt.dominating(C, [1.0, 0.0], allowed=[0, 1]) == 0
    assert pt.dominating(C, [0.5, 0.5], allowed=np.array([False, True, True])) == 1


def test_chooser_matches_loop_and_paper_fallback():
    _, C, ell, cand, _ = synthetic(n=6, K=30, N=20, seed=4)
    eps = pt.proposition1_epsilon(C, ell, cand)
    polys = pt.halfspaces(C, ell, eps)
    stacked, structured = pt.Chooser(polys), pt.Chooser.from_costs(C, ell, eps)
    rng = np.random.default_rng(5)
    inside = outside = 0
    for p in np.vstack([cand, rng.dirichlet(np.ones(6), size=500)]):
        regions = pt.region_of(polys, p)
        expect = regions[0] if regions else None
        assert stacked.first(p) == expect == structured.first(p)
        assert stacked.choose(p) == (expect if regions else C.shape[0] - 1)
        assert np.array_equal(stacked.members(p), structured.members(p))
        inside += bool(regions)
        outside += not regions
    assert inside and outside
    allowed = np.ones(C.shape[0], dtype=bool)
    allowed[0] = False
    assert stacked.first(cand[0], allowed) != 0


def test_bundle_polytopes_match_recomputation():
    data = load(BUNDLE)
    C, ell = np.asarray(data['costs'], float), np.asarray(data['vertex_optimum'], float)
    eps, cand = float(data['epsilon']), np.asarray(data['candidates'], float)
    for (H, b), poly in zip(pt.halfspaces(C, ell, eps), data['polytopes'], strict=True):
        assert np.allclose(H, np.asarray(poly['H'], float), atol=1e-9)
        assert np.allclose(b, np.asarray(poly['b'], float), atol=1e-9)
    for i, (H, b) in enumerate(pt.halfspaces(C, ell, eps)):
        assert pt.contains(H, b, cand[i], tol=1e-6)


# -- the commands, on a synthetic bundle and a synthetic domain ------------------------
def test_table_command_json(synthetic_cli, capsys):
    path, R, C, ell, cand, eps = synthetic_cli
    extra = ','.join(f'{x:.17g}' for x in cand[1])
    assert main(['table', '--bundle', path, '--p', extra, '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out['rows']) == 4
    for r in out['rows']:
        p = np.array(r['p'])
        assert np.isclose(r['optimum'], optimum(R, p))
        assert r['paper_lower'] - 1e-9 <= r['triangulation_lower'] <= r['optimum'] + 1e-9
        if r['in_union']:
            assert r['lower'] <= r['optimum'] <= r['upper']
            assert r['strategy'] - 1 == min(pt.region_of(pt.halfspaces(C, ell, eps), p))
        else:
            assert r['lower'] is None and r['dominating'] - 1 == pt.dominating(C, p)
    assert out['rows'][-1]['in_union']                   # the candidate itself


def test_table_command_text_and_bad_p(synthetic_cli, capsys):
    path = synthetic_cli[0]
    assert main(['table', '--bundle', path]) == 0
    text = capsys.readouterr().out
    assert 'L. bound' in text and '[0.6, 0.3, 0.1]' in text
    for bad in ('0.5,0.5', '0.5,0.6,-0.1', 'nan,0.5,0.5', 'x,y,z'):
        assert main(['table', '--bundle', path, '--p', bad]) == 2
        assert '--p' in capsys.readouterr().err


def test_partition_command_writes_png(synthetic_cli, tmp_path, capsys):
    out = tmp_path / 'partition.png'
    assert main(['partition', '--bundle', synthetic_cli[0], '--out', str(out)]) == 0
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert 'wrote' in capsys.readouterr().out


def test_polygon_vertices_satisfy_constraints():
    _, C, ell, cand, _ = synthetic(n=3, N=4, seed=1)
    eps = pt.proposition1_epsilon(C, ell, cand)
    for H, b in pt.halfspaces(C, ell, eps):
        V = polygon(H, b)
        assert len(V) >= 3
        assert np.all(V >= -1e-9) and np.allclose(V.sum(axis=1), 1.0)
        assert all(pt.contains(H, b, v, tol=1e-7) for v in V)
    assert len(polygon(np.array([[1.0, 0, 0]]), np.array([-1.0]))) == 0      # empty
    seg = polygon(np.array([[1.0, 0, 0]]), np.array([0.0]))                  # edge q1 = 0
    assert len(seg) == 2 and np.allclose(seg[:, 0], 0.0)


def test_table_without_domain_module_is_usage_error(synthetic_cli, monkeypatch, capsys):
    """Without its domain a bundle's claims cannot be re-derived: refused, --no-exact too
    (its bounds would be the file's word)."""

    def missing(name, config=None):
        raise ModuleNotFoundError('no module', name='rsr_ros.domains.synthetic')
    monkeypatch.setattr(domains, 'get', missing)
    assert main(['table', '--bundle', synthetic_cli[0]]) == 2
    assert 'cannot be re-derived' in capsys.readouterr().err
    assert main(['table', '--bundle', synthetic_cli[0], '--no-exact']) == 2
