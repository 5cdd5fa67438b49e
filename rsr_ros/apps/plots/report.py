"""The run report: ``summary.json``, ``timeline.png`` and a short table, from the MCAP itself.

The log is read back with the package reader and the mission runtime is replayed on its
inputs (``rsr_ros.logs.replay``), so the report is also a test of the log: rounds and switches
come from the reproduced decisions, times to find from the recorded observations, truth
from ``/human_truth``, violations from the recorded battery and poses.
"""
from __future__ import annotations

import json
import os

import numpy as np

from rsr_ros import domains
from rsr_ros.apps import executor
from rsr_ros.apps.loop import rounds as rounds_mod
from rsr_ros.core.library import short_id, strategy_hash
from rsr_ros.logs import replay


def _p_key(p) -> tuple:
    return tuple(float(x) for x in p)


def _optimum(task) -> float:
    name, config, p = task
    return domains.get(name, config).optimum(p)


def optima(dom, ps, known: dict | None = None) -> dict:
    """{tuple(p): C*(p)} for the distinct ``ps``: one exact synthesis each (~0.5 s on the
    demo game), in worker processes (one per CPU) when ``dom`` is a registered domain's
    cached instance, which the forked workers share.  ``known``: C*(p) already computed
    at exactly these p, {tuple(p): C*} (the comparison's re-synthesis), not solved again."""
    known = known or {}
    distinct = list(dict.fromkeys(_p_key(p) for p in ps))
    out = {p: known[p] for p in distinct if p in known}
    todo = [p for p in distinct if p not in out]
    key = domains.key_of(dom)
    if key is None or len(todo) < 2:
        out.update({p: dom.optimum(list(p)) for p in todo})
    else:
        ran = executor.run(_optimum, [(*key, list(p)) for p in todo])
        out.update(zip(todo, ran.results))
    return {p: out[p] for p in distinct}


def analyse(path: str, runtime=None, optimum=True, known_optima: dict | None = None,
            **runtime_kw) -> dict:
    """Replay ``path`` and summarise it (JSON-able).  ``optimum``: also C*(p) per round,
    those in ``known_optima`` ({tuple(p): C*}, exact p) taken from there."""
    res = replay.replay(path, runtime, restore_on_start=True,     # as switcher_node runs it
                        **runtime_kw)
    runtime = res.runtime
    run = res.run                   # compact tuples, streamed from the log (bounded memory)
    # (t, room, seen): those the switcher could parse, at the simulator's stamp of each
    # look (a sighting's time, whatever the load; the log time is when it was received)
    obs = run.series('observation', at_stamps=True)
    truths = run.truths
    battery = [(t, percent) for t, percent, _ in run.series('battery')]
    poses = run.series('pose')
    dom = runtime.domain
    if runtime.library is None:
        decisions, costs = res.decisions, runtime.bundle.C
        worst = [dom.worst_costs(s) for s in runtime.strategies]     # the liveness bounds
        members = runtime.switcher.chooser.members
    else:
        decisions, costs, worst = library_rows(runtime, res.decisions)
        members = None      # each S_k is relative to the set of its time: no Theorem 1 here
    rounds = rounds_mod.split_rounds(decisions, obs, truths, dom.round_start, costs,
                                     dom.labels, members, runtime.epsilon, worst=worst,
                                     max_misses=dom.sensing.max_misses)
    done = rounds_mod.completed(rounds)
    for r in done:
        if r.human is None:
            r.human = r.found_room      # perfect sensing: the sighting is the truth
    if optimum:
        known = optima(dom, [r.p for r in done if r.p is not None], known_optima)
        for r in done:
            if r.p is not None:
                r.optimum = known[_p_key(r.p)]
    end = run.end
    viol = rounds_mod.violations(rounds, battery, poses, dom.floorplan.region_of, end)
    times = [r.time_to_find for r in done]
    bounded = [r for r in done if r.bounds is not None]
    return {
        'log': res.path,
        'replay': {'ok': res.ok, 'mode': res.mode, 'checked': res.checked,
                   'decisions': len(res.decisions),
                   'divergence': None if res.ok else str(res.divergence),
                   'recovered': res.recovered, 'problem': res.problem},
        'rounds': len(done),
        'mean_time_to_find': float(np.mean(times)) if times else None,
        'times_to_find': times,
        'switches': sum(1 for d in res.decisions if d['switched']),
        'violations': viol.as_dict(),
        'theorem1': {
            'epsilon': runtime.epsilon,
            'rounds_with_bounds': len(bounded),
            'mean_lower': _mean([r.bounds[0] for r in bounded]),
            'mean_upper': _mean([r.bounds[1] for r in bounded]),
            'mean_optimum': _mean([r.optimum for r in bounded if r.optimum is not None]),
            'mean_predicted': _mean([r.predicted for r in bounded if r.predicted is not None]),
            'mean_achieved': _mean([r.time_to_find for r in bounded]),
            'optimum_within_bounds': all(r.bounds[0] - 1e-6 <= r.optimum <= r.bounds[1] + 1e-6
                                         for r in bounded if r.optimum is not None),
        },
        'per_round': [r.as_dict() for r in rounds],
        'beliefs': [(t, list(values)) for t, values in run.beliefs],
        'sim_time': end,
        # the robot contract (docs/robot_contract.md): breaches, re-anchors, recovery
        # switches, alarms, recoveries and rejected battery readings of the replayed run
        'robot_contract': runtime.counts,
    }


def library_rows(runtime, decisions) -> tuple[list, np.ndarray, np.ndarray]:
    """A library run's decisions with ``active`` an index into every strategy the run held
    (the records' ``library.to_id``: the set's own indices shift as it grows and evicts), and
    those strategies' cost and worst-case rows (the library's ``rows``; an offline one's
    worst case from its bundle strategy)."""
    lib, dom = runtime.library, runtime.domain
    ids = list(lib.rows)
    offline = {short_id(strategy_hash(runtime.bundle.strategy(k))): k
               for k in range(len(runtime.bundle['strategies']))}
    costs = np.array([lib.rows[i][0] for i in ids], dtype=float)
    worst = np.array([lib.rows[i][1] if lib.rows[i][1] is not None else
                      dom.worst_costs(runtime.bundle.strategy(offline[i])) for i in ids],
                     dtype=float)
    out = [{**d, 'active': ids.index(d['library']['to_id'])} for d in decisions]
    return out, costs, worst


def _mean(values):
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def write(summary: dict, folder: str, extra: dict | None = None) -> tuple[str, str]:
    """Write ``summary.json`` (without the belief series) and ``timeline.png`` to folder."""
    os.makedirs(folder, exist_ok=True)
    data = {k: v for k, v in summary.items() if k != 'beliefs'}
    data.update(extra or {})
    js = os.path.join(folder, 'summary.json')
    with open(js, 'w', encoding='utf-8') as handle:
        json.dump(data, handle, indent=1, allow_nan=False, default=_jsonable)
    png = os.path.join(folder, 'timeline.png')
    plot(summary, png)
    return js, png


def _jsonable(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    raise TypeError(f'not JSON-able: {type(v).__name__}')


def plot(summary: dict, path: str, labels=('R1', 'R4', 'R8')) -> str:
    """Three stacked panels over sim time: belief p, active strategy, time to find."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, 1, figsize=(9, 6.5), sharex=True,
                             gridspec_kw={'height_ratios': [2, 1, 2]})
    b = summary['beliefs']
    if b:
        t = [x[0] for x in b]
        p = np.array([x[1] for x in b])
        for j, name in enumerate(labels[:p.shape[1]]):
            axes[0].step(t, p[:, j], where='post', label=f'p({name})')
    axes[0].set_ylabel('belief p')
    axes[0].set_ylim(0, 1)
    axes[0].legend(loc='upper right', ncol=3, fontsize=8)
    rounds = summary['per_round']
    if rounds:
        ts = [r['start'] for r in rounds] + [summary['sim_time']]
        act = [r['active'] + 1 for r in rounds]
        axes[1].step(ts, act + act[-1:], where='post', color='k')
    axes[1].set_ylabel('active ρ_i')
    axes[1].set_yticks([1, 2, 3])
    done = [r for r in rounds if r['time_to_find'] is not None]
    if done:
        axes[2].plot([r['found_at'] for r in done], [r['time_to_find'] for r in done], 'o-',
                     label='achieved')
        bd = [r for r in done if r['bounds']]
        if bd:
            axes[2].vlines([r['found_at'] for r in bd], [r['bounds'][0] for r in bd],
                           [r['bounds'][1] for r in bd], color='tab:green', alpha=0.6,
                           label='Thm 1: [C_i·p − ε, C_i·p]')
        pr = [r for r in done if r['predicted'] is not None]
        axes[2].plot([r['found_at'] for r in pr], [r['predicted'] for r in pr], 'x',
                     color='tab:red', label='C(ρ_i, e_human)')
        axes[2].legend(loc='upper right', fontsize=8)
    axes[2].set_ylabel('time to find (s)')
    axes[2].set_xlabel('simulated time (s)')
    fig.suptitle(f'{summary["rounds"]} rounds, {summary["switches"]} switches, '
                 f'{summary["violations"]["total"]} violations')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def table(summary: dict) -> str:
    """A short plain-text table of the rounds."""
    lines = [' k  start(s)  ρ  human  found  time(s)  C(ρ,e)  Thm-1 [lo, hi]']
    for r in summary['per_round']:
        if r['time_to_find'] is None:
            continue
        b = '' if not r['bounds'] else f'[{r["bounds"][0]:.1f}, {r["bounds"][1]:.1f}]'
        pred = '' if r['predicted'] is None else f'{r["predicted"]:.1f}'
        lines.append(f'{r["index"]:2d} {r["start"]:9.1f} {r["active"] + 1:2d}  '
                     f'{str(r["human"]):5s}  {str(r["found_room"]):5s} '
                     f'{r["time_to_find"]:8.1f} {pred:>7s}  {b}')
    th = summary['theorem1']
    lines.append(f'rounds {summary["rounds"]}, mean time to find '
                 f'{_f(summary["mean_time_to_find"])} s, switches {summary["switches"]}, '
                 f'violations {summary["violations"]["total"]}')
    rc = summary.get('robot_contract') or {}
    if rc:
        lines.append(f'robot contract: {rc["breaches"]} breaches, {rc["reanchors"]} '
                     f're-anchors ({rc["recovery_switches"]} recovery switches), '
                     f'{rc["alarms"]} alarms, {rc["recoveries"]} recoveries, '
                     f'{rc["rejected_readings"]} rejected battery readings')
    lines.append(f'Theorem 1 over {th["rounds_with_bounds"]} bounded rounds: mean '
                 f'[{_f(th["mean_lower"])}, {_f(th["mean_upper"])}] ∋ C*(p) mean '
                 f'{_f(th["mean_optimum"])}; achieved {_f(th["mean_achieved"])} s')
    return '\n'.join(lines)


def _f(v) -> str:
    return '–' if v is None else f'{v:.1f}'
