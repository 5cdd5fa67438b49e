"""Benchmark: how fast ``rsr`` starts (issue 18): wall time of ``rsr --help``, of
``rsr realizable`` on the small specs in specs/examples/, and of ``rsr NAME --help`` for
every command.

Each command runs REPEATS times as a fresh subprocess (the installed ``rsr`` script when it
sits next to the interpreter, else ``python -m rsr_ros``).  Recorded: the median, min and
max wall times and the median CPU time (what the wall time would be on an idle core),
beside the bare interpreter's (``python -c pass``, the floor) and the solve time that
``rsr realizable --json`` reports (start-up = wall − solve).  One ``python -X importtime``
run per command gives the slowest top-level imports.  The reference C++ GR(1) tool's times
are quoted from issue 18 (it is not installed here).
"""
from __future__ import annotations

import glob
import json
import os
import resource
import statistics
import subprocess
import sys
import time

from rsr_ros.apps.cli import COMMANDS

#: Subprocess runs per command (full run, quick run).
REPEATS, QUICK_REPEATS = 10, 3
#: The issue's goal for ``rsr --help`` and ``rsr realizable`` on a small spec, idle (s).
TARGET_S = 0.3
#: Seconds one run may take before the benchmark gives up on it.
RUN_TIMEOUT_S = 120
#: Top-level imports listed per command in ``imports``.
TOP_IMPORTS = 6
SPECS = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__))))), 'specs', 'examples')
QUOTED = {'reference_cpp_tool_small_public_specs_s': [0.05, 0.22],
          'rsr_realizable_before_issue_18_s': [1.1, 1.7],
          'rsr_help_before_issue_18_busy_s': 2.2,
          'note': 'quoted in issue 18 (busy 2-core machine); not measured here'}


def rsr_command() -> list[str]:
    """How a user starts ``rsr`` with this interpreter."""
    script = os.path.join(os.path.dirname(sys.executable), 'rsr')
    return [script] if os.access(script, os.X_OK) else [sys.executable, '-m', 'rsr_ros']


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def wall_times(argv: list[str], repeats: int) -> dict:
    """Median / min / max wall seconds of ``repeats`` runs of ``argv``, its exit code, and
    the median CPU seconds (user + system) of the process: what its wall time would be on
    an idle core, which a shared machine's wall time is not."""
    times, cpu, code = [], [], None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), _children_cpu()
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=RUN_TIMEOUT_S,
                              check=False)
        times.append(time.perf_counter() - t0)
        cpu.append(_children_cpu() - c0)
        code = proc.returncode
    return {'median_s': round(statistics.median(times), 4), 'min_s': round(min(times), 4),
            'max_s': round(max(times), 4), 'cpu_median_s': round(statistics.median(cpu), 4),
            'runs': repeats, 'exit_code': code}


def import_breakdown(args: list[str]) -> dict:
    """Cumulative microseconds of the slowest top-level imports of ``rsr ARGS`` (-X importtime)."""
    proc = subprocess.run([sys.executable, '-X', 'importtime', '-m', 'rsr_ros', *args],
                          capture_output=True, text=True, timeout=RUN_TIMEOUT_S, check=False)
    top = {}
    for line in proc.stderr.splitlines():
        if not line.startswith('import time:') or '|' not in line:
            continue
        _, cumulative, name = line.split('|', 2)
        if cumulative.strip().isdigit() and not name[1:].startswith(' '):  # top level only
            top[name.strip()] = int(cumulative)
    ranked = sorted(top.items(), key=lambda kv: -kv[1])[:TOP_IMPORTS]
    return {'total_ms': round(sum(top.values()) / 1000, 1),
            'slowest_ms': {k: round(v / 1000, 1) for k, v in ranked}}


def run(quick: bool = False) -> dict:
    """Start-up wall times, the interpreter floor, the realizable solve times, the imports."""
    repeats = QUICK_REPEATS if quick else REPEATS
    load_start = os.getloadavg()
    rsr = rsr_command()
    out = {'command': ' '.join(os.path.basename(a) for a in rsr), 'repeats': repeats,
           'python_floor': wall_times([sys.executable, '-c', 'pass'], repeats),
           'help': wall_times([*rsr, '--help'], repeats), 'realizable': {},
           'command_help': {}, 'imports': {'--help': import_breakdown(['--help'])}}
    for path in sorted(glob.glob(os.path.join(SPECS, '*'))):
        name = os.path.basename(path)
        row = wall_times([*rsr, 'realizable', path], repeats)
        solved = subprocess.run([*rsr, 'realizable', path, '--json'], capture_output=True,
                                text=True, timeout=RUN_TIMEOUT_S, check=False)
        lines = solved.stdout.strip().splitlines()
        if lines:
            res = json.loads(lines[-1])
            row.update(solve_s=res['seconds'], variables=res['variables'],
                       realizable=res['realizable'],
                       startup_s=round(row['median_s'] - res['seconds'], 4))
        out['realizable'][name] = row
        out['imports'].setdefault('realizable', import_breakdown(['realizable', path]))
    for name in ([] if quick else COMMANDS):
        out['command_help'][name] = wall_times([*rsr, name, '--help'], max(1, repeats // 2))
    small = [out['help']['median_s']] + [r['median_s'] for r in out['realizable'].values()]
    out.update(target_s=TARGET_S, within_target=max(small) <= TARGET_S, quoted=QUOTED,
               # a shared machine inflates times: the 1-min load average before and after
               load_average_1min=[round(load_start[0], 2), round(os.getloadavg()[0], 2)])
    return out


if __name__ == '__main__':
    print(json.dumps(run('--quick' in sys.argv), indent=1))
