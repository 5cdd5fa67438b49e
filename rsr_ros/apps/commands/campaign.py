"""``rsr campaign``: the mission runtime against injected faults (docs/campaign.md).

Runs the in-process loop on the kinematic point robot with one fault class per table row
and prints, per class: rounds, finds, empty-battery events (must be 0), the breaches the
truth says were injected and how many of them the monitor detected, re-anchors, alarms,
recoveries, restores, the lowest true battery beside the game's reserve, the mean time to
find, and the upper bound on the empty-battery probability per round that the count supports
(exact Clopper–Pearson, one-sided, at CONFIDENCE).  Exit 1 if any battery emptied, any
round stalled or any injected breach went undetected.  The episodes run in local
processes, or with ``--scheduler`` on a Dask cluster (the same rows for the same seed).
"""
from __future__ import annotations

import json
import math
import os
import time

from rsr_ros.apps.commands import check_output
from rsr_ros.errors import UsageError

#: Characters the table needs (printed at least this wide, also into a narrow pipe).
TABLE_WIDTH = 165
#: Where ``--record`` merges the result (key ``campaign``), as ``rsr bench`` does.
RESULTS = os.path.join('bench', 'results.json')
#: One-sided confidence of the per-class bounds on the empty-battery probability per round.
CONFIDENCE = 0.95
_SUPERSCRIPT = str.maketrans('-0123456789', '⁻⁰¹²³⁴⁵⁶⁷⁸⁹')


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
    p.add_argument('--scheduler', metavar='ADDRESS',
                   help='run the episodes on this Dask distributed scheduler (e.g. '
                        'tcp://10.0.0.5:8786; the workers need the same rsr_ros) instead of '
                        'local processes')
    p.add_argument('--json', dest='json_out', help='write the table as JSON to this file')
    p.add_argument('--record', action='store_true',
                   help=f'merge the result into {RESULTS} (key campaign)')
    p.set_defaults(func=run)


def run(args) -> int:
    from rsr_ros.apps.console import console
    from rsr_ros.apps.loop import fault_episodes, faults
    from rsr_ros.apps.progress import Progress
    names = faults.parse(args.faults)
    if args.rounds < 1:
        raise UsageError(f'--rounds must be >= 1, got {args.rounds}')
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f'--jobs must be >= 1, got {args.jobs}')
    if args.jobs is not None and args.scheduler:
        raise UsageError('--jobs is for local processes: drop it with --scheduler '
                         '(the cluster has its own workers)')
    if args.json_out:
        check_output(args.json_out, '--json')
    console.print(f'campaign: {args.rounds} rounds over {len(names)} fault classes, seed '
                  f'{args.seed}' + (f', on {args.scheduler}' if args.scheduler else ''))
    total = sum(n for _, _, n in fault_episodes.plan(names, args.rounds, args.seed))
    with Progress('campaign', total, 'rounds') as progress:
        res = fault_episodes.run(names, args.rounds, args.seed, args.jobs, progress=progress,
                                 scheduler=args.scheduler)
    rows = res['rows']
    from rich.console import Console
    Console(width=max(console.width, TABLE_WIDTH), highlight=False).print(
        table(rows, res['reserve']))
    ok = all(r.empty_battery == 0 and r.stalls == 0 and r.undetected == 0
             for r in rows.values())
    where = (f'{res["jobs"]} processes' if res['where'] == 'local' else
             f'{res["jobs"]} worker threads on {res["where"]}')
    played = sum(r.played for r in rows.values())
    empty = sum(r.empty_battery for r in rows.values())
    console.print(f'empty battery: {bound_text(empty, played)} (all classes; per class in '
                  'the table)')
    console.print(f'{sum(r.rounds for r in rows.values())} rounds in '
                  f'{res["wall_seconds"]:.0f} s wall ({where}, '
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
    rows = res['rows'].values()
    played = sum(r.played for r in rows)
    return {'rounds': sum(r.rounds for r in rows), 'seed': res['seed'],
            'domain': res['domain'], 'jobs': res['jobs'], 'where': res['where'],
            'episodes': res['episodes'], 'reserve': res['reserve'],
            'wall_seconds': round(res['wall_seconds'], 1), 'date': time.strftime('%Y-%m-%d'),
            'empty_battery_bound': bound(sum(r.empty_battery for r in rows), played),
            'classes': {k: {**r.summary(), 'what': faults.CLASSES[k].what,
                            'below_reserve': _below(r, res['reserve']),
                            'empty_battery_bound': bound(r.empty_battery, r.played)}
                        for k, r in res['rows'].items()}}


def upper_bound(k: int, n: int, confidence: float = CONFIDENCE) -> float:
    """Exact (Clopper–Pearson) one-sided upper confidence bound on the probability of an
    event seen ``k`` times in ``n`` independent trials: the p at which P(X <= k) = 1 − conf.
    For k = 0 it is 1 − (1 − conf)^(1/n), about 3/n at 95 % (the rule of three)."""
    from scipy.stats import beta      # heavy: only for the report
    if n <= 0 or k >= n:
        return 1.0
    return float(beta.ppf(confidence, k + 1, n - k))


def bound(k: int, n: int, confidence: float = CONFIDENCE) -> dict:
    """The bound a count supports, for the JSON: events, rounds, p_upper, rule of three."""
    return {'events': int(k), 'rounds': int(n), 'confidence': confidence,
            'p_upper': upper_bound(k, n, confidence),
            'rule_of_three': 3.0 / n if k == 0 and n > 0 else None}


def sci(x: float) -> str:
    """``3.0·10⁻⁴`` (two significant digits)."""
    if x <= 0 or not math.isfinite(x):
        return f'{x:g}'
    exp = math.floor(math.log10(x))
    mant = x / 10 ** exp
    if round(mant, 1) >= 10:
        mant, exp = mant / 10, exp + 1
    return f'{mant:.1f}' if exp == 0 else f'{mant:.1f}·10{str(exp).translate(_SUPERSCRIPT)}'


def bound_text(k: int, n: int, confidence: float = CONFIDENCE) -> str:
    """``0 in 10 008 rounds → p < 3.0·10⁻⁴ at 95 %``."""
    return (f'{k} in {n:,} rounds → p < {sci(upper_bound(k, n, confidence))} at '
            f'{100 * confidence:.0f} %').replace(',', ' ')


def _below(row, reserve) -> bool | None:
    return None if reserve is None else bool(row.min_battery < reserve)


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


def table(rows, reserve: float | None = None):
    """The rich table of a campaign's rows (``reserve``: the game's, beside the lowest
    true battery)."""
    from rich.table import Table
    t = Table(title='fault campaign (truth from the simulator; detected by the monitor)')
    for name in ('fault', 'rounds', 'finds', 'empty', 'faults', 'breaches', 'flagged',
                 're-anchors', 'alarms', 'recovered', 'restores', 'rejected', 'min %',
                 'find s', 'p(empty) <'):
        t.add_column(name, justify='left' if name == 'fault' else 'right', no_wrap=True)
    for name, r in rows.items():
        inj = sum(r.injected_breaches.values())
        det = sum(r.detected_breaches.values())
        t.add_row(name, str(r.rounds), str(r.finds), str(r.empty_battery), str(r.injected),
                  f'{det}/{inj}', str(r.breaches), str(r.reanchors), str(r.alarms),
                  str(r.recoveries), str(r.restores),
                  str(r.rejected_readings + r.rejected_beliefs),
                  f'[yellow]{r.min_battery:.1f}[/]' if _below(r, reserve) else
                  f'{r.min_battery:.1f}', f'{r.mean_time_to_find:.1f}',
                  sci(upper_bound(r.empty_battery, r.played)))
    res = '' if reserve is None else f" (yellow: below the game's {reserve:g} % reserve)"
    t.caption = ('breaches: injected (truth) → detected by the monitor, as detected/injected; '
                 f'flagged: every breach it flagged; min %: lowest true battery{res}; '
                 f'p(empty): upper bound on an empty battery per round, exact Clopper–Pearson '
                 f'({100 * CONFIDENCE:.0f} %, one-sided), from the empty-battery count')
    return t
