"""``rsr table``: paper Table I — strategy τ picks, Theorem 1 bounds and C*(p) by re-synthesis.

Also shows the concave-envelope lower bound (corners + candidates, and with exact C* at the
edge midpoints; docs/polytopes.md), which is informative even where p lies in no S_i.
A bound that the exact C*(p) violates is a failed check (exit 1), not a table entry.
"""
from __future__ import annotations

import json

import numpy as np

from rsr_ros import domains
from rsr_ros.apps.commands import add_domain_args
from rsr_ros.apps.console import console, fmt_vec
from rsr_ros.bundle import format as bundle_mod
from rsr_ros.core.cover import ConcaveEnvelopeBound, TriangulationBound
from rsr_ros.core.polytopes import bounds, Chooser, dominating
from rsr_ros.core.simplex import parse_distribution
from rsr_ros.domains.protocol import config_digest
from rsr_ros.errors import BundleError, UsageError, VerificationError

#: The query points of the paper's Table I (service robot, p over R1, R4, R8).
PAPER_POINTS = ([0.1, 0.8, 0.1], [0.0, 0.1, 0.9], [0.6, 0.3, 0.1])
#: How far a Theorem-1 bound may be off the exact C*(p) before it counts as violated.
BOUND_CHECK_TOL = 1e-6


def load_linear_bundle(args):
    """The bundle for ``args``, checked to carry polytopes (Assumption 2 holds), to be of
    ``--domain`` and current (its game's fingerprint and config), and then believed only
    after every claim is re-derived (``check_bundle``: costs, ℓ, ε, S_i, W_i, optimality),
    also with ``--no-exact``: the bounds are printed from those numbers."""
    # heavy (the checker, the recovery game): imported when a command runs, not for --help
    from rsr_ros.domains.integrity import check_bundle
    path = args.bundle or bundle_mod.default_path(args.domain)
    b = bundle_mod.load(path)
    if not b.get('assumption2', True) or 'polytopes' not in b:
        raise UsageError(f'bundle for domain {b["domain"]!r} has no polytopes '
                         f'(Assumption 2 does not hold): no Theorem-1 bounds')
    try:
        dom = domains.get(args.domain, getattr(args, 'config', None))
    except ModuleNotFoundError as exc:
        raise UsageError(f'{path}: domain {args.domain!r} is not available ({exc.name}), so '
                         f"the bundle's claims cannot be re-derived") from None
    if b['domain'] != dom.name:
        raise UsageError(f'{path}: a bundle of domain {b["domain"]!r}, not of {dom.name!r} '
                         f'(give --domain {b["domain"]})')
    if b['game'].get('fingerprint') != dom.fingerprint():
        raise UsageError(f'{path}: stale bundle: its game fingerprint differs from the '
                         f'game of the {args.domain} config (run `rsr synth`)')
    if b.get('config_sha256', '') != config_digest(dom):
        raise UsageError(f'{path}: stale bundle: the {args.domain} config changed since '
                         f'it was synthesized (run `rsr synth`)')
    try:
        check_bundle(dom, b)
    except BundleError as exc:
        raise BundleError(f'{path}: {exc}') from None
    return b


def domain_oracle(args):
    """(C*(p), optimal cost vector at p) functions by exact re-synthesis in the domain.

    Only for a bundle with polytopes (``load_linear_bundle``, which built the domain), i.e.
    a domain whose cost satisfies Assumption 2 (:class:`rsr_ros.domains.protocol.LinearDomain`).
    """
    dom = domains.get(args.domain, getattr(args, 'config', None))
    return dom.optimum, (lambda p: np.asarray(dom.optimal_costs(np.asarray(p, float)), float))


def register(sub) -> None:
    p = sub.add_parser('table', help='Table I: bounds and C*(p) at query points',
                       description=__doc__.splitlines()[0])
    add_domain_args(p, bundle=True)
    p.add_argument('--p', action='append', default=[], metavar='Q1,Q2,...',
                   help='extra query point (repeatable), e.g. 0.2,0.5,0.3')
    p.add_argument('--no-exact', action='store_true', help='skip re-synthesis of C*(p)')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=run)


def with_midpoints(env: ConcaveEnvelopeBound, optimum) -> ConcaveEnvelopeBound:
    """Add the simplex's edge midpoints, with exact C* there, to the envelope bound."""
    n = env.n
    mids = [(np.eye(n)[a] + np.eye(n)[c]) / 2 for a in range(n) for c in range(a + 1, n)]
    return env.with_points(mids, [optimum(m) for m in mids])


def rows(b, points, optimum=None) -> list[dict]:
    """One dict per query point: τ's strategy, bounds (None outside ∪S_i), C*(p)."""
    C, ell, eps, P = b.C, b.ell, float(b['epsilon']), b.P
    chooser = Chooser(b.polytope_arrays())
    tri = TriangulationBound.from_candidates(C, ell, P)
    env = ConcaveEnvelopeBound.from_candidates(C, ell, P)
    fine = with_midpoints(env, optimum) if optimum is not None else None
    out = []
    for p in points:
        i = chooser.first(p)
        r = {'p': [float(x) for x in p], 'in_union': i is not None,
             'triangulation_lower': tri.lower(p), 'envelope_lower': env.lower(p),
             'paper_lower': float(ell @ p)}
        if fine is not None:
            r['envelope_midpoints_lower'] = fine.lower(p)
        if i is None:
            d = dominating(C, p)
            r.update(strategy=None, lower=None, upper=None, dominating=d + 1,
                     dominating_cost=float(C[d] @ p))
        else:
            lo, up = bounds(C, i, p, eps)
            r.update(strategy=i + 1, lower=lo, upper=up)
        if optimum is not None:
            r['optimum'] = exact = float(optimum(p))
            lo = r['lower'] if r['lower'] is not None else -np.inf
            up = r['upper'] if r['upper'] is not None else r['dominating_cost']
            tri_lo = max(r['triangulation_lower'], r['envelope_lower'],
                         r.get('envelope_midpoints_lower', -np.inf))
            if not (max(lo, tri_lo) - BOUND_CHECK_TOL <= exact
                    <= up + BOUND_CHECK_TOL):
                raise VerificationError(f'bounds violated at p={r["p"]}: C*(p)={exact:.6g} '
                                        f'not in [{max(lo, tri_lo):.6g}, '
                                        f'{up:.6g}]')
        out.append(r)
    return out


def run(args) -> int:
    b = load_linear_bundle(args)
    n = len(b['labels'])
    points = [np.array(q, float) for q in PAPER_POINTS] if n == 3 else []
    points += [parse_distribution(text, n) for text in args.p]
    if not points:
        raise UsageError(f'no query points: give --p with {n} entries')
    optimum = None if args.no_exact else domain_oracle(args)[0]
    table = rows(b, points, optimum)
    if args.json:
        print(json.dumps({'domain': b['domain'], 'labels': b['labels'],
                          'epsilon': float(b['epsilon']), 'rows': table}))
        return 0
    from rich.table import Table
    t = Table(title=f'Theorem 1 bounds, ε = {float(b["epsilon"]):.3g}, p over {b["labels"]}')
    for col in ('p', 'strategy', 'L. bound', 'U. bound', 'C*(p)', 'ℓ·p', 'envelope L.',
                '+ midpoints'):
        t.add_column(col, justify='right')
    for r in table:
        exact = f'{r["optimum"]:.2f}' if 'optimum' in r else 'n/a'
        if r['strategy'] is None:
            cells = ('—', '—', '—')
        else:
            cells = (f'ρ_{r["strategy"]}', f'{r["lower"]:.2f}', f'{r["upper"]:.2f}')
        fine = r.get('envelope_midpoints_lower')
        t.add_row(fmt_vec(r['p'], 1), *cells, exact, f'{r["paper_lower"]:.2f}',
                  f'{r["envelope_lower"]:.2f}', 'n/a' if fine is None else f'{fine:.2f}')
    console.print(t)
    for r in table:
        if r['strategy'] is None:
            console.print(f'p = {fmt_vec(r["p"], 1)} lies in no S_i: ρ_{r["dominating"]} '
                          f'dominates with C(ρ_{r["dominating"]}, p) = '
                          f'{r["dominating_cost"]:.2f}')
    return 0
