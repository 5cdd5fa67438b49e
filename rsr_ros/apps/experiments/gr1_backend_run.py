"""One GR(1) backend on one family spec, run as a subprocess by ``rsr bench --gr1``.

``python -m rsr_ros.apps.experiments.gr1_backend_run BACKEND FAMILY N [MAX_ENTRIES]`` prints
one JSON line: realizable, winning_states, parse/build/solve seconds, peak memory.
"""
from __future__ import annotations

import json
import resource
import sys
import time

from rsr_ros.apps.experiments import omega_gr1
from rsr_ros.core import gr1
from rsr_ros.core.symbolic import encode as symbolic_encode
from rsr_ros.core.symbolic import explicit as symbolic_explicit
from rsr_ros.core.symbolic import gr1 as gr1_symbolic
from rsr_ros.specs.families import FAMILIES


def worker(backend: str, family: str, n: int,
           max_entries: int = symbolic_explicit.MAX_ENTRIES) -> dict:
    """Solve one spec with one backend in this process; seconds per phase."""
    t0 = time.perf_counter()
    spec = FAMILIES[family].spec(n)
    t1 = time.perf_counter()
    out = {'parse_s': t1 - t0}
    if backend == 'symbolic':
        enc = symbolic_encode.encode(spec)
        t2 = time.perf_counter()
        sol = gr1_symbolic.solve(spec, enc=enc)
        t3 = time.perf_counter()
        out.update(realizable=bool(sol.realizable), winning_states=int(sol.num_winning_states),
                   build_s=t2 - t1, solve_s=t3 - t2, bdd_backend=symbolic_encode.BACKEND)
    elif backend == 'explicit':
        game, cond, dec = symbolic_explicit.to_explicit(spec, max_entries=max_entries)
        t2 = time.perf_counter()
        win = gr1.solve(game, cond).win
        t3 = time.perf_counter()
        out.update(realizable=symbolic_explicit.explicit_realizable(spec, dec, win),
                   winning_states=int(win.sum()) >> dec.num_flags, build_s=t2 - t1,
                   solve_s=t3 - t2, states=dec.num_states)
    else:
        out.update(omega_gr1.solve(spec))
    out['peak_rss_mb'] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


if __name__ == '__main__':
    limit = int(sys.argv[4]) if len(sys.argv) > 4 else symbolic_explicit.MAX_ENTRIES
    print(json.dumps(worker(sys.argv[1], sys.argv[2], int(sys.argv[3]), limit)))
