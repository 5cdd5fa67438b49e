"""Benchmark: the lock-stepped four-process ROS loop, horizon lock-step against per-step.

``run(quick)``: the loop of ``rsr demo --only loop`` (seed 1, ROUNDS rounds; quick: 3) as

* ``idle``: horizon lock-step (the default), nothing else started by the benchmark;
* ``loaded``: the same beside LOAD_PROCESSES CPU-bound processes (``while 1: pass``),
  killed by their pids afterwards;
* ``step``: the per-step reference (``lock_step_mode step``: a hold at every output);

each with its wall time, simulated time, real-time factor, the holds by reason (sim_node's
summary line) and the load average around it; then the /decision records of the logs,
read with an independent MCAP reader (the ``mcap`` package and a CDR string decoder, not
``rsr_ros.logs``), compared field by field: loaded against idle, step against idle.
"""
from __future__ import annotations

import json
import os
import re
import struct
import subprocess
import sys
import tempfile

#: Rounds of the full benchmark (``rsr demo``'s loop) and of ``--quick``.
ROUNDS, QUICK_ROUNDS = 30, 3
#: CPU-bound processes of the loaded run.
LOAD_PROCESSES = 2
#: The demo's seed.
SEED = 1
#: sim_node's closing summary line (rsr_ros.nodes.sim_node.SimNode.destroy_node).
SUMMARY = re.compile(r'lock-step \((\w+)\): (\d+) holds \(([^)]*)\), ([\d.]+) s wall in them, '
                     r'(\d+) marks, (\d+) decisions where it did not hold(?:, (\d+) free '
                     r'charge steps)?')


def decision_records(path: str) -> list[dict]:
    """The /decision records of an MCAP log, by ``seq``: std_msgs/String CDR decoded here
    (4-byte encapsulation header, uint32 length, the bytes and their NUL)."""
    from mcap.reader import make_reader
    out = []
    with open(path, 'rb') as handle:
        for _, _, message in make_reader(handle).iter_messages(topics=['/decision']):
            data = message.data
            (n,) = struct.unpack_from('<I', data, 4)
            out.append(json.loads(data[8:8 + n].rstrip(b'\0').decode('utf-8')))
    return sorted(out, key=lambda r: r['seq'])


def compare(a: list[dict], b: list[dict], until: float | None = None) -> dict:
    """Field-by-field comparison of two runs' records (those at or before ``until`` s when
    given, else their common prefix: a run stops a little after its last sighting)."""
    if until is not None:
        a = [r for r in a if r['time'] <= until]
        b = [r for r in b if r['time'] <= until]
    n = min(len(a), len(b))
    diffs = [{'seq': x['seq'], 'field': k, 'a': x.get(k), 'b': y.get(k)}
             for x, y in zip(a[:n], b[:n]) for k in sorted(set(x) | set(y))
             if x.get(k) != y.get(k)]
    fields = sorted({k for r in a[:n] for k in r})
    return {'records': [len(a), len(b)], 'compared': n, 'fields': fields,
            'differing_fields': len(diffs), 'identical': not diffs and
            (until is None or len(a) == len(b)), 'first_differences': diffs[:5]}


def holds(folder: str) -> dict | None:
    """sim_node's lock-step summary in ``folder/sim_node.log``."""
    try:
        with open(os.path.join(folder, 'sim_node.log'), encoding='utf-8') as handle:
            match = SUMMARY.search(handle.read())
    except OSError:
        return None
    if match is None:
        return None
    mode, total, by_reason, held_s, marks, missed, free = match.groups()
    return {'mode': mode, 'holds': int(total), 'wall_s_in_holds': float(held_s),
            'marks': int(marks), 'decisions_outside_holds': int(missed),
            'free_charge_steps': int(free or 0),
            'by_reason': {k: int(v) for k, v in (item.rsplit(' ', 1) for item in
                                                 by_reason.split(', ') if item)}}


def loop(folder: str, rounds: int, mode: str = 'horizon', load: int = 0,
         until: float | None = None, seed: int = SEED) -> dict:
    """One loop run into ``folder``, with ``load`` CPU-bound processes beside it."""
    from rsr_ros import domains
    from rsr_ros.apps.loop import engine, launcher
    burners = [subprocess.Popen([sys.executable, '-c', 'while 1: pass'])
               for _ in range(load)]
    try:
        before = os.getloadavg()
        info = launcher.run(folder, rounds, seed, game=launcher.game_params(
            domains.get(engine.DEMO_DOMAIN)), lock_step_mode=mode, until=until)
        after = os.getloadavg()
    finally:
        for proc in burners:
            proc.kill()
            proc.wait()
    return {'mode': mode, 'cpu_bound_processes': load, 'rounds': info['rounds'],
            'wall_s': round(info['wall_time'], 1), 'sim_s': round(info['sim_time'], 1),
            'real_time_factor': round(info['sim_time'] / info['wall_time'], 1),
            'load_1min_before_after': [round(before[0], 2), round(after[0], 2)],
            'lock_step': holds(folder), 'mcap': info['mcap']}


def run(quick: bool = False) -> dict:
    rounds = QUICK_ROUNDS if quick else ROUNDS
    with tempfile.TemporaryDirectory() as tmp:
        runs = {'idle': loop(os.path.join(tmp, 'idle'), rounds),
                'loaded': loop(os.path.join(tmp, 'loaded'), rounds, load=LOAD_PROCESSES),
                'step': loop(os.path.join(tmp, 'step'), rounds, 'step')}
        records = {name: decision_records(r.pop('mcap')) for name, r in runs.items()}
    return {'rounds': rounds, 'seed': SEED, **runs,
            'speedup_over_step': round(runs['step']['wall_s'] / runs['idle']['wall_s'], 2),
            'loaded_vs_idle': compare(records['idle'], records['loaded']),
            'step_vs_idle': compare(records['idle'], records['step'])}


if __name__ == '__main__':
    print(json.dumps(run('--quick' in sys.argv), indent=1))
