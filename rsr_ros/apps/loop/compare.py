"""``rsr demo``'s closed loop: the ROS multi-process run (or the in-process engine), its
report from the MCAP, and the three-way comparison (switching / fixed / re-synthesis).

Modules: ``rsr_ros.apps.loop.engine`` (in-process, deterministic), ``rsr_ros.apps.loop.launcher``
(processes), ``rsr_ros.apps.loop.record`` (in-process run → MCAP), ``rsr_ros.apps.plots.report``.
"""
from __future__ import annotations

import json
import os
import time

from rsr_ros import domains
from rsr_ros.apps import executor, progress
from rsr_ros.apps.console import console
from rsr_ros.apps.loop import engine as eng
from rsr_ros.apps.loop import launcher
from rsr_ros.apps.loop.record import write_run
from rsr_ros.apps.plots import report

#: Labels of the comparison table.
POLICY_NAMES = {'switching': '(a) switching θ/τ', 'fixed': '(b) fixed uninformed (GR(1))',
                'resynth': '(c) exact re-synthesis per round'}


def run_id(seed: int) -> str:
    return time.strftime('%Y%m%d-%H%M%S') + f'-s{seed}'


def run_loop(folder: str, rounds: int, seed: int, in_process: bool = False,
             rtf: float | None = None, sim: dict | None = None) -> dict:
    """Run the loop into ``folder/run.mcap``; returns what the launcher / engine says.
    ``sim``: extra sim_node parameters (injected navigation failures, ROS loop only)."""
    if in_process:
        with progress.Progress('closed loop', rounds) as bar:
            result = eng.Engine('switching', seed, rounds,
                                domain=domains.get(eng.DEMO_DOMAIN)).run(progress=bar)
        os.makedirs(folder, exist_ok=True)
        mcap = write_run(result, os.path.join(folder, 'run.mcap'))
        return {'mcap': mcap, 'wall_time': result.wall_time, 'mode': 'in-process'}
    game = launcher.game_params(domains.get(eng.DEMO_DOMAIN), library=True)
    game['sim_node'] = {**game['sim_node'], **(sim or {})}
    with progress.Progress('closed loop', rounds) as bar:
        info = launcher.run(folder, rounds, seed, rtf, progress=bar,   # rtf None: lock-step
                            game=game)
    info['mode'] = 'ros'
    return info


def _one(args):
    policy, seed, rounds = args
    r = eng.Engine(policy, seed, rounds, domain=domains.get(eng.DEMO_DOMAIN)).run(
        progress=progress.report(policy))
    return policy, r.summary()


def compare(seed: int, rounds: int, workers: int | None = None) -> dict:
    """The three policies on the same seed (same human placements), in parallel processes."""
    workers = workers or min(len(eng.POLICIES), os.cpu_count() or 1)
    jobs = [(p, seed, rounds) for p in eng.POLICIES]
    with progress.Progress('comparison', rounds * len(jobs)) as bar:
        out = dict(executor.run(_one, jobs, jobs=workers, progress=bar).results)
    # a policy that stops early (a stall or a violation ends its run) met fewer rounds:
    # the placements must agree on the rounds every policy played (the table says how many)
    common = min(len(s['humans'][:rounds]) for s in out.values())
    humans = {tuple(s['humans'][:common]) for s in out.values()}
    if len(humans) != 1:
        raise RuntimeError(f'policies met different human placements: {humans}')
    return out


def comparison_table(results: dict) -> str:
    lines = [f'{"policy":36s} {"rounds":>6s} {"mean time to find (s)":>22s} '
             f'{"switches":>8s} {"violations":>10s}']
    for policy in eng.POLICIES:
        s = results[policy]
        lines.append(f'{POLICY_NAMES[policy]:36s} {s["rounds"]:6d} '
                     f'{s["mean_time_to_find"]:22.2f} {s["switches"]:8d} '
                     f'{s["violations"]["total"]:10d}')
    return '\n'.join(lines)


def nav_faults(args) -> dict:
    """sim_node's injected navigation failures from ``--fail-abort/--fail-detour/--fail-stall``
    (per goal probabilities; the ROS loop's planner navigator only)."""
    from rsr_ros.errors import UsageError
    out = {}
    for key in ('fail_abort', 'fail_detour', 'fail_stall'):
        p = getattr(args, key, None)
        if p is None:
            continue
        if not 0.0 <= p <= 1.0:
            raise UsageError(f'--{key.replace("_", "-")} must be a probability in [0, 1], '
                             f'got {p}')
        out[key] = float(p)
    if out and args.in_process:
        raise UsageError('--fail-abort/--fail-detour/--fail-stall need the ROS loop (its '
                         "sim_node's planner navigator injects them), not --in-process")
    return out


def run_demo(args) -> int:
    """The demo: loop + report, and the comparison; exit 1 on a divergence or violation."""
    code = 0
    folder = os.path.join(args.runs_dir, getattr(args, 'run_id', None) or run_id(args.seed))
    extra = {'seed': args.seed}
    if args.only != 'compare':
        mode = 'in-process engine' if args.in_process else 'ROS processes'
        console.print(f'[bold]closed loop[/] ({mode}): {args.rounds} rounds, seed '
                      f'{args.seed} → {folder}')
        faults = nav_faults(args)
        if faults:
            console.print('injected navigation failures (sim_node, planner mode): ' +
                          ', '.join(f'{k} {v:g}' for k, v in faults.items()))
        info = run_loop(folder, args.rounds, args.seed, args.in_process, args.rtf, faults)
        extra['nav_faults'] = faults
        console.print(f'loop finished in {info["wall_time"]:.1f} s wall; replaying the log')
        # the plain `rsr replay LOG`: the runtime its start record names (replay.runtime_for)
        summary = report.analyse(info['mcap'])
        extra['loop'] = {k: v for k, v in info.items() if k != 'mcap'}
        if args.only != 'loop':
            cmp = compare(args.seed, args.rounds)
            extra['comparison'] = cmp
        js, png = report.write(summary, folder, extra)
        print(report.table(summary))
        console.print(f'wrote {info["mcap"]}, {js}, {png}')
        if not summary['replay']['ok']:
            console.print(f'replay diverged: {summary["replay"]["divergence"]}')
            code = 1
        if summary['violations']['total']:
            console.print(f'mission violations: {summary["violations"]["details"]}')
            code = 1
    else:
        extra['comparison'] = compare(args.seed, args.rounds)
        os.makedirs(folder, exist_ok=True)
        with open(os.path.join(folder, 'comparison.json'), 'w', encoding='utf-8') as f:
            json.dump(extra, f, indent=1)
    if 'comparison' in extra:
        console.print(f'[bold]comparison[/] (in-process, seed {args.seed}, same human '
                      'placements):')
        print(comparison_table(extra['comparison']))
        if any(s['violations']['total'] for s in extra['comparison'].values()):
            code = 1
    return code
