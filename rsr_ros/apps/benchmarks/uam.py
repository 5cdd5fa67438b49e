"""UAM benchmark: synthesis time per strategy (paper: 213 s each with Slugs) and the wall
time of the 100-run Fig.-4 experiment, measured in one process on this machine.

Exact synthesis (column generation, ``uam_lp`` method ``cg``) is timed at every candidate and
at the experiment's changed p (its bounds go up to 33/8/24 in seven LPs).  In the same run,
for the ratios (skipped with ``quick``): the method before issue 17 (``cg-cold``: every LP's
column generation cold, the LP-relaxation rounding) at the changed p and at every candidate,
each measured right before the current one; and HiGHS on the sparse LP (``highs``) at one
candidate (rush at A, whose bounds go 8/8/8, 8/9/9, 8/11/11)."""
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


def _timed(d, p, method: str) -> dict:
    """Wall and CPU seconds of one exact synthesis at p (the bound LP included), its bounds,
    LP value, exact cost and relative gap to the liveness-free bound."""
    d._lp.clear()                                         # time the bound's LP too
    t, c = time.perf_counter(), time.process_time()
    st = d.synthesize(p, method=method)
    return {'seconds': round(time.perf_counter() - t, 3),
            'cpu_seconds': round(time.process_time() - c, 3), 'd': st.meta['d'],
            'lp_value': st.meta['lp_value'], 'cost': st.meta['cost'],
            'relative_gap': round(st.meta['relative_gap'], 12)}


def _previous_vs_current(d, p) -> dict:
    """The method before (``cg-cold``) and the current one at p, back to back."""
    old, new = _timed(d, p, 'cg-cold'), _timed(d, p, 'cg')
    return {'p': [float(x) for x in p], 'previous': old, 'current': new,
            'ratio_wall': round(old['seconds'] / new['seconds'], 1),
            'ratio_cpu': round(old['cpu_seconds'] / new['cpu_seconds'], 1)}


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
    changed = uam_experiment.Setup(d.experiment_cfg, d.candidates).changed
    at_changed = _timed(d, changed, 'cg')
    previous = None
    if not quick:
        previous = {'changed_p': _previous_vs_current(d, changed),
                    'candidates': [_previous_vs_current(d, p) for p in d.candidates]}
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
        'changed_p_synthesis': at_changed,
        'side_by_side_previous': previous,
        'side_by_side_highs': side,
        'paper_slugs_seconds_per_strategy': 213,
        'experiment_runs': runs, 'experiment_wall_seconds': round(experiment, 2),
        'experiment_simulation_seconds': s['simulation_seconds'],
        'violations': s['violations']['total'],
    }
