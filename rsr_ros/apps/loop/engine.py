"""The in-process closed loop: simulator core + belief core + mission runtime, no ROS.

Deterministic: one seed fixes the run, so it is the tool for comparing policies on the same
human placements (paper §V-A/§V-B style) and for fast tests.  The data flow and its order
are sim_node's: each physics step, then the look observations of that step (the belief filter
updates and its new p reaches the runtime right after), then every ``publish_period`` of
simulated time the pose and battery reading; a new room goal from the runtime is handed to
the simulator as sim_node does (nearest waypoint of the goal position).

Policies (all play from the same game state tracking, ``rsr_ros.runtime.mission.MissionRuntime``):

* ``switching`` — the bundle's strategies under θ/τ (§IV-B), belief from the filter;
* ``fixed`` — one uninformed strategy for the whole run: ``gr1.synthesize(game, spec)``, the
  GR(1) strategy the solver extracts without any cost (it ignores p);
* ``resynth`` — exact re-synthesis: ``domain.synthesize(p)`` for the current belief at every
  round start (§III's C*(p); the round start is in every winning region).

The human's room per round is drawn by the simulator's own human generator, which draws
once per round whatever the robot does: the placements are a function of (seed, schedule)
only, so every policy — and the multi-process ROS run on the same seed — meets the same
human.  ``LoopResult.humans`` makes that checkable.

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

from rsr_ros.apps.loop import rounds as rounds_mod
from rsr_ros.domains.config import config_dir as default_dir

#: Policies of the comparison, in table order.
POLICIES = ('switching', 'fixed', 'resynth')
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
    strategies: list = field(default_factory=list)    # describe() per strategy index
    sim_time: float = 0.0
    wall_time: float = 0.0
    steps: int = 0

    @property
    def times_to_find(self) -> list[float]:
        return [r.time_to_find for r in rounds_mod.completed(self.rounds)]

    @property
    def mean_time_to_find(self) -> float:
        t = self.times_to_find
        return float(np.mean(t)) if t else float('nan')

    def summary(self) -> dict:
        return {'policy': self.policy, 'seed': self.seed,
                'rounds': len(rounds_mod.completed(self.rounds)),
                'mean_time_to_find': self.mean_time_to_find,
                'times_to_find': self.times_to_find,
                'switches': sum(1 for d in self.decisions if d['switched']),
                'violations': self.violations.as_dict(), 'humans': self.humans,
                'sim_time': self.sim_time, 'wall_time': self.wall_time,
                'real_time_factor': self.sim_time / self.wall_time if self.wall_time else None}


class Engine:
    """One policy on one seed; ``run()`` returns a :class:`LoopResult`."""

    def __init__(self, policy: str = 'switching', seed: int = 1, rounds: int = 30, *,
                 domain=None, bundle=None, config_dir: str | None = None,
                 sim_overrides: dict | None = None, publish_period: float = PUBLISH_PERIOD):
        from rsr_ros.bundle import format as bundles
        from rsr_ros.domains.service_robot import ServiceRobot
        from rsr_ros.errors import UsageError
        if policy not in POLICIES:
            raise UsageError(f'policy {policy!r} is not one of {", ".join(POLICIES)}')
        if rounds < 1:
            raise UsageError(f'rounds must be >= 1, got {rounds}')
        self.policy, self.seed, self.target = policy, int(seed), int(rounds)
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
        cfg = SimConfig.load(self.domain.config_path, time_step=params.get('time_step', 0.02))
        sched = self.sim_overrides.pop('schedule', params.get('schedule') or None)
        cfg = cfg.with_sim(**self.sim_overrides, **({'schedule': sched} if sched else {}))
        return Simulation(cfg, self.seed)

    def _make_filter(self):
        params = node_params('belief_node', self.config_dir)
        rate = float(params.get('publish_rate', 1.0))
        # belief_node republishes p at publish_rate (sim time); without it the runtime's
        # belief_timeout would expire between sightings.  Only the switching policy uses p.
        self.belief_period = 1.0 / rate if rate > 0 and self.policy == 'switching' else 0.0
        return make_filter(self.domain, self.config_dir)

    def _make_runtime(self):
        from rsr_ros.core import gr1
        from rsr_ros.runtime.mission import MissionRuntime
        rt = MissionRuntime(self.bundle, self.domain)
        if self.policy != 'switching':
            # no belief is ever fed: θ keeps ρ1 (runtime "no belief" rule), and ρ1 is
            # replaced by the policy's strategy (fixed, or re-synthesized per round)
            rt.use_strategy(gr1.synthesize(self.domain.game, self.domain.spec))
        return rt

    # -- the loop ----------------------------------------------------------------------------
    def run(self, progress=None) -> LoopResult:
        """The loop until ``rounds`` sightings; ``progress(found, rounds, sim_seconds)`` is
        called at each (rsr_ros.apps.progress)."""
        wall0 = time.perf_counter()
        dom = self.domain
        sim, filt, rt = self._make_sim(), self._make_filter(), self._make_runtime()
        res = LoopResult(self.policy, self.seed, [], rounds_mod.Violations())
        costs = [np.asarray(self.bundle.C)] if self.policy == 'switching' else []
        worst = ([np.array([dom.worst_costs(s) for s in rt.strategies])]
                 if self.policy == 'switching' else [])
        stall = STALL_FACTOR * float(np.max(worst)) + STALL_SLACK_S if worst else 0.0
        descr = ([s.get('describe', '') for s in self.bundle['strategies']]
                 if self.policy == 'switching' else [])
        decisions = [rt.start]      # seq 0: the runtime's own start record

        def feed(kind, t, *args):
            res.inputs.append((kind, round(t, 9), *args))
            update = rt.feed(kind, t, *args)
            decisions.extend(update.decisions)
            res.trace.append((len(res.inputs) - 1, len(update.decisions)))
            return update

        def restart(p):        # re-synthesis (or the fixed strategy) at a round start
            nonlocal stall
            strategy = (dom.synthesize(p) if self.policy == 'resynth' else rt.strategies[0])
            costs.append(dom.costs(strategy))
            worst.append(dom.worst_costs(strategy))
            stall = max(stall, STALL_FACTOR * float(worst[-1].max()) + STALL_SLACK_S)
            descr.append(dom.describe(strategy))
            decisions.append(rt.use_strategy(strategy))

        try:
            res.humans.append(sim.human_room)
            t = sim.time
            res.truths.append((t, sim.human_room))
            feed('battery', t, float(sim.battery.percent))
            feed('pose', t, sim.pose.x, sim.pose.y)
            if self.policy == 'switching':
                feed('belief', t, [float(v) for v in filt.p], list(filt.labels))
                res.beliefs.append((t, filt.p.tolist()))
            else:
                restart(filt.p)
            found, goal, next_publish = 0, None, t + self.period
            next_belief = t + (self.belief_period or 0.0)
            round_t0 = 0.0
            while found < self.target:
                if rt.goal.node != goal:
                    goal = rt.goal.node
                    sim.set_goal(sim.goal_from_xy([rt.goal.x, rt.goal.y]))
                sim.step()
                res.steps += 1
                t = sim.time
                for obs in sim.pop_observations():
                    if obs.room not in filt.labels:
                        continue
                    res.observations.append((t, obs.room, bool(obs.seen)))
                    feed('observation', t, obs.room, bool(obs.seen))
                    filt.observe(obs.room, bool(obs.seen))
                    if obs.seen:
                        found += 1
                        if progress:
                            progress(found, self.target, t)
                        filt.end_round(obs.room)
                        res.beliefs.append((t, filt.p.tolist()))
                        if self.policy == 'switching':
                            feed('belief', t, [float(v) for v in filt.p], list(filt.labels))
                if self.belief_period and t + 1e-9 >= next_belief:
                    next_belief = t + self.belief_period    # belief_node's periodic p
                    feed('belief', t, [float(v) for v in filt.p], list(filt.labels))
                if len(res.humans) <= sim.round:       # the sim's round ended
                    res.humans.append(sim.human_room)
                    res.truths.append((t, sim.human_room))
                if t + 1e-9 >= next_publish:
                    next_publish = t + self.period
                    n = len(decisions)
                    feed('pose', t, sim.pose.x, sim.pose.y)
                    feed('battery', t, float(sim.battery.percent))
                    new = decisions[n:]
                    if self.policy != 'switching' and any(
                            d.g_next == dom.round_start for d in new):
                        if new[-1].g_next != dom.round_start:
                            raise RuntimeError('runtime stepped past the round start in one '
                                               'input; cannot restart the policy there')
                        restart(filt.p)
                if any(d.g_next == dom.round_start for d in decisions[-3:]):
                    round_t0 = max(round_t0, decisions[-1].time)
                if sim.battery.empty_at is not None or t - round_t0 > stall:
                    break       # violated: counted below from the records
        finally:
            sim.close()
        res.sim_time, res.wall_time = sim.time, time.perf_counter() - wall0
        res.decisions = [d.as_dict() for d in decisions]
        res.strategies = descr
        cost_rows = np.vstack(costs)
        eps = self.bundle.get('epsilon') if self.policy == 'switching' else None
        members = rt.switcher.chooser.members if self.policy == 'switching' else None
        row_of = None
        if self.policy != 'switching':      # restart k (round k) has cost row k
            row_of = lambda k, active: min(k, len(costs) - 1)   # noqa: E731
        res.rounds = rounds_mod.split_rounds(
            res.decisions, res.observations, res.truths, dom.round_start, cost_rows,
            dom.labels, members, eps, row_of=row_of, worst=np.vstack(worst))
        poses = [(i[1], i[2], i[3]) for i in res.inputs if i[0] == 'pose']
        battery = [(i[1], i[2]) for i in res.inputs if i[0] == 'battery']
        res.violations = rounds_mod.violations(res.rounds, battery, poses,
                                               dom.floorplan.region_of, res.sim_time)
        return res


def compare(seed: int = 1, rounds: int = 30, policies=POLICIES, **kw) -> dict:
    """Run each policy on the same seed (same human placements); results by policy."""
    out = {}
    for policy in policies:
        out[policy] = Engine(policy, seed, rounds, **kw).run()
    humans = {p: r.humans[:rounds] for p, r in out.items()}
    first = next(iter(humans.values()))
    for p, h in humans.items():
        if h != first:
            raise RuntimeError(f'policy {p} met different human placements {h} vs {first}')
    return out
