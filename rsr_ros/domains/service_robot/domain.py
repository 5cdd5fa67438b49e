"""The service-robot domain object (paper §V-A): costs, cost-optimal synthesis, bundle.

The game is ``rsr_ros.domains.service_robot.game`` (:class:`KnowledgeGame`, which this
class extends).  Cost: C(ρ, e_j) is the time from the round start until the human in
candidate room j is found, and C(ρ, p) = Σ_j q_j C(ρ, e_j) (Assumption 2), so the bundle
has polytopes and Theorem-1 bounds.  See docs/service_robot.md.
"""
from __future__ import annotations

import os
import time

import numpy as np

from rsr_ros.bundle import format as bundles
from rsr_ros.core import costs as costs_mod
from rsr_ros.core import polytopes
from rsr_ros.core.game import Strategy
from rsr_ros.core.optimal import optimal_strategy
from rsr_ros.core.simplex import validate_distribution
from rsr_ros.domains.config import config_dir, load_yaml
from rsr_ros.domains.protocol import config_digest, game_summary, LinearDomain, Progress
from rsr_ros.domains.recovery import build_recovery
from rsr_ros.domains.service_robot.game import HERE, INPUTS, KnowledgeGame, NONE, NOT_HERE
from rsr_ros.domains.synthesis import verified_strategy


class ServiceRobot(KnowledgeGame, LinearDomain):
    """The domain object: game, spec, cost arrays and cost-optimal synthesis for p."""

    name = 'service_robot'
    #: The packaged config file the domain is built from by default.
    default_config = 'service_robot.yaml'
    #: A round's play is fixed by ρ and the human's room j: C(ρ, p) = Σ_j q_j C(ρ, e_j).
    assumption2 = True
    costs_meaning = ('costs[i][j] = C(rho_i, e_j), time from the round start until the '
                     'human is found in candidate room j')

    @classmethod
    def from_config(cls, path: str | None = None) -> 'ServiceRobot':
        """Build from a YAML file (default: the packaged config/service_robot.yaml)."""
        path = path or os.path.join(config_dir(), cls.default_config)
        return cls(load_yaml(path), path)

    # -- cost-optimal synthesis (§III, problem (2)) -------------------------------------
    def env_probabilities(self, p) -> np.ndarray:
        """P(input | state): the posterior that the human is in r, times P(seen).

        With n_j not-seen looks into room j this round the posterior is ∝ q_j·m^{n_j} over
        the rooms not cleared (m = missed_detection; perfect sensing: q_r / q(U), U the
        unsearched rooms); `here` has that times ``Sensing.see(n_r)``.  When the weights
        vanish (a boundary p and counts it cannot produce) the prior is uniform instead,
        so the strategy still plans for every room; such states have probability 0.
        """
        q = self._validate(p)
        sense = self.sensing
        S = self.game.num_states
        P = np.zeros((S, len(INPUTS)))
        P[:, NONE] = 1.0
        # p_here depends on the state only through (miss counts, room): ~10⁴ reveal states
        # share a few dozen, so each is computed once (the same call, the same float)
        known: dict = {}
        for s in np.flatnonzero(self.reveal_room >= 0):
            key = (self._keys[s][2], self.reveal_room[s])
            if key not in known:
                ph = sense.p_here(q, *key)
                known[key] = (0.0, ph, 1.0 - ph)
            P[s] = known[key]
        return P

    def _validate(self, p) -> np.ndarray:
        return validate_distribution(p, len(self.labels), 'p')

    def _optimise(self, p):
        q = self._validate(p)
        strategy, V = optimal_strategy(self.game, self.spec, self.win, self.cost,
                                       self.env_probabilities(q), self.found)
        strategy.meta.update({'p': q.tolist(), 'value': float(V[self.round_start])})
        return strategy, V

    def synthesize(self, p, warm=None) -> Strategy:
        """The cost-optimal winning strategy for p (memoryless, lowest output on ties).

        ``warm`` is ignored: value iteration reaches the same exact fixed point from any start.
        """
        return self._optimise(p)[0]

    def optimum(self, p) -> float:
        """C*(p) by exact re-synthesis: the optimal expected time from the round start."""
        return float(self._optimise(p)[1][self.round_start])

    def env_inputs(self, j: int) -> np.ndarray:
        """The environment with the human in candidate room j, sensing perfect: input per state."""
        e = np.full(self.game.num_states, NONE)
        e[self.reveal_room >= 0] = NOT_HERE
        e[self.reveal_room == j] = HERE
        return e

    def env_distribution(self, j: int) -> np.ndarray:
        """P(input | state) with the human in room j: a look there sees w.p. ``see(n_j)``
        (read-only, built once per room: every strategy's costs read it)."""
        cache = self.__dict__.setdefault('_env_distributions', {})
        if j not in cache:
            P = np.zeros((self.game.num_states, len(INPUTS)))
            P[self.reveal_room < 0, NONE] = 1.0
            P[self.reveal_room >= 0, NOT_HERE] = 1.0
            for s in np.flatnonzero(self.reveal_room == j):
                ph = self.sensing.see(self._keys[s][2][j])
                P[s] = (0.0, ph, 1.0 - ph)
            P.setflags(write=False)
            cache[j] = P
        return cache[j]

    def costs(self, strategy: Strategy) -> np.ndarray:
        """C(ρ, e_j): time from the round start until the human in room j is found.

        Perfect sensing: one executed play.  With misses: the expected time under the
        miss model (a Markov chain of ρ and the looks), so C(ρ, p) = Σ_j q_j C(ρ, e_j)
        by total expectation and C*(p) = V(round start) stays exact.
        """
        n = len(self.labels)
        if not self.sensing.max_misses:
            return costs_mod.vertex_costs(self.game, self.spec, strategy, self.cost,
                                          self.round_start,
                                          [self.env_inputs(j) for j in range(n)], self.found)
        return costs_mod.expected_vertex_costs(self.game, strategy, self.cost,
                                               self.round_start,
                                               [self.env_distribution(j) for j in range(n)],
                                               self.found)

    def worst_costs(self, strategy: Strategy) -> np.ndarray:
        """W(ρ, e_j): the longest time from the round start until the human in room j is
        found, over the plays the environment assumption allows (the human in j all round,
        each look into j may miss while its count is below ``max_misses``, a look elsewhere
        says `not_here`).  The closed loop's liveness bound; perfect sensing: = ``costs``.
        """
        return costs_mod.worst_vertex_costs(
            self.game, strategy, self.cost, self.round_start,
            [self.env_distribution(j) for j in range(len(self.labels))], self.found)

    def evaluate(self, strategy: Strategy, p) -> float:
        """C(ρ, p) = Σ_j q_j C(ρ, e_j) (Assumption 2 holds by construction)."""
        return float(self.costs(strategy) @ self._validate(p))

    def optimal_costs(self, p) -> np.ndarray:
        """C(ρ*_p, e_j) for the optimal strategy for p."""
        return self.costs(self.synthesize(p))

    def vertex_optimum(self) -> np.ndarray:
        """ℓ_j = C*(e_j)."""
        return np.array([self.optimum(np.eye(len(self.labels))[j])
                         for j in range(len(self.labels))])

    # -- behaviour ----------------------------------------------------------------------
    def _worst_play(self, strategy: Strategy):
        """The perfect-sensing play with the human in the room the strategy looks into last.

        A reveal says `here` at the first look into the last room never looked into (or
        where `not_here` is not allowed), else `not_here`; re-looks the strategy makes
        after a `not_here` show in the play.
        """
        env = np.full(self.game.num_states, NONE)
        for s in np.flatnonzero(self.reveal_room >= 0):
            n, r = self._keys[s][2], self.reveal_room[s]
            first_last = n[r] == 0 and all(c for i, c in enumerate(n) if i != r)
            env[s] = HERE if first_last or self._last_look(n, r) else NOT_HERE
        return costs_mod.play_cost(self.game, self.spec, strategy, self.cost,
                                   self.round_start, env, self.found)[1]

    def visit_order(self, strategy: Strategy) -> list[str]:
        """Candidate rooms in the order the strategy searches them."""
        return [self.labels[self.reveal_room[s]] for s, *_ in self._worst_play(strategy)
                if self.reveal_room[s] >= 0]

    def describe(self, strategy: Strategy) -> str:
        """E.g. ``R4 → dock (charge 12 s) → R8 → dock (charge 22 s) → R1``."""
        parts, charge, at_dock = [], 0.0, False
        for s, e, a, _ in self._worst_play(strategy):
            if self.reveal_room[s] >= 0:
                if at_dock:
                    parts.append(f'dock (charge {charge:g} s)' if charge else 'dock')
                parts.append(self.labels[self.reveal_room[s]])
                charge, at_dock = 0.0, False
            elif parts and self._keys[s][0] == self.dock:
                at_dock = True
                charge += self.battery.charge_step if a == self.degree else 0.0
        return ' → '.join(parts)

    def details(self, strategy: Strategy) -> dict:
        """The order in which the strategy searches the candidate rooms."""
        return {'visit_order': self.visit_order(strategy)}

    # -- the bundle (§IV: strategies, C, ℓ, ε, S_i) --------------------------------------
    def build_bundle(self, epsilon: float | None = None,
                     progress: Progress | None = None) -> dict:
        """All verified strategies, the costs C(ρ_i, e_j), ℓ, ε and the polytopes S_i."""
        t0 = time.perf_counter()
        cand = np.asarray(self.candidates, dtype=float)
        entries, rows, times = [], [], []
        for i, p in enumerate(cand):
            if progress:
                progress(f'strategy {i + 1}/{len(cand)} for p = {p.tolist()}')
            t = time.perf_counter()
            strategy, win = verified_strategy(self, p, i)
            times.append(time.perf_counter() - t)
            c = np.asarray(self.costs(strategy), dtype=float)
            rows.append(c)
            entries.append(bundles.strategy_entry(
                i, p, strategy, win, describe=self.describe(strategy),
                **self.details(strategy), costs=c.tolist(),
                expected_cost=float(c @ p), synthesis_seconds=round(times[-1], 4)))
        if progress:
            progress('vertex optima ℓ_j = C*(e_j)')
        C, ell = np.array(rows), np.asarray(self.vertex_optimum(), dtype=float)
        eps_min = polytopes.proposition1_epsilon(C, ell, cand)
        eps = eps_min if epsilon is None else float(epsilon)
        if epsilon is not None:
            polytopes.check_epsilon(C, ell, cand, eps)
        polys = polytopes.halfspaces(C, ell, eps)
        return {
            'schema_version': bundles.SCHEMA_VERSION, 'domain': self.name,
            'labels': list(self.labels), 'candidates': cand.tolist(), 'costs': C.tolist(),
            'vertex_optimum': ell.tolist(), 'assumption2': self.assumption2,
            'epsilon': float(eps),
            'epsilon_source': 'proposition1' if epsilon is None else 'given',
            'proposition1_epsilon': float(eps_min),
            'polytopes': [{'H': H.tolist(), 'b': b.tolist()} for H, b in polys],
            'strategies': entries, 'game': game_summary(self),
            'config_sha256': config_digest(self),
            'recovery': build_recovery(self),
            'generated_by': {'command': 'rsr synth',
                             'seconds': round(time.perf_counter() - t0, 3),
                             'seconds_per_strategy': [round(t, 4) for t in times]},
        }


class ServiceRobotRobust(ServiceRobot):
    """The service robot with sensing misses, a battery reserve and idle drain.

    The same game construction from ``config/service_robot_robust.yaml``; its own bundle
    (``strategies/service_robot_robust/``), which ``rsr demo`` runs.  Table I and Fig. 3
    stay on :class:`ServiceRobot` (perfect sensing, the paper's setup).
    """

    name = 'service_robot_robust'
    default_config = 'service_robot_robust.yaml'
