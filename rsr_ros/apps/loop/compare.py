"""``rsr demo``'s closed loop: the ROS multi-process run (or the in-process engine), its
report from the MCAP, and the comparison of the policies (``rsr_ros.apps.loop.policies``:
switching / fixed / re-synthesis / library / oracle) on one seed, with their expected gaps to
C*.

Modules: ``rsr_ros.apps.loop.engine`` (in-process, deterministic), ``rsr_ros.apps.loop.launcher``
(processes), ``rsr_ros.apps.loop.record`` (in-process run → MCAP), ``rsr_ros.apps.plots.report``.
"""
from __future__ import annotations

from collections.abc import Mapping
import json
import os
import threading
import time

from rsr_ros import domains
from rsr_ros.apps import executor, progress
from rsr_ros.apps.console import console
from rsr_ros.apps.loop import engine as eng
from rsr_ros.apps.loop import launcher, policies
from rsr_ros.apps.loop.record import write_run
from rsr_ros.apps.plots import report
from rsr_ros.bundle import format as bundles

#: Labels of the comparison table.
POLICY_NAMES = policies.LABELS
#: The order the comparison hands its runs to the worker processes: longest first (the
#: uninformed strategy searches longest; the library waits for its syntheses), so the
#: processes finish close together.
RUN_ORDER = ('fixed', 'library', 'resynth', 'switching', 'oracle')
#: Two loops' times of one round are the same round played alike within this (s): the
#: simulated clock's step and the readings' period apart.
ROUND_MATCH_S = 0.5


def run_id(seed: int) -> str:
    return time.strftime('%Y%m%d-%H%M%S') + f'-s{seed}'


def run_loop(folder: str, rounds: int, seed: int, in_process: bool = False,
             rtf: float | None = None, sim: dict | None = None) -> dict:
    """Run the loop into ``folder/run.mcap``; returns what the launcher / engine says.
    ``sim``: extra sim_node parameters (injected navigation failures, ROS loop only)."""
    if in_process:
        with progress.Progress('closed loop', rounds) as bar:
            result = eng.Engine('switching', seed, rounds,
                                domain=domains.get(eng.DEMO_DOMAIN)).run(progress=bar)
        os.makedirs(folder, exist_ok=True)
        mcap = write_run(result, os.path.join(folder, 'run.mcap'))
        return {'mcap': mcap, 'wall_time': result.wall_time, 'mode': 'in-process'}
    game = launcher.game_params(domains.get(eng.DEMO_DOMAIN), library=True)
    game['sim_node'] = {**game['sim_node'], **(sim or {})}
    with progress.Progress('closed loop', rounds) as bar:
        info = launcher.run(folder, rounds, seed, rtf, progress=bar,   # rtf None: lock-step
                            game=game)
    info['mode'] = 'ros'
    return info


def demo_engine(policy: str, seed: int, rounds: int) -> eng.Engine:
    """The in-process engine of the demo's domain and bundle for one policy."""
    domain = domains.get(eng.DEMO_DOMAIN)
    return eng.Engine(policy, seed, rounds, domain=domain,
                      bundle=bundles.load(bundles.default_path(domain.name)))


def preload() -> None:
    """Build in this process what every run needs — the demo's domain and its game-state
    index, the simulator's and the filter's modules — so that the forked workers inherit
    them (~9 s each otherwise: the index decodes 10⁵ states, scipy.stats loads)."""
    from rsr_ros.runtime import belief  # noqa: F401  (imports scipy.stats through filterpy)
    from rsr_ros.sim import simulation  # noqa: F401  (pybullet)
    demo_engine('switching', 0, 1)._make_runtime()      # StateIndex.of(domain), cached


#: The key under which a worker's summary brings its C*(p) by exact p (taken out again by
#: :meth:`Comparison.wait`: the results are the summaries).
EXACT_OPTIMA = '_exact_optima'


def _one(args):
    policy, seed, rounds = args
    r = demo_engine(policy, seed, rounds).run(progress=progress.report(policy))
    return policy, {**r.summary(), EXACT_OPTIMA: list(r.exact_optima.items())}


def compare(seed: int, rounds: int, workers: int | None = None,
            which=policies.POLICIES) -> dict:
    """The policies ``which`` on the same seed (same human placements and miss draws), in
    parallel processes; each summary gains its expected gap and ratio to the oracle."""
    return Comparison(seed, rounds, workers, which).wait()


class Comparison:
    """:func:`compare` started: its worker processes are forked when it is made (one per
    CPU, at most one per policy), and ``wait()`` gives the results.  ``rsr demo`` makes it
    before its ROS loop and waits in a thread while the loop runs: the lock-stepped loop's
    processes mostly wait on each other, so the comparison uses what they leave of the
    cores.  With one worker nothing runs until ``wait()`` (in the calling thread)."""

    def __init__(self, seed: int, rounds: int, workers: int | None = None,
                 which=policies.POLICIES):
        self.which, self.rounds = tuple(which), rounds
        self.workers = workers or min(len(self.which), os.cpu_count() or 1)
        order = [p for p in RUN_ORDER if p in which] + [p for p in which if p not in RUN_ORDER]
        self.jobs = [(p, seed, rounds) for p in order]
        self.bar = progress.Progress('comparison', rounds * len(self.jobs))
        self.batch = None
        #: C*(p) the policies computed, by exact p (tuple of floats), once ``wait()`` ran:
        #: the loop's report reuses them (``report.analyse``'s ``known_optima``)
        self.exact_optima: dict = {}
        if self.workers > 1:
            try:
                preload()
                self.batch = executor.Batch(_one, self.jobs, min(self.workers, len(self.jobs)),
                                            progress=self.bar)
            except BaseException:
                self.bar.close()
                raise

    def cancel(self) -> None:
        """Stop the running policies (the loop failed: nobody will wait for them)."""
        if self.batch is not None:
            self.batch.cancel()
        self.bar.close()

    @property
    def background(self) -> bool:
        """Whether the policies are running already (in worker processes)."""
        return self.batch is not None

    def wait(self) -> dict:
        """Every policy's summary, with expected gaps and ratios to the oracle."""
        with self.bar:
            if self.batch is not None:
                ran = self.batch.wait()
            else:
                ran = executor.run(_one, self.jobs, jobs=1, progress=self.bar).results
        done = dict(ran)
        out = {p: done[p] for p in self.which}
        for s in out.values():
            self.exact_optima.update(dict(s.pop(EXACT_OPTIMA, ())))
        # a policy that stops early (a stall or a violation ends its run) met fewer rounds:
        # the placements must agree on the rounds every policy played (the table says how
        # many)
        common = min(len(s['humans'][:self.rounds]) for s in out.values())
        humans = {tuple(s['humans'][:common]) for s in out.values()}
        if len(humans) != 1:
            raise RuntimeError(f'policies met different human placements: {humans}')
        policies.add_gaps(out, domains.get(eng.DEMO_DOMAIN))
        return out


def comparison_table(results: dict) -> str:
    """One line per policy: rounds, realised mean time to find, its ratio to the oracle's,
    the expected gap to C*(p_t), switches, strategies added to the library and the most
    held at once (library policy), synthesis CPU, violations, assumption breaches, the run's
    CPU and wall time."""
    lines = [f'{"policy":36s} {"rounds":>6s} {"mean find (s)":>13s} {"/ oracle":>8s} '
             f'{"exp. gap":>8s} {"switches":>8s} {"added":>5s} {"held":>4s} '
             f'{"synth (s)":>9s} {"violations":>10s} {"breaches":>8s} {"cpu (s)":>7s} '
             f'{"wall (s)":>8s}']

    def count(v):
        return '–' if v is None else f'{v:d}'
    for policy, s in results.items():
        ratio = s.get('ratio_to_oracle')
        gap = s.get('expected_gap')
        gap = None if gap is None else round(gap, 4) + 0.0      # no '-0.0000'
        lines.append(f'{POLICY_NAMES.get(policy, policy):36s} {s["rounds"]:6d} '
                     f'{s["mean_time_to_find"]:13.2f} '
                     f'{"–" if ratio is None else f"{ratio:.3f}":>8s} '
                     f'{"–" if gap is None else f"{gap:.4f}":>8s} {s["switches"]:8d} '
                     f'{count(s.get("strategies_added")):>5s} '
                     f'{count(s.get("library_size_max")):>4s} '
                     f'{s["synthesis_cpu_s"]:9.1f} {s["violations"]["total"]:10d} '
                     f'{s["violations"]["assumption_breaches"]:8d} {s["cpu_time"]:7.1f} '
                     f'{s["wall_time"]:8.1f}')
    return '\n'.join(lines)


def nav_faults(args) -> dict:
    """sim_node's injected navigation failures from ``--fail-abort/--fail-detour/--fail-stall``
    (per goal probabilities; the ROS loop's planner navigator only)."""
    from rsr_ros.errors import UsageError
    out = {}
    for key in ('fail_abort', 'fail_detour', 'fail_stall'):
        p = getattr(args, key, None)
        if p is None:
            continue
        if not 0.0 <= p <= 1.0:
            raise UsageError(f'--{key.replace("_", "-")} must be a probability in [0, 1], '
                             f'got {p}')
        out[key] = float(p)
    if out and args.in_process:
        raise UsageError('--fail-abort/--fail-detour/--fail-stall need the ROS loop (its '
                         "sim_node's planner navigator injects them), not --in-process")
    return out


class AfterReplay(Mapping):
    """C*(p) by exact p from ``wait()``, called on the first look: the report's replay
    runs before it, beside the comparison's last rounds."""

    def __init__(self, wait):
        self._wait, self._optima = wait, None

    def optima(self) -> dict:
        """The optima (waits once)."""
        if self._optima is None:
            self._optima = self._wait()
        return self._optima

    def __getitem__(self, p):
        return self.optima()[p]

    def __iter__(self):
        return iter(self.optima())

    def __len__(self) -> int:
        return len(self.optima())


def run_demo(args) -> int:
    """The demo: loop + report, and the comparison; exit 1 on a divergence or violation."""
    code = 0
    folder = os.path.join(args.runs_dir, getattr(args, 'run_id', None) or run_id(args.seed))
    extra = {'seed': args.seed}
    if args.only != 'compare':
        mode = 'in-process engine' if args.in_process else 'ROS processes'
        faults = nav_faults(args)
        # the comparison first: its workers fork before the loop starts anything, and run
        # beside the loop, whose lock-stepped processes leave most of a core idle
        cmp = Comparison(args.seed, args.rounds) if args.only != 'loop' else None
        waiting = _waiting(cmp) if cmp is not None and cmp.background else None
        console.print(f'[bold]closed loop[/] ({mode}): {args.rounds} rounds, seed '
                      f'{args.seed} → {folder}' + (' (the comparison runs beside it)'
                                                   if waiting else ''))
        if faults:
            console.print('injected navigation failures (sim_node, planner mode): ' +
                          ', '.join(f'{k} {v:g}' for k, v in faults.items()))
        try:        # a failure here stops the comparison too: nobody would wait for it
            info = run_loop(folder, args.rounds, args.seed, args.in_process, args.rtf,
                            faults)
            extra['nav_faults'] = faults
            console.print(f'loop finished in {info["wall_time"]:.1f} s wall; replaying the '
                          'log')
            known = None
            if cmp is not None:     # the report reuses its C*(p) (resynth's): waited for
                def finish():       # after the replay, which runs beside its last rounds
                    extra['comparison'] = waiting() if waiting else cmp.wait()
                    return cmp.exact_optima
                known = AfterReplay(finish)
            # the plain `rsr replay LOG`: the runtime its start record names
            # (replay.runtime_for)
            summary = report.analyse(info['mcap'], known_optima=known)
            if known is not None:
                known.optima()      # the comparison, if the report did not ask for it
            extra['loop'] = {k: v for k, v in info.items() if k != 'mcap'}
        except BaseException:
            if cmp is not None:
                cmp.cancel()
            raise
        js, png = report.write(summary, folder, extra)
        print(report.table(summary))
        console.print(f'wrote {info["mcap"]}, {js}, {png}')
        if not summary['replay']['ok']:
            console.print(f'replay diverged: {summary["replay"]["divergence"]}')
            code = 1
        if summary['violations']['total']:
            console.print(f'mission violations: {summary["violations"]["details"]}')
            code = 1
    else:
        extra['comparison'] = compare(args.seed, args.rounds)
        os.makedirs(folder, exist_ok=True)
        with open(os.path.join(folder, 'comparison.json'), 'w', encoding='utf-8') as f:
            json.dump(extra, f, indent=1)
    if 'comparison' in extra:
        console.print(f'[bold]comparison[/] (in-process, seed {args.seed}, same human '
                      'placements and miss draws):')
        print(comparison_table(extra['comparison']))
        for policy, s in extra['comparison'].items():
            if s['violations']['assumption_breaches']:      # reported, not a failure
                breaches = '; '.join(s['violations']['breach_details'])
                console.print(f"{policy}: the environment broke the game's assumption (not a "
                              f'violation): {breaches}')
            if s['violations']['total']:
                console.print(f'{policy}: violations: {s["violations"]["details"]}')
                code = 1
        if 'loop' in extra:
            # the ROS loop runs the library (run_loop), the in-process loop switching
            policy = 'library' if extra['loop'].get('mode') == 'ros' else 'switching'
            print(loops_line(summary, extra['comparison'], policy))
    return code


def _waiting(cmp: Comparison):
    """``cmp.wait()`` in a thread from now on; the returned call joins it and gives the
    results (or raises the comparison's error) — the thread only collects what the worker
    processes send."""
    box = {}

    def collect():
        try:
            box['out'] = cmp.wait()
        except BaseException as exc:          # re-raised in the caller's thread
            box['error'] = exc
    thread = threading.Thread(target=collect, name='comparison', daemon=True)
    thread.start()

    def join() -> dict:
        thread.join()
        if 'error' in box:
            raise box['error']
        return box['out']
    return join


def loops_line(loop: dict, comparison: dict, policy: str = 'switching') -> str:
    """How close the loop's mean time to find is to the in-process run of the ``policy`` it
    played on the same seed (same navigator, humans and miss draws: they differ only where
    the processes' timing moved a decision, see docs/demo.md)."""
    ros, inproc = loop.get('mean_time_to_find'), comparison.get(policy, {})
    if ros is None or not inproc:
        return f'loops: no {policy} run to compare the loop with'
    rounds = min(loop['rounds'], inproc['rounds'])
    a, b = loop['times_to_find'][:rounds], inproc['times_to_find'][:rounds]
    same = sum(1 for x, y in zip(a, b) if abs(x - y) <= ROUND_MATCH_S)
    mean = inproc['mean_time_to_find']
    return (f'loops: ROS {ros:.1f} s vs in-process {policy} {mean:.1f} s mean '
            f'time to find ({100 * (ros / mean - 1):+.1f} %); '
            f'{same} of {rounds} rounds within {ROUND_MATCH_S:g} s of each other')
