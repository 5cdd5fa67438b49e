"""``rsr synth``: write ``strategies/<domain>/bundle.json`` and print its summary.

``--from-log run.mcap`` merges the strategies a run's library learned into the bundle
instead (each re-checked: checker, cost rows; C, ε, polytopes recomputed), so that the next
run starts with them.
"""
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
    p.add_argument('--from-log', metavar='MCAP',
                   help="merge the strategies a run's library learned into the bundle "
                        '(--bundle, default strategies/<domain>/bundle.json) instead')
    p.add_argument('--bundle', help='with --from-log: the bundle to merge into')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # heavy (numpy, the games, rich): imported when the command runs, not for --help
    from rsr_ros import domains
    from rsr_ros.apps.console import console, print_bundle_summary
    from rsr_ros.bundle import format as bundles
    from rsr_ros.domains.synthesis import is_stale
    domain = domains.get(args.domain, args.config)
    path = check_output(args.out or bundles.default_path(args.domain), create_parents=True)
    if args.from_log:
        return merge_log(args, domain, path)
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


def merge_log(args: argparse.Namespace, domain, path: str) -> int:
    """``--from-log``: the log's learned strategies, re-checked, merged into the bundle."""
    from rsr_ros.apps.console import console, print_bundle_summary
    from rsr_ros.bundle import format as bundles
    from rsr_ros.domains.integrity import check_bundle
    from rsr_ros.domains.synthesis import merge_learned
    from rsr_ros.errors import UsageError
    from rsr_ros.logs import replay_library
    from rsr_ros.logs.runlog import read_run
    if args.if_stale:
        raise UsageError('--from-log and --if-stale exclude each other')
    bundle = bundles.load(args.bundle or bundles.default_path(args.domain))
    check_bundle(domain, bundle)
    run, _ = read_run(args.from_log)
    learned = replay_library.learned(domain, run)
    if not learned:
        raise UsageError(f'{args.from_log}: no strategy adopted by a runtime library')
    data = merge_learned(domain, bundle, [(o.p, o.strategy) for o in learned], args.epsilon)
    data['generated_by'] = {**data.get('generated_by', {}), 'merged_from_log': args.from_log}
    bundles.save(path, data)
    merged = bundles.load(path)
    check_bundle(domain, merged)
    console.print(f'[green]wrote {path}[/]: {len(merged["strategies"])} strategies '
                  f'({len(merged["strategies"]) - len(bundle["strategies"])} learned of '
                  f'{len(learned)} in the log), ε = {merged["epsilon"]:.6g}')
    print_bundle_summary(merged)
    return 0
