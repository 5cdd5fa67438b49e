"""``rsr cover``: is P ⊆ ∪S_i (one LP), ε_min, and optional candidate expansion (§IV-C)."""
from __future__ import annotations

import json

import numpy as np

from rsr_ros.apps.commands import add_domain_args
from rsr_ros.apps.commands.table import domain_oracle, load_linear_bundle
from rsr_ros.apps.console import console, fmt_vec
from rsr_ros.core import cover
from rsr_ros.errors import UsageError


def register(sub) -> None:
    p = sub.add_parser('cover', help='coverage certificate, ε_min, candidate expansion',
                       description=__doc__.splitlines()[0])
    add_domain_args(p, bundle=True)
    p.add_argument('--epsilon', type=float, help="ε to test (default: the bundle's)")
    p.add_argument('--expand', action='store_true',
                   help='add candidates at the worst uncovered point until covered')
    p.add_argument('--max-rounds', type=int, default=cover.MAX_ROUNDS)
    p.add_argument('--no-exact', action='store_true',
                   help='no re-synthesis: skip ε_min and --expand')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=run)


def run(args) -> int:
    b = load_linear_bundle(args)
    eps = float(b['epsilon']) if args.epsilon is None else args.epsilon
    if not np.isfinite(eps) or eps < 0:
        raise UsageError(f'--epsilon {args.epsilon} must be a non-negative number')
    if args.expand and args.no_exact:
        raise UsageError('--expand needs re-synthesis; drop --no-exact')
    C, ell = b.C, b.ell
    gap, worst = cover.coverage_gap(C, ell)
    out = {'domain': b['domain'], 'epsilon': eps, 'gap': gap, 'worst_p': worst.tolist(),
           'covered': bool(gap <= eps + cover.COVER_TOL), 'num_candidates': len(C)}
    if not args.no_exact:
        oracle = domain_oracle(args)[1]
        eps_min, p_star, _ = cover.epsilon_min(ell, oracle, C, args.max_rounds)
        out.update(epsilon_min=eps_min, epsilon_min_p=p_star.tolist())
        if args.expand:
            out['expansion'] = cover.expand(C, ell, b.P, eps, oracle, args.max_rounds).to_dict()
    if args.json:
        print(json.dumps(out))
        return 0
    console.print(f'coverage gap max_p min_i (C[i] − ℓ)·p = {gap:.4g} at p = {fmt_vec(worst, 3)}')
    console.print(f'ε = {eps:.4g}: P ⊆ ∪S_i? {"yes" if out["covered"] else "no"}')
    if 'epsilon_min' in out:
        console.print(f'ε_min = max_p (C*(p) − ℓ·p) = {out["epsilon_min"]:.4g} at p = '
                      f'{fmt_vec(out["epsilon_min_p"], 3)} (no candidate set covers P with '
                      f'a smaller ε)')
    if 'expansion' in out:
        e = out['expansion']
        console.print(f'expansion: {len(e["added"])} candidates added in {e["rounds"]} rounds, '
                      f'stopped: {e["reason"]}, final gap {e["gap"]:.4g}')
        for q in e['added']:
            console.print(f'  added p = {fmt_vec(q, 3)}')
        if e['reason'] == 'no new strategy':
            console.print(f'  uncovered p = {fmt_vec(e["worst_p"], 3)}: no strategy does '
                          f'better there, so ε < ε_min')
    return 0
