"""``rsr partition``: draw the simplex partition (paper Fig. 3) from the bundle's C, ℓ, ε."""
from __future__ import annotations

from rsr_ros.apps.commands import add_domain_args, check_output
from rsr_ros.apps.commands.table import load_linear_bundle
from rsr_ros.apps.console import console
from rsr_ros.apps.plots.partition import plot_partition
from rsr_ros.errors import UsageError


def register(sub) -> None:
    p = sub.add_parser('partition', help='plot S_i and the dominance regions on the simplex',
                       description=__doc__.splitlines()[0])
    add_domain_args(p, bundle=True)
    p.add_argument('--out', default='partition.png', help='output image (default: %(default)s)')
    p.add_argument('--epsilon', type=float, help="draw for this ε instead of the bundle's")
    p.set_defaults(func=run)


def run(args) -> int:
    check_output(args.out)
    b = load_linear_bundle(args)
    if len(b['labels']) != 3:
        raise UsageError(f'partition picture needs 3 components of p, domain '
                         f'{b["domain"]!r} has {len(b["labels"])}')
    eps = float(b['epsilon']) if args.epsilon is None else args.epsilon
    if not eps >= 0:
        raise UsageError(f'--epsilon {args.epsilon} must be a non-negative number')
    drawn = plot_partition(b.C, b.ell, b.P, eps, args.out, labels=b['labels'],
                           title=f'{b["domain"]}: S_i (dark), dominance T_i (light), '
                                 f'ε = {eps:.3g}')
    empty = [f'S_{i + 1}' for i, s in enumerate(drawn['S']) if not s]
    console.print(f'wrote {args.out} ({len(drawn["S"])} strategies, ε = {eps:.3g}'
                  + (f'; empty: {", ".join(empty)}' if empty else '') + ')')
    return 0
