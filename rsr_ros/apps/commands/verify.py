"""``rsr verify``: model-check every bundled strategy and the θ/τ-switched closed loop.

Rebuilds the domain's game, checks that the bundle was made from it (fingerprint),
verifies each strategy from its claimed winning region W_i and the product
game × strategies × θ with p abstracted to any region (``rsr_ros.core.verify_switching``).
Then every other claim of the file is re-derived (``rsr_ros.domains.rederive``: costs,
ℓ, ε, polytopes, W_i, descriptions, optimality).  Exit 0 only if everything verifies;
otherwise VerificationError (exit 1) with the counterexample, or BundleError (exit 2)
naming the field that does not re-derive.  Also shows, as a contrast that does not affect
the exit code, the naive switcher failing on a two-goal demo game.
"""
from __future__ import annotations

import argparse
import time

from rsr_ros.apps.commands import add_domain_args
from rsr_ros.errors import BundleError, VerificationError


def register(sub) -> None:
    p = sub.add_parser('verify', help='model-check the strategies and the switched loop',
                       description=__doc__.splitlines()[0])
    add_domain_args(p, bundle=True)
    p.add_argument('--no-demo', action='store_true', help='skip the naive-switcher contrast')
    p.set_defaults(func=run)


def _mark(ok: bool) -> str:
    return '[green]verified[/]' if ok else '[red]FAILED[/]'


def show_naive_contrast() -> None:
    """Print the demo game's naive counterexample next to θ/τ's verdict."""
    from rich.markup import escape  # heavy: see run

    from rsr_ros.apps.console import console
    from rsr_ros.core.verify_switching import demo, demo_contrast, describe_lasso
    game, spec, _, _ = demo()
    naive, theta = demo_contrast()
    console.print(f'[bold]contrast[/] demo game ({game.num_states} states, goals '
                  f'{", ".join(spec.guarantee_names)}; 2 strategies: kitchen-first, office-first)')
    for loop, label in ((naive, 'naive switcher (follow the region at once)'),
                        (theta, 'θ/τ switcher')):
        console.print(f'  {label}: {loop.num_nodes} product states, {loop.num_edges} edges: '
                      f'{_mark(loop.ok)}')
        if not loop.ok:
            lasso = describe_lasso(game, spec, loop, loop.result.counterexample)
            console.print(f'    counterexample (expected): {escape(lasso)}')
            console.print(f'    {escape(loop.result.message)}')


def run(args: argparse.Namespace) -> int:
    # heavy (numpy, the games, rich): imported when the command runs, not for --help
    from rich.markup import escape

    from rsr_ros import domains
    from rsr_ros.apps.console import console
    from rsr_ros.bundle import format as bundles
    from rsr_ros.core.check import check_strategy, format_lasso, strategy_loop
    from rsr_ros.core.verify_switching import describe_lasso, switched_loop
    from rsr_ros.domains.integrity import check_bundle
    domain = domains.get(args.domain, args.config)
    path = args.bundle or bundles.default_path(args.domain)
    b = bundles.load(path)
    game, spec = domain.game, domain.spec
    want, have = domain.fingerprint(), b['game'].get('fingerprint')
    if have != want:
        raise BundleError(f'{path}: game.fingerprint {str(have)[:12]} does not match the '
                          f'{args.domain} game {want[:12]} (stale bundle: run `rsr synth`)')
    console.print(f'[bold]verify[/] {escape(path)}: game {game.num_states} states, '
                  f'{game.num_inputs} inputs, {game.num_outputs} outputs; '
                  f'φ with m={spec.m} assumption(s), '
                  f'n={spec.n} guarantee(s)')
    strategies = [b.strategy(i) for i in range(len(b['strategies']))]
    winning = [b.winning(i) for i in range(len(strategies))]
    failures = []
    for i, (s, w) in enumerate(zip(strategies, winning)):
        t = time.perf_counter()
        res = check_strategy(game, spec, s, w)
        console.print(f'  strategy ρ{i + 1} ({s.num_memory} memory value(s)) from its claimed '
                      f'W_{i + 1} ({int(w.sum())} states): {_mark(res.ok)} — '
                      f'{escape(res.message)} [{time.perf_counter() - t:.2f} s]')
        if not res.ok:
            node_state = strategy_loop(game, spec, s)[0]
            failures.append(f'strategy ρ{i + 1}: {res.message}; play: '
                            f'{format_lasso(game, node_state, res.counterexample)}')
    t = time.perf_counter()
    loop = switched_loop(game, spec, strategies, winning)
    console.print(f'  switched loop (game × {len(strategies)} strategies × θ, p abstracted to '
                  f'any of {len(strategies)} regions or none): {loop.num_nodes} product states, '
                  f'{loop.num_edges} edges, {spec.n} goal(s), {int(loop.init.sum())} initial: '
                  f'{_mark(loop.ok)} [{time.perf_counter() - t:.2f} s]')
    if not loop.ok:
        failures.append(f'switched loop: {loop.result.message}; play: '
                        f'{describe_lasso(game, spec, loop, loop.result.counterexample)}')
    if not args.no_demo:
        show_naive_contrast()
    if failures:
        raise VerificationError(' | '.join(failures))
    t = time.perf_counter()
    try:                        # what the file claims beyond φ: costs, ℓ, ε, S_i, W_i, ...
        check_bundle(domain, b)
    except BundleError as exc:
        raise BundleError(f'{path}: {exc}') from None
    linear = ', ℓ, ε, polytopes, optimality' if b.get('assumption2', True) else ''
    console.print(f'  claims (costs, W_i, descriptions{linear}) re-derived from the strategies '
                  f'and the game: {_mark(True)} [{time.perf_counter() - t:.2f} s]')
    console.print(f'[green]all {len(strategies)} strategies and the switched loop satisfy φ[/]')
    return 0
