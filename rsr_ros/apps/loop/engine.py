"""The in-process closed loop: simulator core + belief core + mission runtime, no ROS.

Deterministic: one seed fixes the run, so it is the tool for comparing policies on the same
human placements (paper §V-A/§V-B style) and for fast tests.  The data flow and its order
are sim_node's: each physics step, then the look observations of that step (the belief filter
updates and its new p reaches the runtime right after), then every ``publish_period`` of
simulated time the pose and battery reading; a new room goal from the runtime is handed to
the simulator as sim_node does (nearest waypoint of the goal position).  The simulator is
sim_node's too (``config/sim_node.yaml``: the planner navigator, its time step), so the
engine runs the loop ``rsr demo`` runs over ROS, less the processes.

The policies (switching, fixed, resynth, library, oracle) are ``rsr_ros.apps.loop.policies``.
The library policy's runtime holds (deterministic mode) at the legal switching point a
requested ρ_p is due at: the engine then blocks on ``wait_library`` until the worker process
answers, so its decisions do not depend on how fast the worker is.  At every round's start
the engine feeds the filter's forecast (the c beliefs the next round can start from).  The
human's room per round is drawn by the simulator's own human generator, which draws once
per round whatever the robot does, and the k-th look into room j in round r reads the
seed's common random number u[r, j, k] (``rsr_ros.sim.sensing.LookDraws``): placements and
miss draws are a function of (seed, schedule) only, so every policy — and the
multi-process ROS run on the same seed — meets the same human with the same luck.
``LoopResult.humans`` and ``LoopResult.looks`` make that checkable.

Each strategy played gets its cost row C(ρ, e_j) (``domain.costs``: expected times with
sensing misses) and its worst-case row W(ρ, e_j) (``domain.worst_costs``: the longest round
the environment assumption allows); the liveness bound of a round and the stall limit that
ends a run read W, so a round with the misses the game allows is never a violation.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import os
import time

import numpy as np
import yaml

from rsr_ros.apps.loop import policies
from rsr_ros.apps.loop import rounds as rounds_mod
from rsr_ros.domains.config import config_dir as default_dir

#: Policies of the comparison, in table order (``policies.POLICIES``).
POLICIES = policies.POLICIES
#: Simulated seconds between pose/battery readings (sim_node's publish_rate 20 Hz).
PUBLISH_PERIOD = 0.05
#: The simulated sensor misses a present human as often as the domain's game assumes
#: (``sensing.missed_detection``: 0 for the paper's config, 0.2 for the robust one the demo
#: runs, docs/service_robot.md "Sensing misses") and never sees an absent one (the game has
#: no false alarms: a report `seen` ends the round).
DEMO_FALSE_ALARM = 0.0
#: The domain ``rsr demo`` runs: misses, a battery reserve and idle drain in the game.
DEMO_DOMAIN = 'service_robot_robust'
#: A run stops (liveness violation) when a round takes longer than this factor times the
#: worst-case time to find of the strategies played so far, max W(ρ, e_j)
#: (``ServiceRobot.worst_costs``), plus STALL_SLACK_S.
STALL_FACTOR = 2.0
STALL_SLACK_S = 60.0


def node_params(node: str, config_dir: str | None = None) -> dict:
    """``ros__parameters`` of ``config/<node>.yaml`` (the same files the ROS nodes load)."""
    path = os.path.join(config_dir or default_dir(), f'{node}.yaml')
    with open(path, encoding='utf-8') as handle:
        data = yaml.safe_load(handle) or {}
    for value in data.values():
        if isinstance(value, dict) and 'ros__parameters' in value:
            return dict(value['ros__parameters'])
    return {}


def make_filter(domain, config_dir: str | None = None):
    """belief_node's filter (``config/belief_node.yaml``) with the domain's miss model."""
    from rsr_ros.runtime.belief import BeliefFilter
    params = node_params('belief_node', config_dir)
    missed = domain.sensing.missed       # the game's miss model, when it has one
    return BeliefFilter(labels=tuple(domain.labels),
                        p_detect=1.0 - missed if missed else params.get('p_detect', 0.95),
                        p_false_alarm=params.get('p_false_alarm', 0.02),
                        forgetting=params.get('forgetting', 0.9),
                        pseudo_count=params.get('pseudo_count', 0.1))


@dataclass
class LoopResult:
    """Everything one in-process run produced (JSON-able via :meth:`summary`)."""

    policy: str
    seed: int
    rounds: list
    violations: rounds_mod.Violations
    inputs: list = field(default_factory=list)        # (kind, t, *args) as fed to the runtime
    trace: list = field(default_factory=list)         # (input index, decisions it caused)
    decisions: list = field(default_factory=list)     # Decision.as_dict(), in order
    observations: list = field(default_factory=list)  # (t, room, seen)
    humans: list = field(default_factory=list)        # true room per round
    truths: list = field(default_factory=list)        # (t, room) when the human moved
    beliefs: list = field(default_factory=list)       # (t, p)
    round_beliefs: list = field(default_factory=list)  # p at each round's start, by round
    looks: list = field(default_factory=list)         # (sim round, room, seen) per look
    strategies: list = field(default_factory=list)    # describe() per strategy index
    navigation: str = ''                              # the simulator's navigator
    synthesis_cpu_s: float = 0.0                      # CPU s the policy spent synthesizing
    syntheses: int = 0
    library: list = field(default_factory=list)       # (t, library message), library policy
    library_stats: dict | None = None                 # RuntimeLibrary.stats() at the end
    known_optima: dict = field(default_factory=dict)  # p_key -> C*(p) resynth computed
    exact_optima: dict = field(default_factory=dict)  # the same by exact p (tuple)
    sim_time: float = 0.0
    wall_time: float = 0.0
    cpu_time: float = 0.0                             # CPU s of the run (its process)
    steps: int = 0

    @property
    def times_to_find(self) -> list[float]:
        return [r.time_to_find for r in rounds_mod.completed(self.rounds)]

    @property
    def mean_time_to_find(self) -> float:
        t = self.times_to_find
        return float(np.mean(t)) if t else float('nan')

    def summary(self) -> dict:
        """JSON-able: per completed round its time to find, the belief p_t at its start and
        C(ρ_played, p_t) (``expected``, for the expected gap), and the run's totals."""
        done = rounds_mod.completed(self.rounds)
        return {'policy': self.policy, 'seed': self.seed, 'rounds': len(done),
                'mean_time_to_find': self.mean_time_to_find,
                'times_to_find': self.times_to_find,
                'round_beliefs': [r.p for r in done], 'expected': [r.expected for r in done],
                'switches': sum(1 for d in self.decisions if d['switched']),
                'violations': self.violations.as_dict(), 'humans': self.humans,
                'navigation': self.navigation, 'synthesis_cpu_s': self.synthesis_cpu_s,
                'syntheses': self.syntheses, 'library': self.library_stats,
                'strategies_added': (self.library_stats or {}).get('strategies_added'),
                'library_size_max': (self.library_stats or {}).get('library_size_max'),
                'known_optima': [[list(k), v] for k, v in self.known_optima.items()],
                'sim_time': self.sim_time,
                'wall_time': self.wall_time, 'cpu_time': self.cpu_time, 'steps': self.steps,
                'real_time_factor': self.sim_time / self.wall_time if self.wall_time else None}


class Engine:
    """One policy on one seed; ``run()`` returns a :class:`LoopResult`.  ``library``: the
    library policy's :class:`~rsr_ros.runtime.library.LibrarySettings` (tests: a cap, a
    worker delay)."""

    def __init__(self, policy: str = 'switching', seed: int = 1, rounds: int = 30, *,
                 domain=None, bundle=None, config_dir: str | None = None,
                 sim_overrides: dict | None = None, publish_period: float = PUBLISH_PERIOD,
                 library=None):
        from rsr_ros.bundle import format as bundles
        from rsr_ros.domains.service_robot import ServiceRobot
        from rsr_ros.errors import UsageError
        policies.check(policy)
        if rounds < 1:
            raise UsageError(f'rounds must be >= 1, got {rounds}')
        self.policy, self.seed, self.target = policy, int(seed), int(rounds)
        self.fed = policy in policies.BELIEF_FED
        self.library = policy in policies.LIBRARY_POLICIES
        if library is not None and not self.library:
            raise UsageError(f'library settings given to policy {policy!r}: only '
                             f'{", ".join(policies.LIBRARY_POLICIES)} runs the library')
        self.library_settings = library or policies.LIBRARY
        self.domain = domain or ServiceRobot.from_config(
            None if config_dir is None else os.path.join(config_dir, 'service_robot.yaml'))
        self.bundle = bundle or bundles.load(bundles.default_path(self.domain.name))
        self.config_dir = config_dir
        sensor = {'missed_detection': float(self.domain.sensing.missed),
                  'false_alarm': DEMO_FALSE_ALARM}
        self.sim_overrides = {**sensor, **(sim_overrides or {})}
        self.period = float(publish_period)

    # -- set-up ----------------------------------------------------------------------------
    def _make_sim(self):
        from rsr_ros.sim.config import SimConfig
        from rsr_ros.sim.simulation import Simulation
        params = node_params('sim_node', self.config_dir)
        # sim_node's navigator and rates (config/sim_node.yaml): the ROS loop's, by default
        cfg = SimConfig.load(self.domain.config_path, time_step=params.get('time_step', 0.02),
                             navigation=params.get('navigation_mode', 'planner'),
                             scan_rate=params.get('scan_rate', 0.0))
        overrides = dict(self.sim_overrides)
        sched = overrides.pop('schedule', params.get('schedule') or None)
        cfg = cfg.with_sim(**overrides, **({'schedule': sched} if sched else {}))
        return Simulation(cfg, self.seed)

    def _make_filter(self):
        params = node_params('belief_node', self.config_dir)
        rate = float(params.get('publish_rate', 1.0))
        # belief_node republishes p at publish_rate (sim time); without it the runtime's
        # belief_timeout would expire between sightings.  Only belief-fed policies use p.
        self.belief_period = 1.0 / rate if rate > 0 and self.fed else 0.0
        return make_filter(self.domain, self.config_dir)

    def _make_runtime(self):
        """The mission runtime on the bundle.  A policy fed no belief keeps its active
        strategy (θ's "no belief" rule), which it replaces at every round start
        (policies.RoundStrategies).  The library policy's runtime runs the ``library``
        settings (default ``policies.LIBRARY``; its synthesis worker starts now)."""
        from rsr_ros.runtime.mission import MissionRuntime
        if self.library:
            return MissionRuntime(self.bundle, self.domain, library=self.library_settings)
        return MissionRuntime(self.bundle, self.domain)

    # -- the loop ----------------------------------------------------------------------------
    def run(self, progress=None) -> LoopResult:
        """The loop until ``rounds`` sightings; ``progress(found, rounds, sim_seconds)`` is
        called at each (rsr_ros.apps.progress)."""
        from rsr_ros.sim.human import distribution
        wall0, cpu0 = time.perf_counter(), time.process_time()
        dom = self.domain
        sim, filt, rt = self._make_sim(), self._make_filter(), self._make_runtime()
        res = LoopResult(self.policy, self.seed, [], rounds_mod.Violations())
        res.navigation = sim.config.sim.navigation
        labels, start_state, k_misses = filt.labels, dom.round_start, dom.sensing.max_misses
        choose = None if self.fed else policies.RoundStrategies(
            self.policy, dom, lambda k: distribution(sim.config.sim.schedule, k))
        costs = [np.asarray(self.bundle.C)] if self.fed else []
        worst = [np.array([dom.worst_costs(s) for s in rt.strategies])] if self.fed else []
        stall = STALL_FACTOR * float(np.max(worst)) + STALL_SLACK_S if worst else 0.0
        descr = [s.get('describe', '') for s in self.bundle['strategies']] if self.fed else []
        decisions = [rt.start]      # seq 0: the runtime's own start record
        inputs, trace = res.inputs, res.trace
        round_t0 = 0.0              # the stall clock: the round start, or its last breach

        def feed(kind, t, *args):
            nonlocal round_t0
            inputs.append((kind, round(t, 9), *args))
            update = rt.feed(kind, t, *args)
            new = update.decisions
            if rt.holding or update.library:
                new = new + library_outcomes(t, update)
            trace.append((len(inputs) - 1, len(new)))
            if new:
                decisions.extend(new)
                if any(d.g_next == start_state for d in new):
                    round_t0 = max(round_t0, new[-1].time)
            return new

        rows: dict = {}         # id(strategy) -> its cost row, worst row, description

        def restart():          # the policy's strategy for the round starting now
            nonlocal stall
            # the simulator's round the strategy plays: the runtime may see the dock (its
            # arrival tolerance) a few steps before the simulator ends the round there (then
            # the sim is still in the last round, found), and after a round that broke the
            # miss assumption the game may return to its start state, docked and full, while
            # the human is still unfound (then the sim's round goes on: same true p)
            strategy = choose(sim.round + 1 if sim.found else sim.round, filt.p)
            if id(strategy) not in rows:    # choose keeps its strategies: ids stay theirs
                rows[id(strategy)] = (dom.costs(strategy), dom.worst_costs(strategy),
                                      dom.describe(strategy))
            row, worst_row, text = rows[id(strategy)]
            costs.append(row)
            worst.append(worst_row)
            stall = max(stall, STALL_FACTOR * float(worst[-1].max()) + STALL_SLACK_S)
            descr.append(text)
            decisions.append(rt.use_strategy(strategy))

        def library_outcomes(t, update):
            """A hold released (the worker answered; its time limit bounds the wait) and
            the library messages logged; the decisions the release took."""
            nonlocal stall
            more = rt.wait_library() if rt.holding else None
            if rt.holding:
                raise RuntimeError(f'the strategy library still holds at t = {t:.2f} s: '
                                   f'{rt.waiting}')
            messages = list(update.library) + (list(more.library) if more else [])
            for m in messages:
                res.library.append((round(t, 9), m))
                if m.get('event') == 'adopted' and m.get('worst') is not None:
                    stall = max(stall, STALL_FACTOR * max(m['worst']) + STALL_SLACK_S)
            return tuple(more.decisions) if more else ()

        def publish_belief(t):
            feed('belief', t, [float(v) for v in filt.p], list(labels))
            if self.library:    # the c beliefs the next round can start from
                feed('forecast', t, filt.forecast().tolist(), list(labels))

        try:
            res.humans.append(sim.human_room)
            t = sim.time
            res.truths.append((t, sim.human_room))
            res.beliefs.append((t, filt.p.tolist()))
            res.round_beliefs.append(filt.p.tolist())
            feed('battery', t, float(sim.battery.percent))
            feed('pose', t, sim.pose.x, sim.pose.y)
            if self.fed:
                publish_belief(t)
            else:
                restart()
            found, goal, next_publish = 0, None, t + self.period
            next_belief = t + (self.belief_period or 0.0)
            misses: dict = {}       # (sim round, room) -> not-seen looks at the human
            seen_obs = 0
            observations = sim.observations
            while found < self.target:
                if rt.goal.node != goal:
                    goal = rt.goal.node
                    sim.set_goal(sim.goal_from_xy([rt.goal.x, rt.goal.y]))
                sim.step()
                t = sim.time
                while seen_obs < len(observations):
                    obs = observations[seen_obs]
                    seen_obs += 1
                    if obs.room not in labels:
                        continue
                    seen = bool(obs.seen)
                    res.observations.append((t, obs.room, seen))
                    res.looks.append((obs.round_index, obs.room, seen))
                    if not seen and obs.room == obs.human_room:
                        key = (obs.round_index, obs.room)
                        misses[key] = misses.get(key, 0) + 1
                        if misses[key] > k_misses:
                            round_t0 = t    # outside the assumption: the stall clock restarts
                    feed('observation', t, obs.room, seen)
                    filt.observe(obs.room, seen)
                    if seen:
                        found += 1
                        if progress:
                            progress(found, self.target, t)
                        filt.end_round(obs.room)
                        res.beliefs.append((t, filt.p.tolist()))
                        res.round_beliefs.append(filt.p.tolist())
                        if self.fed:
                            publish_belief(t)
                if self.belief_period and t + 1e-9 >= next_belief:
                    next_belief = t + self.belief_period    # belief_node's periodic p
                    publish_belief(t)
                if len(res.humans) <= sim.round:       # the sim's round ended
                    res.humans.append(sim.human_room)
                    res.truths.append((t, sim.human_room))
                if t + 1e-9 >= next_publish:
                    next_publish = t + self.period
                    pose = sim.pose
                    new = feed('pose', t, pose.x, pose.y)
                    new = new + feed('battery', t, float(sim.battery.percent))
                    if not self.fed and any(d.g_next == start_state for d in new):
                        if new[-1].g_next != start_state:
                            raise RuntimeError('runtime stepped past the round start in one '
                                               'input; cannot restart the policy there')
                        restart()
                if sim.battery.empty_at is not None or t - round_t0 > stall:
                    break       # violated: counted below from the records
        finally:
            sim.close()
            if self.library:
                res.library_stats = rt.library.stats()
                rt.close()
        res.steps = sim.steps
        res.sim_time, res.wall_time = sim.time, time.perf_counter() - wall0
        res.cpu_time = time.process_time() - cpu0
        if choose is not None:
            res.synthesis_cpu_s, res.syntheses = choose.cpu_seconds, choose.syntheses
            res.known_optima, res.exact_optima = dict(choose.optima), dict(choose.exact)
        if res.library_stats is not None:       # the worker process's CPU, per synthesis
            res.synthesis_cpu_s = res.library_stats['synthesis_cpu_seconds']
            res.syntheses = res.library_stats['requests']
        res.decisions = [d.as_dict() for d in decisions]
        res.strategies = descr
        cost_rows, worst_rows = np.vstack(costs), np.vstack(worst)
        eps = self.bundle.get('epsilon') if self.fed else None
        members = rt.switcher.chooser.members if self.fed else None
        row_of = None
        if not self.fed:        # restart k (round k) has cost row k
            row_of = lambda k, active: min(k, len(costs) - 1)   # noqa: E731
        played = res.decisions
        if self.library:
            played, cost_rows, worst_rows, res.strategies = self._by_id(rt.library, worst[0], res)
            members = None      # the set changed during the run: no Theorem-1 row per round
        res.rounds = rounds_mod.split_rounds(
            played, res.observations, res.truths, start_state, cost_rows,
            dom.labels, members, eps, row_of=row_of, worst=worst_rows,
            max_misses=k_misses, beliefs=res.round_beliefs)
        poses = [(i[1], i[2], i[3]) for i in res.inputs if i[0] == 'pose']
        battery = [(i[1], i[2]) for i in res.inputs if i[0] == 'battery']
        res.violations = rounds_mod.violations(res.rounds, battery, poses,
                                               dom.floorplan.region_of, res.sim_time)
        return res

    def _by_id(self, library, offline_worst, res):
        """The library run's decisions with ``active`` the index of the strategy's id among
        every strategy held during the run (eviction shifts the set's indices), and the cost
        rows, worst-case rows and descriptions in that order."""
        from rsr_ros.core.library import short_id
        ids = list(library.rows)            # the offline candidates first, then as adopted
        where = {sid: k for k, sid in enumerate(ids)}
        costs = np.vstack([library.rows[sid][0] for sid in ids])
        worst = np.vstack([offline_worst[k] if library.rows[sid][1] is None
                           else library.rows[sid][1] for k, sid in enumerate(ids)])
        learned = {short_id(m['id']): m['strategy'].get('describe', '')
                   for _, m in res.library if m.get('event') == 'adopted'}
        descr = [s.get('describe', '') for s in self.bundle['strategies']]
        descr += [learned.get(sid, '') for sid in ids[len(descr):]]
        played = [{**d, 'active': where[d['library']['to_id']]} for d in res.decisions]
        return played, costs, worst, descr


def compare(seed: int = 1, rounds: int = 30, which=POLICIES, **kw) -> dict:
    """Run each policy of ``which`` on the same seed (same human placements and miss
    draws), one after the other; results by policy."""
    out = {}
    for policy in which:
        out[policy] = Engine(policy, seed, rounds, **kw).run()
    humans = {p: r.humans[:rounds] for p, r in out.items()}
    first = next(iter(humans.values()))
    for p, h in humans.items():
        if h != first:
            raise RuntimeError(f'policy {p} met different human placements {h} vs {first}')
    return out
