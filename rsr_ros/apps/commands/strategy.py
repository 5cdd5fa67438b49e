"""``rsr strategy SPEC --out FILE``: synthesize, check and export an explicit strategy.

The goal-counter strategy of the symbolic backend is checked by the independent symbolic
check (``rsr_ros.core.symbolic.check``) and written as JSON (format in docs/gr1_symbolic.md)
for specs whose strategy has at most --max-nodes nodes.  Unrealizable: exit 1 with the
environment's winning initial input; bad spec or too large: exit 2.
"""
from __future__ import annotations

import json

from rsr_ros.apps.commands.realizable import add_spec_args, engine, load_spec


def register(sub) -> None:
    max_nodes = engine().MAX_STRATEGY_NODES
    p = sub.add_parser('strategy', help='export a checked explicit strategy of a slugs spec',
                       description=__doc__.splitlines()[0])
    add_spec_args(p)
    p.add_argument('--out', required=True, help='strategy JSON to write')
    p.add_argument('--max-nodes', type=int, default=max_nodes,
                   help=f'refuse strategies with more nodes (default {max_nodes})')
    p.set_defaults(func=run)


def run(args) -> int:
    gr1 = engine()
    from rsr_ros.core.symbolic.check import check_strategy  # after engine(): dd is loaded
    spec = load_spec(args)
    strategy = gr1.synthesize(spec)
    report = check_strategy(strategy)
    data = gr1.export_strategy(strategy, max_nodes=args.max_nodes)
    data['check'] = {'symbolic_check': 'passed', 'reachable_per_goal': list(report.reachable)}
    with open(args.out, 'w', encoding='utf-8') as f:
        json.dump(data, f, indent=1)
        f.write('\n')
    print(f'wrote {args.out}: {len(data["nodes"])} nodes, {strategy.n} goals '
          f'({spec.num_bits} variables, solved in {strategy.solution.seconds:.3f} s, checked)')
    return 0
