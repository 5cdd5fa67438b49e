"""Benchmark of the headless simulator: real-time factor (simulated s per wall s, target ≥ 50×)
of a navigation episode dock → R1 → dock → R4 → dock → R8 → dock, charging to full on the
dock after each room (quick: dock → R4 → dock).
"""
from __future__ import annotations

import json
import platform
import time

from rsr_ros.sim.config import SimConfig
from rsr_ros.sim.simulation import Simulation

#: The real-time factor the simulator must reach headless.
TARGET_RTF = 50.0
#: Seconds of simulated time a leg may take before the episode is declared stuck.
LEG_TIMEOUT_S = 120.0
FULL_EPISODE = ('R1_look', 'dock', 'R4_look', 'dock', 'R8_look', 'dock')
QUICK_EPISODE = ('R4_look', 'dock')
#: Episodes per configuration; the fastest is reported.
REPEATS = 3


def episode(config: SimConfig, goals, seed: int = 0) -> dict:
    """Run the goals in order, charging to full on each return to the dock; wall time counts
    stepping only (not world construction)."""
    with Simulation(config, seed) as sim:
        wall = 0.0
        for goal in goals:
            t0 = time.perf_counter()
            took = sim.run_to_goal(goal, LEG_TIMEOUT_S)
            if took is None:
                raise RuntimeError(f'benchmark episode stuck on the way to {goal}')
            if goal == 'dock':      # charge to full before the next room (one per charge)
                while sim.battery.level < sim.battery.params.capacity:
                    sim.step()
            wall += time.perf_counter() - t0
        return {'sim_s': sim.time, 'wall_s': wall, 'steps': sim.steps,
                'rtf': sim.time / wall, 'step_us': 1e6 * wall / sim.steps}


def best(config: SimConfig, goals, repeats: int) -> dict:
    """The fastest of ``repeats`` identical episodes (the machine is shared: least noise)."""
    return max((episode(config, goals) for _ in range(repeats)), key=lambda r: r['rtf'])


def run(quick: bool = False) -> dict:
    """RTF of the default configuration, plus bullet sub-step variants measured alongside."""
    base = SimConfig.load()
    goals = QUICK_EPISODE if quick else FULL_EPISODE
    repeats = 1 if quick else REPEATS
    default = best(base, goals, repeats)
    out = {
        'episode': list(goals),
        'time_step_s': base.sim.time_step,
        'physics_substeps': base.sim.substeps,
        'default': default,
        'repeats': repeats,
        'target_rtf': TARGET_RTF,
        'meets_target': bool(default['rtf'] >= TARGET_RTF),
        'machine': f'{platform.machine()} {platform.python_implementation()} '
                   f'{platform.python_version()}',
    }
    if not quick:
        out['rtf_by_substeps'] = {
            str(k): best(base.with_sim(physics_substeps=k), goals, repeats)['rtf']
            for k in (1, 2, 4)}
    return out


if __name__ == '__main__':
    print(json.dumps(run(), indent=2))
