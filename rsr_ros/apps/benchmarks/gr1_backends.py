"""GR(1) backends side by side (``rsr bench --gr1``): explicit, symbolic and omega.

Every spec family of ``rsr_ros.specs.families`` at growing sizes is solved by
- ``explicit``: ``core.symbolic.explicit.to_explicit`` + ``core.gr1`` (only while the dense
  game fits: sizes above ``EXPLICIT_MAX_ENTRIES`` S·E·A entries are skipped and recorded),
- ``symbolic``: ``core.symbolic.gr1`` on dd.cudd,
- ``omega``: tulip-control's symbolic solver (``apps.experiments.omega_gr1``),
each in its own subprocess with a timeout, so a blow-up cannot hang the run; after a timeout
a backend skips the family's larger sizes. Recorded per spec: realizable and winning-state
count (agreement), parse/build/solve seconds, process wall time and peak memory, ratios to
the symbolic solve time. The growth curve goes to bench/gr1_growth.png.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time

from rsr_ros.apps import executor, progress
from rsr_ros.apps.experiments import gr1_backend_run
from rsr_ros.apps.plots.gr1_growth import plot_growth
from rsr_ros.core.symbolic.spec import references
from rsr_ros.specs.families import FAMILIES

BACKENDS = ('explicit', 'symbolic', 'omega')
#: Dense explicit games above this many S·E·A entries are not attempted (memory, minutes).
EXPLICIT_MAX_ENTRIES = 1 << 24
#: Seconds one backend may take on one spec (process wall time) before it is stopped.
TIMEOUT_S = 240
QUICK_TIMEOUT_S = 30
QUICK_SIZES = 4
PLOT = os.path.join('bench', 'gr1_growth.png')
#: Quoted anchors from issue 12 (not measured here: the C++ slugs tool is not installed).
ANCHORS = {
    'slugs_cpp_public_examples_s': [0.02, 0.2],
    'slugs_cpp_public_examples_max_variables': 30,
    'slugs_cpp_grid_evasion_26_variables_s': '238 to over 300',
    'plain_dd_cudd_fixpoint_grid_evasion_s': 147,
    'plain_dd_cudd_fixpoint_other_examples_solve_s': [0.01, 0.16],
    'omega_grid_evasion_s': 'over 300',
    'note': ("quoted in issue 12 for slugs' public EvasionOnGrid example (26 variables), "
             'which is not the grid_evasion family here'),
}


def explicit_entries(spec) -> int:
    """S·E·A of ``to_explicit``'s dense game (flag bits for liveness reading next values)."""
    def size(vs):
        return math.prod(v.hi - v.lo + 1 for v in vs)
    flags = sum(1 for e in (*spec.env_liveness, *spec.sys_liveness)
                if any(p for _, p in references(e)))
    env, sys_ = size(spec.env_vars), size(spec.sys_vars)
    return (env * sys_ << flags) * env * sys_


def run_one(backend: str, family: str, n: int, timeout: float) -> dict:
    """One backend on one spec in a subprocess: its result, or status timeout/error."""
    cmd = [sys.executable, '-m', gr1_backend_run.__name__, backend, family, str(n),
           str(EXPLICIT_MAX_ENTRIES)]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {'status': 'timeout', 'wall_s': round(time.perf_counter() - t0, 3),
                'timeout_s': timeout}
    wall = round(time.perf_counter() - t0, 3)
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not lines:
        err = (proc.stderr.strip().splitlines() or ['no output'])[-1]
        return {'status': 'error', 'message': err[:300], 'wall_s': wall}
    res = json.loads(lines[-1])
    res.update(status='ok', wall_s=wall)
    return {k: round(v, 4) if isinstance(v, float) else v for k, v in res.items()}


def family_rows(task) -> list:
    """One family's specs at growing sizes, every backend on each (a sweep point: after a
    timeout or an error a backend skips the family's larger sizes)."""
    name, quick = task
    fam, timeout = FAMILIES[name], QUICK_TIMEOUT_S if quick else TIMEOUT_S
    report = progress.report(name)
    stopped, rows = {}, []
    for n in (fam.sizes[:QUICK_SIZES] if quick else fam.sizes):
        spec = fam.spec(n)
        row = {'family': name, 'size': n, 'variables': spec.num_bits,
               'explicit_entries': explicit_entries(spec), 'backends': {}}
        for backend in BACKENDS:
            if backend in stopped:
                res = {'status': 'skipped', 'reason': stopped[backend]}
            elif backend == 'explicit' and row['explicit_entries'] > EXPLICIT_MAX_ENTRIES:
                res = {'status': 'skipped',
                       'reason': f'explicit game above {EXPLICIT_MAX_ENTRIES} entries'}
            else:
                res = run_one(backend, name, n, timeout)
                if res['status'] in ('timeout', 'error'):
                    stopped[backend] = f'{res["status"]} at size {n}'
            row['backends'][backend] = res
        _compare(row)
        rows.append(row)
        report(len(rows))
        print(json.dumps({k: row[k] for k in ('family', 'size', 'variables', 'agree')}
                         | {b: r.get('solve_s', r['status'])
                            for b, r in row['backends'].items()}), file=sys.stderr,
              flush=True)
    return rows


def run(quick: bool = False, scheduler: str | None = None) -> dict:
    """All families × sizes × backends; agreement, ratios and the growth plot.  The
    families run one after another here, or side by side on the Dask ``scheduler``."""
    timeout = QUICK_TIMEOUT_S if quick else TIMEOUT_S
    load_start = os.getloadavg()
    specs = sum(len(f.sizes[:QUICK_SIZES] if quick else f.sizes) for f in FAMILIES.values())
    with progress.Progress('gr1 backends', specs, 'specs') as bar:
        ran = executor.run(family_rows, [(name, quick) for name in FAMILIES], jobs=1,
                           scheduler=scheduler, progress=bar,
                           done=lambda i, rows: bar.update(len(rows), key=list(FAMILIES)[i]))
    rows = [row for family in ran.results for row in family]
    plot_growth(rows, BACKENDS, PLOT)
    return {'specs': rows, 'timeout_s': timeout, 'explicit_max_entries': EXPLICIT_MAX_ENTRIES,
            'plot': PLOT, 'anchors_quoted': ANCHORS, 'summary': _summary(rows),
            # a shared machine inflates times: the 1-min load average before and after
            'load_average_1min': [round(load_start[0], 2), round(os.getloadavg()[0], 2)]}


def _compare(row: dict) -> None:
    done = {b: r for b, r in row['backends'].items() if r['status'] == 'ok'}
    answers = {(r['realizable'], r['winning_states']) for r in done.values()}
    row['solved_by'] = sorted(done)
    row['agree'] = len(answers) == 1 if len(done) > 1 else None
    if done:
        row['realizable'] = next(iter(done.values()))['realizable']
        row['winning_states'] = next(iter(done.values()))['winning_states']
    sym = done.get('symbolic')
    if sym:
        for b in ('explicit', 'omega'):
            if b in done and sym['solve_s'] > 0:
                row[f'{b}_over_symbolic_solve'] = round(done[b]['solve_s'] / sym['solve_s'], 2)


def _summary(rows: list) -> dict:
    out = {'specs': len(rows), 'disagreements': [f"{r['family']}_{r['size']}" for r in rows
                                                 if r['agree'] is False]}
    for b in BACKENDS:
        solved = [r for r in rows if r['backends'][b]['status'] == 'ok']
        out[f'{b}_solved'] = len(solved)
        out[f'{b}_max_variables'] = max((r['variables'] for r in solved), default=0)
    return out
