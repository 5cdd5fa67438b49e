"""``rsr synth``: write ``strategies/<domain>/bundle.json`` and print its summary."""
from __future__ import annotations

import argparse

from rsr_ros.apps.commands import add_domain_args, check_output


def register(sub) -> None:
    p = sub.add_parser('synth', help='synthesize verified strategies into a bundle',
                       description=__doc__.splitlines()[0])
    add_domain_args(p)
    p.add_argument('--out', help='bundle path (default strategies/<domain>/bundle.json)')
    p.add_argument('--epsilon', type=float,
                   help='ε of the polytopes (default: the smallest by Proposition 1)')
    p.add_argument('--if-stale', action='store_true',
                   help='only synthesize when the bundle is missing or out of date')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # heavy (numpy, the games, rich): imported when the command runs, not for --help
    from rsr_ros import domains
    from rsr_ros.apps.console import console, print_bundle_summary
    from rsr_ros.bundle import format as bundles
    from rsr_ros.domains.synthesis import is_stale
    domain = domains.get(args.domain, args.config)
    path = check_output(args.out or bundles.default_path(args.domain), create_parents=True)
    if args.if_stale:
        reason = is_stale(domain, path)
        if reason is None:
            console.print(f'[green]{path} is up to date[/]')
            print_bundle_summary(bundles.load(path))
            return 0
        console.print(f'{path}: {reason}; synthesizing')
    with console.status('synthesizing') as status:
        def progress(msg):
            status.update(msg)
            console.log(msg)
        data = domain.build_bundle(epsilon=args.epsilon, progress=progress)
    bundles.save(path, data)
    console.print(f'[green]wrote {path}[/]')
    print_bundle_summary(bundles.load(path))
    return 0
