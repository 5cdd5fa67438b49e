"""The belief's share of the gap (issue 17, item 5): re-synthesis at the belief against the
oracle, by forgetting factor λ, on the closed loop's own humans.

On a seed the humans are the simulator's (``rsr_ros.sim.human.placements``: a function of
the seed and the schedule only), and the belief at a round start depends only on the
rooms the human was found in before (``BeliefFilter.end_round``; the demo has no false
alarms, so the human is found where it is).  So the closed loop's belief sequence p_t is
computed here without the physics, and per round t, with q_t the true p (the schedule):

* **lag** — rounds after each schedule change until TV(p_t, q_t) < ``LAG_TV`` (None if the
  next change or the run's end comes first);
* **belief gap** — (C(ρ_{p_t}, q_t) − C*(q_t)) / C*(q_t), ρ_p = ``domain.synthesize(p)``:
  what exact re-synthesis at the belief expects to lose against the oracle's, noise-free.
  The mean over rounds is the belief's share of every belief-fed policy's gap to the
  oracle; the rest is the strategy's gap at the belief (the comparison's expected gap);
* **switching gap** — the same for the bundle's strategy τ chooses at the round start
  (``Switcher.region``; θ lets it switch there once every goal was visited).

Beside the forgetting filter, a change-point estimator is measured the same way
(:func:`changepoint_beliefs`: Bayesian online change-point detection, Adams & MacKay 2007,
over the found rooms, a Dirichlet prior per segment and a constant hazard), to judge
whether one is worth building into belief_node.

``python -m rsr_ros.apps.experiments.belief_lag [--json] [--cache FILE] [--lambdas L,L]
[--seeds S,S] [--schedule YAML] [--no-changepoint]`` prints the table of docs/belief.md
(``--cache``: keep the syntheses' cost rows in FILE between runs; ``--schedule``: another
schedule than sim_node's, e.g. a stationary human).
"""
from __future__ import annotations

import json
import os
import sys

import numpy as np

from rsr_ros.apps.loop import engine as eng
from rsr_ros.apps.loop.policies import p_key
from rsr_ros.sim.human import distribution, placements

#: The lag ends when the belief is this close to the true p (total variation).
LAG_TV = 0.1
#: Forgetting factors λ measured (1.0: plain counting).
LAMBDAS = (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
#: Seeds measured, and rounds per seed (the demo's 30).
SEEDS = tuple(range(1, 6))
ROUNDS = 30
#: Change-point settings measured: (hazard per round, Dirichlet α of a new segment).
CHANGEPOINTS = ((0.1, 1.0),)


def total_variation(p, q) -> float:
    """½ Σ |p − q|."""
    return 0.5 * float(np.abs(np.asarray(p, float) - np.asarray(q, float)).sum())


def beliefs(domain, humans, forgetting: float) -> list[np.ndarray]:
    """p_t at each round start of a run whose human was found in ``humans[t]`` (belief_node's
    filter, ``engine.make_filter``, with forgetting factor ``forgetting``)."""
    filt = eng.make_filter(domain)
    filt.set_habit_model(forgetting, filt.pseudo_count)
    out = []
    for room in humans:
        out.append(filt.p.copy())
        filt.end_round(room)
    return out


def changepoint_beliefs(labels, humans, hazard: float, alpha: float) -> list[np.ndarray]:
    """p_t by Bayesian online change-point detection over the found rooms: segments of
    i.i.d. rooms with p ~ Dirichlet(alpha, …), a change before each round w.p. ``hazard``;
    p_t is the predictive, the run-length posterior's mixture of (counts + α)/(r + nα)."""
    n = len(labels)
    index = {room: j for j, room in enumerate(labels)}
    weights = np.array([1.0])           # P(run length r | rooms so far), r = 0 … t
    counts = np.zeros((1, n))           # room counts of the last r rounds, per r
    out = []
    for room in humans:
        pred = (counts + alpha) / (counts.sum(axis=1, keepdims=True) + n * alpha)
        out.append(weights @ pred)
        seen = pred[:, index[room]]     # each run length's predictive of the found room
        grow = weights * seen * (1.0 - hazard)
        change = float((weights * seen).sum() * hazard)
        weights = np.concatenate([[change], grow])
        weights /= weights.sum()
        counts = np.vstack([np.zeros(n), counts])
        counts[1:, index[room]] += 1.0
    return out


def lags(ps, truths, tv: float = LAG_TV) -> list:
    """Per schedule change (a round t > 0 with q_t ≠ q_{t−1}): rounds until TV(p, q) < tv,
    None if the next change or the end comes first."""
    changes = [t for t in range(1, len(truths)) if p_key(truths[t]) != p_key(truths[t - 1])]
    out = []
    for c, end in zip(changes, changes[1:] + [len(truths)]):
        hit = next((t - c for t in range(c, end) if total_variation(ps[t], truths[t]) < tv),
                   None)
        out.append(hit)
    return out


class Gaps:
    """(C(ρ_p, q) − C*(q)) / C*(q), with ρ_p's cost row cached by p (in memory, and in the
    JSON file ``cache`` when given: a synthesis takes ~1 s, the table needs ~10³)."""

    def __init__(self, domain, cache: str | None = None):
        self.domain, self.cache = domain, cache
        self._rows: dict = {}
        self._optima: dict = {}
        if cache and os.path.exists(cache):
            with open(cache, encoding='utf-8') as f:
                self._rows = {tuple(k): np.asarray(v, float) for k, v in json.load(f)}

    def row(self, p) -> np.ndarray:
        key = p_key(p)
        if key not in self._rows:
            self._rows[key] = np.asarray(self.domain.costs(self.domain.synthesize(p)), float)
        return self._rows[key]

    def save(self) -> None:
        """Write the cost rows to ``cache`` (if given)."""
        if self.cache:
            with open(self.cache, 'w', encoding='utf-8') as f:
                json.dump([[list(k), v.tolist()] for k, v in self._rows.items()], f)

    def optimum(self, q) -> float:
        key = p_key(q)
        if key not in self._optima:
            self._optima[key] = float(self.domain.optimum(np.asarray(q, float)))
        return self._optima[key]

    def __call__(self, p, q, row=None) -> float:
        """The gap at q of ρ_p (or of the strategy with cost row ``row``)."""
        best = self.optimum(q)
        row = self.row(p) if row is None else row
        return (float(np.asarray(row, float) @ np.asarray(q, float)) - best) / best


def run(lambdas=LAMBDAS, seeds=SEEDS, rounds: int = ROUNDS, schedule=None,
        changepoints=CHANGEPOINTS, cache: str | None = None, log=None) -> dict:
    """The measurement: per λ (and per change-point setting (hazard, α)) the lags (median,
    max, never reached) and the belief gap (mean over rounds and seeds, worst seed's mean)
    on the demo's domain and schedule.  ``cache``: a JSON file of cost rows (read, then
    written after each setting); ``log(text)``: progress."""
    from rsr_ros import domains
    from rsr_ros.bundle import format as bundles
    from rsr_ros.core.switching import Switcher
    from rsr_ros.sim.config import parse_schedule
    domain = domains.get(eng.DEMO_DOMAIN)
    bundle = bundles.load(bundles.default_path(domain.name))
    switcher, C = Switcher.from_bundle(bundle), np.asarray(bundle.C, float)
    labels = tuple(domain.labels)
    sched = parse_schedule(schedule or eng.node_params('sim_node')['schedule'], len(labels))
    truths = [np.asarray(distribution(sched, t), float) for t in range(rounds)]
    gaps = Gaps(domain, cache)
    rows = {}
    settings = [(str(lam), lambda h, lam=lam: beliefs(domain, h, lam)) for lam in lambdas]
    settings += [(f'change point (hazard {hz:g}, α {a:g})',
                  lambda h, hz=hz, a=a: changepoint_beliefs(labels, h, hz, a))
                 for hz, a in changepoints]
    for name, estimate in settings:
        all_lags, per_seed, switching = [], [], []
        for seed in seeds:
            humans = placements(seed, labels, sched, rounds)
            ps = estimate(humans)
            all_lags += lags(ps, truths)
            per_seed.append(float(np.mean([gaps(p, q) for p, q in zip(ps, truths)])))
            tau = [switcher.region(domain.round_start, p)[0] for p in ps]
            switching.append(float(np.mean([gaps(p, q, C[i]) for p, q, i in
                                            zip(ps, truths, tau)])))
        reached = [h for h in all_lags if h is not None]
        rows[name] = {
            'lag_median': float(np.median(reached)) if reached else None,
            'lag_max': max(reached) if reached else None,
            'lag_not_reached': len(all_lags) - len(reached), 'changes': len(all_lags),
            'belief_gap_mean': float(np.mean(per_seed)),
            'belief_gap_worst_seed': float(np.max(per_seed)),
            'switching_gap_mean': float(np.mean(switching)),
            'per_seed': per_seed, 'switching_per_seed': switching}
        gaps.save()
        if log:
            log(f'{name}: belief gap {rows[name]["belief_gap_mean"]:.3f}, '
                f'{len(gaps._rows)} syntheses so far')
    return {'lambdas': list(lambdas), 'seeds': list(seeds), 'rounds': rounds,
            'lag_tv': LAG_TV, 'schedule': [{'from_round': e.from_round, 'p': list(e.p)}
                                           for e in sched],
            'syntheses': len(gaps._rows), 'rows': rows}


def table(result: dict) -> str:
    """The docs/belief.md table of :func:`run`'s result."""
    lines = ['| λ | lag median (rounds) | lag max | never within 0.1 | belief gap (mean) '
             '| worst seed | switching gap (mean) |', '|---|---|---|---|---|---|---|']
    for lam, r in result['rows'].items():
        med = '–' if r['lag_median'] is None else f'{r["lag_median"]:g}'
        mx = '–' if r['lag_max'] is None else f'{r["lag_max"]:g}'
        lines.append(f'| {lam} | {med} | {mx} | {r["lag_not_reached"]} of {r["changes"]} '
                     f'| {r["belief_gap_mean"]:.3f} | {r["belief_gap_worst_seed"]:.3f} '
                     f'| {r["switching_gap_mean"]:.3f} |')
    return '\n'.join(lines)


def main(argv=None) -> int:
    """Run the measurement, print the table, and the JSON with ``--json``."""
    argv = sys.argv[1:] if argv is None else argv

    def option(name, parse, default):
        return parse(argv[argv.index(name) + 1]) if name in argv else default
    numbers = lambda kind: lambda text: tuple(kind(v) for v in text.split(','))  # noqa: E731
    result = run(lambdas=option('--lambdas', numbers(float), LAMBDAS),
                 seeds=option('--seeds', numbers(int), SEEDS),
                 schedule=option('--schedule', str, None),
                 changepoints=() if '--no-changepoint' in argv else CHANGEPOINTS,
                 cache=option('--cache', str, None),
                 log=lambda text: print(text, file=sys.stderr, flush=True))
    print(table(result))
    if '--json' in argv:
        print(json.dumps(result, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
