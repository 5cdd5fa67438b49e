"""Fault episodes: the mission runtime on a kinematic robot, one fault class injected, scored
against the simulator's truth; ``rsr campaign`` (``apps/commands/campaign.py``) runs them.

The closed loop of :mod:`rsr_ros.apps.loop.engine` — belief filter, mission runtime (θ/τ,
battery gate, abstraction monitor, re-anchor, recovery) — on the kinematic point robot of
:mod:`rsr_ros.sim.kinematic` instead of pybullet, with one fault class of
:mod:`rsr_ros.apps.loop.faults` injected per row.  Inputs reach the runtime as sim_node
and belief_node send them: pose and battery reading every PUBLISH_PERIOD s, the belief every
BELIEF_PERIOD s and after each sighting, looks on arrival.

What is measured against the truth (the simulator's, which the runtime never sees):

* **empty-battery events**: the true battery reaching 0 (must be 0: G battery > 0);
* **injected breaches**: a completed trip whose true battery is below the game's level of
  the arrival state by more than the monitor's tolerance, a trip slower than the monitor's
  progress limit, a trip farther from its waypoint path than its path tolerance — each
  computed from the truth and the floor plan, and counted **detected** when the runtime's
  monitor flagged a breach of that kind during the trip;
* finds, mean time to find (round start → sighting), re-anchors, alarms, recoveries,
  restores, rejected inputs — from the runtime.

A runtime that takes no decision for STALL_S, or a round longer than ROUND_CAP_S, ends its
episode as a stall; the longest round is reported (``longest_round``).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
import math
import time

import numpy as np

from rsr_ros.apps import executor
from rsr_ros.apps.loop import faults as faults_mod
from rsr_ros.apps.loop import rounds as rounds_mod
from rsr_ros.apps.loop.engine import make_filter, node_params
from rsr_ros.runtime import monitor as monitor_mod

#: Rounds per episode (one simulator, one seed; the schedule of sim_node.yaml restarts).
EPISODE_ROUNDS = 30
#: Simulated seconds between pose/battery readings and between beliefs (every pose input
#: also advances the runtime's clock, so no separate tick is fed).
PUBLISH_PERIOD, BELIEF_PERIOD = 0.5, 1.0
#: The runtime taking no decision for this long (sim s) is a stall (a deadlock: it waits
#: for something that never comes); so is a round longer than ROUND_CAP_S (a livelock).
#: The episode ends there.  A long round that keeps searching is not a stall: with misses
#: beyond the game's assumption (``missed_detection``) liveness is only probabilistic.
STALL_S, ROUND_CAP_S = 1800.0, 20000.0
#: Percent of margin beyond the monitor's tolerance before a low battery counts as an
#: injected breach (noise of the readings the monitor compares is below it).
TRUTH_MARGIN = 0.25
#: Seconds / metres of margin beyond the monitor's progress and path limits, likewise.
PROGRESS_MARGIN, PATH_MARGIN = 1.0, 0.1
#: The breach kinds checked against the truth.
KINDS = ('battery', 'progress', 'path')


@dataclass
class Row:
    """One fault class's result (summed over its episodes)."""

    fault: str
    rounds: int = 0                 # rounds to play (target)
    played: int = 0                 # rounds begun: completed, plus the one an episode ended in
    finds: int = 0
    empty_battery: int = 0
    stalls: int = 0
    injected: int = 0               # faults injected (readings, trips, beliefs, restarts)
    injected_breaches: dict = field(default_factory=lambda: dict.fromkeys(KINDS, 0))
    detected_breaches: dict = field(default_factory=lambda: dict.fromkeys(KINDS, 0))
    breaches: int = 0               # every breach the monitor flagged
    reanchors: int = 0
    alarms: int = 0
    recoveries: int = 0
    restores: int = 0
    rejected_readings: int = 0
    rejected_beliefs: int = 0
    miss_bound_exceeded: int = 0
    min_battery: float = 100.0      # lowest true battery (percent)
    longest_round: float = 0.0      # sim s from a round's start to its end (or the run's)
    times_to_find: list = field(default_factory=list)
    sim_seconds: float = 0.0

    @property
    def mean_time_to_find(self) -> float:
        return float(np.mean(self.times_to_find)) if self.times_to_find else float('nan')

    @property
    def undetected(self) -> int:
        return sum(self.injected_breaches[k] - self.detected_breaches[k] for k in KINDS)

    def add(self, other: 'Row') -> None:
        for k, v in asdict(other).items():
            if k == 'fault':
                continue
            if k == 'min_battery':
                self.min_battery = min(self.min_battery, v)
            elif k == 'longest_round':
                self.longest_round = max(self.longest_round, v)
            elif isinstance(v, dict):
                for kk, vv in v.items():
                    getattr(self, k)[kk] += vv
            else:
                setattr(self, k, getattr(self, k) + v)

    def summary(self) -> dict:
        d = asdict(self)
        d.pop('times_to_find')
        d['mean_time_to_find'] = round(self.mean_time_to_find, 3)
        d['undetected_breaches'] = self.undetected
        d['min_battery'] = round(self.min_battery, 3)
        d['longest_round'] = round(self.longest_round, 1)
        d['sim_seconds'] = round(self.sim_seconds, 1)
        return d


class Episode:
    """One simulator, one runtime (replaced on a restart), one fault class, ``rounds``."""

    def __init__(self, fault: str, seed: int, rounds: int, domain, bundle,
                 config_dir: str | None = None):
        from rsr_ros.sim.config import SimConfig
        from rsr_ros.sim.kinematic import PointRobot
        self.fault, self.target = fault, int(rounds)
        self.domain, self.bundle = domain, bundle
        rng_fault, rng_sim = np.random.SeedSequence([int(seed), _index(fault)]).spawn(2)
        self.inject = faults_mod.Injector(fault, np.random.default_rng(rng_fault),
                                          domain.labels)
        params = node_params('sim_node', config_dir)
        cfg = SimConfig.load(domain.config_path, schedule=params.get('schedule') or None,
                             missed_detection=self.inject.miss_rate(domain.sensing.missed),
                             false_alarm=0.0)
        self.sim = PointRobot(cfg, int(rng_sim.generate_state(1)[0]))
        self.filter = make_filter(domain, config_dir)
        self.row = Row(fault, rounds=self.target)
        self.decisions: list = []
        self.observations: list = []
        self.truths: list = [(0.0, self.sim.human_room)]
        self.tol = monitor_mod.BREACH_TOLERANCE
        self.worst = float(np.max(bundle.C))

    def _runtime(self, restored: bool):
        from rsr_ros.runtime.mission import MissionRuntime
        return MissionRuntime(self.bundle, self.domain, restore_on_start=restored)

    # -- inputs ------------------------------------------------------------------------------
    def _feed(self, kind: str, *args):
        update = self.rt.feed(kind, self.sim.time, *args)
        new = [_record(d) for d in update.decisions]
        self.decisions.extend(new)
        if update.rejected and kind == 'belief':
            self.row.rejected_beliefs += 1
        trip = self.trip
        if trip is not None and 'arrival' not in trip:
            for d in new:       # the runtime's arrival at the trip's goal: the game's level
                g = self.domain.decode(d['g_next'])
                if d['kind'] == 'step' and g['node_index'] == trip['goal'] and \
                        d['output_name'] not in ('charge', 'stay'):
                    trip['arrival'] = (self.sim.time, g['battery_level'],
                                       self.sim.battery.percent)
                    break
        return update

    def _belief(self):
        self._feed('belief', self.inject.belief(self.filter.p), list(self.filter.labels))

    def _readings(self):
        sim = self.sim
        self._feed('pose', float(sim.xy[0]), float(sim.xy[1]))
        value = self.inject.reading(sim.battery.percent, sim.time)
        if value is not None:
            self._feed('battery', value)

    # -- the loop ----------------------------------------------------------------------------
    def run(self) -> Row:
        sim, row = self.sim, self.row
        self.trip, ended = None, []
        self.rt = self._runtime(False)
        self.decisions.append(_record(self.rt.start))
        self._readings()
        self._belief()
        goal = None
        next_pub = next_belief = 0.0
        round_index, round_t0 = 0, 0.0
        restart_at = self._restart_time(0.0)
        while sim.round < self.target:
            if restart_at is not None and sim.time >= restart_at:
                restart_at = None
                self._restart()
                goal, self.trip = None, None
            if (self.rt.goal.node, self.rt.replans) != goal:
                # a re-anchor or alarm makes the switcher re-send the goal: a replan from
                # the pose, which drops the fault of the plan it replaces
                replan = goal is not None and self.rt.replans != goal[1]
                goal = (self.rt.goal.node, self.rt.replans)
                if self.trip is not None:
                    ended.append(self.trip)
                self.trip = self._set_goal(goal[0], replan)
            done = sim.step()
            t = sim.time
            row.min_battery = min(row.min_battery, sim.battery.percent)
            if sim.battery.empty_at is not None:
                row.empty_battery += 1
                break
            if self.trip is not None and done is not None:
                self.trip['done'] = t
            for obs in sim.pop_observations():
                self.observations.append((obs.time, obs.room, bool(obs.seen)))
                self._feed('observation', obs.room, bool(obs.seen))
                self.filter.observe(obs.room, bool(obs.seen))
                if obs.seen:
                    self.filter.end_round(obs.room)
                    self._belief()
            if sim.round != round_index:        # the sim's round ended at the dock
                row.longest_round = max(row.longest_round, t - round_t0)
                round_index, round_t0 = sim.round, t
                self.truths.append((t, sim.human_room))
                restart_at = self._restart_time(t)
            if t + 1e-9 >= next_pub:
                next_pub = t + PUBLISH_PERIOD
                if self.trip is not None:   # the truth, sampled where the monitor samples
                    self.trip['far'] = max(self.trip['far'], monitor_mod.path_distance(
                        sim.xy, self.trip['path']))
                self._readings()
                if self.trip is not None and 'done' in self.trip:
                    ended.append(self.trip)
                    self.trip = None
                for trip in ended:
                    self._judge(trip)
                ended = []
            if t + 1e-9 >= next_belief:
                next_belief = t + BELIEF_PERIOD
                self._belief()
            if t - self.decisions[-1]['time'] > STALL_S or t - round_t0 > ROUND_CAP_S:
                row.stalls += 1
                break
        return self._finish()

    def _restart_time(self, t0: float) -> float | None:
        dt = self.inject.restart_in(self.worst)
        return None if dt is None else t0 + dt

    def _restart(self):
        """The switcher process restarts: a new runtime that restores from measurements."""
        self._count(self.rt)
        self.rt = self._runtime(True)
        self.decisions.append(_record(self.rt.start))
        self._readings()        # a restarted node's first inputs: pose and battery
        self._belief()

    def _set_goal(self, goal: int, replan: bool = False) -> dict:
        """Send the goal to the navigator (route and speed from the fault injector, a
        nominal plan on a ``replan``); the trip's truth bookkeeping starts."""
        sim, fp = self.sim, self.domain.floorplan
        nodes = fp.path(sim.nearest_node(), goal)
        speed = self.domain.nav_speed * self.inject.speed_factor(replan)
        sim.set_goal(goal, self.inject.route(fp, nodes, replan), speed)
        expected = sum(fp.edge_length(a, b) for a, b in zip(nodes, nodes[1:])) \
            / self.domain.nav_speed
        return {'goal': int(goal), 'start': sim.time, 'path': fp.positions[nodes],
                'expected': expected, 'far': 0.0, 'counts': dict(self.rt.counts),
                'rt': self.rt}

    def _judge(self, trip: dict):
        """A trip ended: which breaches did it cause (truth), which were flagged."""
        if trip['rt'] is not self.rt:
            return                  # the switcher restarted during the trip
        row, counts = self.row, self.rt.counts
        flagged = {k: counts[f'{k}_breaches'] > trip['counts'][f'{k}_breaches'] for k in KINDS}
        arrival = trip.get('arrival')
        end = arrival[0] if arrival else trip.get('done')
        truth = {
            'battery': arrival is not None and arrival[2] <
            arrival[1] * self.domain.battery.resolution - self.tol - TRUTH_MARGIN,
            'progress': end is not None and end - trip['start'] >
            monitor_mod.PROGRESS_FACTOR * trip['expected'] + monitor_mod.PROGRESS_SLACK
            + PROGRESS_MARGIN,
            'path': trip['far'] > monitor_mod.PATH_TOLERANCE + PATH_MARGIN,
        }
        for k in KINDS:
            if truth[k]:
                row.injected_breaches[k] += 1
                row.detected_breaches[k] += int(flagged[k])

    def _count(self, rt):
        c = rt.counts
        row = self.row
        row.breaches += c['breaches']
        row.reanchors += c['reanchors']
        row.alarms += c['alarms']
        row.recoveries += c['recoveries']
        row.restores += c['restores']
        row.rejected_readings += c['rejected_readings']
        row.miss_bound_exceeded += rt.miss_bound_exceeded

    def _finish(self) -> Row:
        row, sim = self.row, self.sim
        self._count(self.rt)
        row.played = min(self.target, sim.round + (sim.round < self.target))
        row.injected = self.inject.injected
        row.sim_seconds = sim.time
        dom = self.domain
        rounds = rounds_mod.split_rounds(self.decisions, self.observations, self.truths,
                                         dom.round_start, self.bundle.C, dom.labels)
        row.finds = len({o.round_index for o in sim.observations if o.seen})
        row.times_to_find = [r.time_to_find for r in rounds_mod.completed(rounds)]
        return row


def _record(d) -> dict:
    """The fields of a Decision the campaign reads (``as_dict`` copies every field deeply,
    which is most of a campaign's time)."""
    return {'time': d.time, 'kind': d.kind, 'g_next': d.g_next, 'active': d.active,
            'p': d.p, 'switched': d.switched, 'output_name': d.output_name}


def _index(fault: str) -> int:
    return list(faults_mod.CLASSES).index(fault)


# -- the episodes, run --------------------------------------------------------------------------
_SHARED: dict = {}


def _load(domain_name: str):
    """(domain, bundle), once per process (forked workers inherit them)."""
    if domain_name not in _SHARED:
        from rsr_ros import domains
        from rsr_ros.bundle import format as bundles
        domain = domains.get(domain_name)
        _SHARED[domain_name] = (domain, bundles.load(bundles.default_path(domain.name)))
    return _SHARED[domain_name]


def _episode(args) -> Row:
    fault, seed, rounds, domain_name = args
    domain, bundle = _load(domain_name)
    return Episode(fault, seed, rounds, domain, bundle).run()


def plan(faults: list[str], rounds: int, seed: int) -> list[tuple]:
    """Episodes: ``rounds`` in total, split evenly over the fault classes, 30 per episode."""
    per = max(1, math.ceil(rounds / len(faults)))
    out = []
    for f in faults:
        left, k = per, 0
        while left > 0:
            n = min(EPISODE_ROUNDS, left)
            out.append((f, seed * 100003 + k, n))
            left -= n
            k += 1
    return out


def run(faults: list[str], rounds: int, seed: int = 1, jobs: int | None = None,
        domain_name: str = 'service_robot_robust', progress=None,
        scheduler: str | None = None) -> dict:
    """Run the episodes of a campaign; returns {'rows': {fault: Row}, 'wall_seconds', ...}.

    In ``jobs`` local processes (default one per CPU) or on the Dask scheduler at
    ``scheduler``; the rows are summed in episode order, so they are the same either way.
    ``progress``: a :class:`rsr_ros.apps.progress.Progress` of the rounds.
    """
    t0 = time.perf_counter()
    _load(domain_name)              # before forking: workers share the loaded game
    tasks = [(f, s, n, domain_name) for f, s, n in plan(faults, rounds, seed)]
    rows = {f: Row(f) for f in faults}

    def done(i, row):
        if progress is not None:
            progress.update(row.played, row.sim_seconds, key=i)

    ran = executor.run(_episode, tasks, jobs=jobs, scheduler=scheduler, progress=progress,
                       done=done)
    for task, res in zip(tasks, ran.results):
        rows[task[0]].add(res)
    return {'rows': rows, 'wall_seconds': time.perf_counter() - t0, 'jobs': ran.workers,
            'where': ran.where, 'episodes': len(tasks), 'seed': seed, 'domain': domain_name,
            'reserve': float(_load(domain_name)[0].battery.reserve)}
