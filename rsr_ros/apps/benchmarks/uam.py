"""UAM benchmark: synthesis time per strategy (paper: 213 s each with Slugs) and the wall
time of the 100-run Fig.-4 experiment, measured in one process on this machine."""
from __future__ import annotations

import os
import tempfile
import time

import numpy as np

from rsr_ros.apps.experiments import uam as uam_experiment
from rsr_ros.core.gr1 import synthesize, winning_region
from rsr_ros.domains.uam import UAM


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
    per_strategy = []
    for p in d.candidates:
        d._lp.clear()                                     # time the LP part too
        t = time.perf_counter()
        d.synthesize(p)
        per_strategy.append(round(time.perf_counter() - t, 3))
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
        'synthesis_seconds_mean': round(float(np.mean(per_strategy)), 3),
        'paper_slugs_seconds_per_strategy': 213,
        'experiment_runs': runs, 'experiment_wall_seconds': round(experiment, 2),
        'experiment_simulation_seconds': s['simulation_seconds'],
        'violations': s['violations']['total'],
    }
