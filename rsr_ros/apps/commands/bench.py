"""``rsr bench``: run the benchmarks in ``rsr_ros/apps/benchmarks`` into ``bench/results.json``.

Each benchmark module has ``run(quick=False) -> dict``. Results are merged into the
existing file topic by topic, with the machine they ran on; ratios are computed from
measurements taken in the same run.  The sweeps (a ``run`` that takes ``scheduler``) run
their points on a Dask cluster with ``--scheduler ADDRESS`` (default: one after another
here, so that their timings do not contend).
"""
from __future__ import annotations

import importlib
import inspect
import json
import os
import pkgutil
import platform
import time

from rsr_ros.errors import UsageError

DEFAULT_OUT = os.path.join('bench', 'results.json')


def topics() -> list[str]:
    import rsr_ros.apps.benchmarks as pkg
    return sorted(m.name for m in pkgutil.iter_modules(pkg.__path__))


def register(sub) -> None:
    p = sub.add_parser('bench', help='run benchmarks into bench/results.json',
                       description=__doc__.splitlines()[0])
    p.add_argument('--only', help=f'comma-separated topics (default all: {", ".join(topics())})')
    p.add_argument('--quick', action='store_true', help='fewer repetitions (smoke run)')
    p.add_argument('--gr1', action='store_true',
                   help='only the GR(1) backends comparison (gr1_backends: explicit, symbolic, '
                        'omega on the spec families; plot bench/gr1_growth.png)')
    p.add_argument('--scaling', action='store_true',
                   help='only the service-robot scaling benchmark (scaling: knowledge DP vs '
                        'the explicit game against candidate rooms; plot bench/scaling.png)')
    p.add_argument('--scheduler', metavar='ADDRESS',
                   help='run the sweeps (scaling, gr1_backends) on this Dask distributed '
                        'scheduler (their times are then measured on the workers)')
    p.add_argument('--out', default=DEFAULT_OUT)
    p.set_defaults(func=run)


def run(args) -> int:
    from rsr_ros.apps.console import console  # rich: not for --help
    from rsr_ros.apps.progress import Progress
    names = topics() if not args.only else [t.strip() for t in args.only.split(',') if t.strip()]
    if args.gr1:
        names = ['gr1_backends']
    if args.scaling:
        names = ['scaling']
    unknown = sorted(set(names) - set(topics()))
    if unknown:
        known = ', '.join(topics())
        raise UsageError(f'--only: unknown benchmark {unknown[0]!r} (known: {known})')
    results = {}
    if os.path.exists(args.out):
        with open(args.out, encoding='utf-8') as f:
            results = json.load(f)
    results['machine'] = {'cpu_count': os.cpu_count(), 'python': platform.python_version(),
                          'platform': platform.platform(), 'processor': platform.processor()}
    with Progress('bench', len(names), 'benchmarks') as progress:
        for k, name in enumerate(names):
            console.log(f'benchmark {name} …')
            t0 = time.perf_counter()
            module = importlib.import_module(f'rsr_ros.apps.benchmarks.{name}')
            sweep = 'scheduler' in inspect.signature(module.run).parameters
            kw = {'scheduler': args.scheduler} if args.scheduler and sweep else {}
            res = module.run(quick=args.quick, **kw)
            res['wall_seconds'] = round(time.perf_counter() - t0, 3)
            res['date'] = time.strftime('%Y-%m-%d')
            if kw:
                res['scheduler'] = args.scheduler
            results[name] = res
            console.print_json(json.dumps(res))
            progress.update(k + 1)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, 'w', encoding='utf-8') as f:
        json.dump(results, f, indent=2, sort_keys=True)
        f.write('\n')
    console.print(f'[green]wrote {args.out}[/]')
    return 0
