"""``rsr campaign``: the mission runtime against injected faults (docs/campaign.md).

Runs the in-process loop on the kinematic point robot with one fault class per table row
and prints, per class: rounds, finds, empty-battery events (must be 0), the breaches the
truth says were injected and how many of them the monitor detected, re-anchors, alarms,
recoveries, restores and the mean time to find.  Exit 1 if any battery emptied, any round
stalled or any injected breach went undetected.
"""
from __future__ import annotations

import json
import os
import time

from rsr_ros.apps.commands import check_output
from rsr_ros.errors import UsageError

#: Characters the table needs (printed at least this wide, also into a narrow pipe).
TABLE_WIDTH = 150
#: Where ``--record`` merges the result (key ``campaign``), as ``rsr bench`` does.
RESULTS = os.path.join('bench', 'results.json')


def register(sub) -> None:
    from rsr_ros.apps.loop.faults import CLASSES
    p = sub.add_parser('campaign', help='fault campaign: the runtime under injected faults',
                       description=__doc__.splitlines()[0])
    p.add_argument('--rounds', type=int, default=1200,
                   help='rounds in total, split evenly over the fault classes (default 1200)')
    p.add_argument('--faults', default='all',
                   help=f'comma-separated fault classes or all ({", ".join(CLASSES)})')
    p.add_argument('--seed', type=int, default=1)
    p.add_argument('--jobs', type=int, default=None,
                   help='worker processes (default: one per CPU)')
    p.add_argument('--json', dest='json_out', help='write the table as JSON to this file')
    p.add_argument('--record', action='store_true',
                   help=f'merge the result into {RESULTS} (key campaign)')
    p.set_defaults(func=run)


def run(args) -> int:
    from rsr_ros.apps.console import console
    from rsr_ros.apps.loop import fault_episodes, faults
    names = faults.parse(args.faults)
    if args.rounds < 1:
        raise UsageError(f'--rounds must be >= 1, got {args.rounds}')
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f'--jobs must be >= 1, got {args.jobs}')
    if args.json_out:
        check_output(args.json_out, '--json')
    console.print(f'campaign: {args.rounds} rounds over {len(names)} fault classes, seed '
                  f'{args.seed}')
    last = [0.0]

    def progress(done, total):
        now = time.perf_counter()
        if done == total or now - last[0] > 5.0:
            last[0] = now
            console.print(f'  episode {done}/{total}')

    res = fault_episodes.run(names, args.rounds, args.seed, args.jobs, progress=progress)
    rows = res['rows']
    from rich.console import Console
    Console(width=max(console.width, TABLE_WIDTH), highlight=False).print(table(rows))
    ok = all(r.empty_battery == 0 and r.stalls == 0 and r.undetected == 0
             for r in rows.values())
    console.print(f'{sum(r.rounds for r in rows.values())} rounds in '
                  f'{res["wall_seconds"]:.0f} s wall ({res["jobs"]} processes, '
                  f'{res["episodes"]} episodes): ' +
                  ('[green]0 empty-battery events, every injected breach detected[/]' if ok
                   else '[red]FAILED: empty battery, a stall or an undetected breach[/]'))
    out = summary(res)
    if args.json_out:
        with open(args.json_out, 'w', encoding='utf-8') as f:
            json.dump(out, f, indent=2)
            f.write('\n')
    if args.record:
        record(out)
        console.print(f'recorded in {RESULTS} (campaign)')
    return 0 if ok else 1


def summary(res: dict) -> dict:
    """The campaign's JSON: per-class rows plus how it ran."""
    from rsr_ros.apps.loop import faults
    return {'rounds': sum(r.rounds for r in res['rows'].values()), 'seed': res['seed'],
            'domain': res['domain'], 'jobs': res['jobs'], 'episodes': res['episodes'],
            'wall_seconds': round(res['wall_seconds'], 1), 'date': time.strftime('%Y-%m-%d'),
            'classes': {k: {**r.summary(), 'what': faults.CLASSES[k].what}
                        for k, r in res['rows'].items()}}


def record(out: dict) -> None:
    data = {}
    if os.path.exists(RESULTS):
        with open(RESULTS, encoding='utf-8') as f:
            data = json.load(f)
    data['campaign'] = out
    os.makedirs(os.path.dirname(os.path.abspath(RESULTS)), exist_ok=True)
    with open(RESULTS, 'w', encoding='utf-8') as f:
        json.dump(data, f, indent=2, sort_keys=True)
        f.write('\n')


def table(rows):
    """The rich table of a campaign's rows."""
    from rich.table import Table
    t = Table(title='fault campaign (truth from the simulator; detected by the monitor)')
    for name in ('fault', 'rounds', 'finds', 'empty', 'faults', 'breaches', 'flagged',
                 're-anchors', 'alarms', 'recovered', 'restores', 'rejected', 'min %',
                 'find s'):
        t.add_column(name, justify='left' if name == 'fault' else 'right', no_wrap=True)
    for name, r in rows.items():
        inj = sum(r.injected_breaches.values())
        det = sum(r.detected_breaches.values())
        t.add_row(name, str(r.rounds), str(r.finds), str(r.empty_battery), str(r.injected),
                  f'{det}/{inj}', str(r.breaches), str(r.reanchors), str(r.alarms),
                  str(r.recoveries), str(r.restores),
                  str(r.rejected_readings + r.rejected_beliefs), f'{r.min_battery:.1f}',
                  f'{r.mean_time_to_find:.1f}')
    t.caption = ('breaches: injected (truth) → detected by the monitor, as detected/injected; '
                 'flagged: every breach it flagged; min %: lowest true battery')
    return t
