"""``rsr optimum``: C*(p) and the optimal visiting behaviour by exact re-synthesis."""
from __future__ import annotations

import json
import time

from rsr_ros.apps.commands import add_domain_args
from rsr_ros.errors import UsageError


def register(sub) -> None:
    p = sub.add_parser('optimum', help='exact C*(p) by re-synthesis',
                       description=__doc__.splitlines()[0])
    add_domain_args(p)
    p.add_argument('--p', required=True, help='runtime information, e.g. 0.6,0.3,0.1')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=run)


def run(args) -> int:
    # heavy (numpy, the games, rich): imported when the command runs, not for --help
    import numpy as np

    from rsr_ros import domains
    from rsr_ros.apps.console import console, fmt_vec
    from rsr_ros.core.simplex import parse_distribution
    domain = domains.get(args.domain, args.config)
    if not domain.assumption2:
        raise UsageError(f'domain {domain.name!r}: C(ρ, p) is not linear in p (no Assumption 2), '
                         'so there is no exact C*(p) by re-synthesis here')
    p = parse_distribution(args.p, len(domain.labels))
    t0 = time.perf_counter()
    strategy = domain.synthesize(p)
    seconds = time.perf_counter() - t0
    costs = np.asarray(domain.costs(strategy), dtype=float)
    out = {'domain': domain.name, 'p': p.tolist(), 'labels': list(domain.labels),
           'optimum': domain.evaluate(strategy, p), 'costs': costs.tolist(),
           'behaviour': domain.describe(strategy), 'synthesis_seconds': round(seconds, 4),
           **domain.details(strategy)}
    if args.json:
        print(json.dumps(out))
        return 0
    console.print(f'C*(p) = {out["optimum"]:.3f} at p = {fmt_vec(p)} over {domain.labels}')
    console.print(f'C(ρ*, e_j) = {fmt_vec(costs)}   (re-synthesis took {seconds:.3f} s)')
    console.print(f'optimal behaviour: {out["behaviour"]}')
    return 0
