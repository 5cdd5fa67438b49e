"""UAM benchmark: synthesis time per strategy (paper: 213 s each with Slugs) and the wall
time of the 100-run Fig.-4 experiment, measured in one process on this machine.

Exact synthesis (column generation, ``uam_lp`` method ``cg``) is timed at every candidate;
the previous method (HiGHS on the sparse LP, method ``highs``) at one candidate (rush at A,
whose bounds go 8/8/8, 8/9/9, 8/11/11) in the same run, for the ratio (skipped with ``quick``)."""
from __future__ import annotations

import os
import tempfile
import time

import numpy as np

from rsr_ros.apps.experiments import uam as uam_experiment
from rsr_ros.core.gr1 import synthesize, winning_region
from rsr_ros.domains.uam import UAM

#: The candidate timed with both methods (rush at A: three LPs, the slowest before).
BASELINE_CANDIDATE = 1


def run(quick: bool = False) -> dict:
    t = time.perf_counter()
    d = UAM.from_config()
    build = time.perf_counter() - t
    t = time.perf_counter()
    W = winning_region(d.game, d.spec)
    fixpoint = time.perf_counter() - t
    t = time.perf_counter()
    synthesize(d.game, d.spec)
    gr1_extract = time.perf_counter() - t
    t = time.perf_counter()
    fam = d.family()
    family = time.perf_counter() - t
    per_strategy, cpu, gaps = [], [], []
    for p in d.candidates:
        d._lp.clear()                                     # time the LP part too
        t, c = time.perf_counter(), time.process_time()
        st = d.synthesize(p)
        per_strategy.append(round(time.perf_counter() - t, 3))
        cpu.append(round(time.process_time() - c, 3))
        gaps.append(round(st.meta['relative_gap'], 9))
    side = None
    if not quick:
        k = BASELINE_CANDIDATE
        d._lp.clear()
        t, c = time.perf_counter(), time.process_time()
        old = d.synthesize(d.candidates[k], method='highs')
        old_wall, old_cpu = time.perf_counter() - t, time.process_time() - c
        d._lp.clear()
        t, c = time.perf_counter(), time.process_time()
        new = d.synthesize(d.candidates[k])
        new_wall, new_cpu = time.perf_counter() - t, time.process_time() - c
        side = {'candidate': k, 'p': d.candidates[k].tolist(),
                'highs_seconds': round(old_wall, 3), 'highs_cpu_seconds': round(old_cpu, 3),
                'cg_seconds': round(new_wall, 3), 'cg_cpu_seconds': round(new_cpu, 3),
                'ratio_wall': round(old_wall / new_wall, 1),
                'ratio_cpu': round(old_cpu / new_cpu, 1),
                'highs_lp_value': old.meta['lp_value'], 'cg_lp_value': new.meta['lp_value'],
                'highs_cost': old.meta['cost'], 'cg_cost': new.meta['cost']}
    runs = 10 if quick else 100
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        s = uam_experiment.run(d, os.path.join(tmp, 'uam.png'), os.path.join(tmp, 's.json'),
                               runs=runs)
        experiment = time.perf_counter() - t
    return {
        'game': {'states': d.game.num_states, 'inputs': d.game.num_inputs,
                 'outputs': d.game.num_outputs, 'winning': int(W.sum())},
        'game_build_seconds': round(build, 3),
        'gr1_fixpoint_seconds': round(fixpoint, 3),
        'gr1_strategy_seconds': round(gr1_extract, 3),
        'family_members': len(fam), 'family_verify_seconds': round(family, 3),
        'synthesis_seconds_per_strategy': per_strategy,
        'synthesis_cpu_seconds_per_strategy': cpu,
        'synthesis_seconds_mean': round(float(np.mean(per_strategy)), 3),
        'synthesis_method': 'column generation (uam_lp method cg)',
        'relative_gap_to_bound': gaps,
        'target_seconds_per_strategy': 10,
        'side_by_side_highs': side,
        'paper_slugs_seconds_per_strategy': 213,
        'experiment_runs': runs, 'experiment_wall_seconds': round(experiment, 2),
        'experiment_simulation_seconds': s['simulation_seconds'],
        'violations': s['violations']['total'],
    }
