"""``rsr uam``: the UAM experiment of paper §V-B (Fig. 4): switching, library, re-synthesis,
uninformed."""
from __future__ import annotations

import argparse
import os

from rsr_ros.errors import UsageError


def register(sub) -> None:
    p = sub.add_parser('uam', help='UAM hub experiment (Fig. 4): delays of four policies',
                       description=__doc__.splitlines()[0])
    p.add_argument('--runs', type=int, help='simulated runs (default: config, 100)')
    p.add_argument('--seed', type=int, help='random seed (default: config)')
    p.add_argument('--out', default='uam.png', help='figure path (default uam.png)')
    p.add_argument('--summary', help='summary JSON (default: uam_summary.json next to --out)')
    p.add_argument('--config', help='UAM config YAML (default: the packaged config/uam.yaml)')
    p.add_argument('--bundle',
                   help='bundle (default: strategies/uam/bundle.json; rebuilt if stale)')
    p.add_argument('--synth', action='store_true',
                   help='only (re)write the bundle, as `rsr synth --domain uam` does')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rsr_ros import domains
    from rsr_ros.apps.console import console, fmt_vec
    from rsr_ros.apps.experiments import uam as uam_experiment
    from rsr_ros.bundle import format as bundles
    if args.runs is not None and args.runs < 1:
        raise UsageError(f'--runs must be at least 1, got {args.runs}')
    domain = domains.get('uam', args.config)
    log = console.log
    if args.synth:
        path = args.bundle or bundles.default_path('uam')
        bundles.save(path, domain.build_bundle(progress=log))
        console.print(f'[green]wrote {path}[/]')
        return 0
    summary_path = args.summary or os.path.join(os.path.dirname(os.path.abspath(args.out)),
                                                'uam_summary.json')
    s = uam_experiment.run(domain, args.out, summary_path, runs=args.runs, seed=args.seed,
                           bundle_path=args.bundle, progress=log)
    console.print(f'game: {s["game"]["states"]} states, {s["game"]["inputs"]} inputs, '
                  f'{s["game"]["outputs"]} outputs; hub {s["hub"]}')
    console.print(s['note'])
    for ph, row in s['phases'].items():
        cells = ', '.join(f'{name} {row[name]["max_weighted_delay"]:.3f}'
                          for name in uam_experiment.POLICIES)
        console.print(f'{ph:7s} t∈[{row["minutes"][0]}, {row["minutes"][1]}) '
                      f'p={fmt_vec(row["p"])}: max_i q_i·delay_i  {cells}')
    v = s['violations']
    per_run = s['switching']['switches_per_run_mean']
    console.print(f'violations: safety {v["safety"]}, liveness {v["liveness"]} '
                  f'(total {v["total"]}); switches per run {per_run}')
    lib = s['library']
    console.print(f'library: {lib["strategies_added"]} strategies added over the runs '
                  f'({lib["strategies_added_per_run_mean"]} per run, at most '
                  f'{lib["library_size_max"]} held), {lib["synthesized_points"]} syntheses '
                  f'({lib["synthesis_cpu_seconds"]:.1f} s CPU delivered, the largest '
                  f'{lib["synthesis_cpu_seconds_max"]:.1f} s; worker processes '
                  f'{lib.get("worker_cpu_seconds", "?")} s CPU with the time-outs); failed or '
                  f'timed out (limit {lib["time_limit_seconds"]} s): '
                  f'{lib["synthesis_failures"] or "none"}')
    console.print(f'[green]wrote {args.out} and {summary_path}[/] in {s["wall_seconds"]:.0f} s')
    return 0
