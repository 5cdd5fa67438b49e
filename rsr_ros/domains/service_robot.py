"""The service-robot knowledge game (paper §V-A): find the human in R1, R4 or R8, forever.

A state is (waypoint, battery level, K = candidate rooms found empty this round, phase,
last reveal); only states reachable from the round start (dock, B, ∅, SEARCH, none) are
kept.  Inputs (environment): the reveal ``none`` / ``here`` / ``not_here``.  Outputs
(agent): ``move0..move{D-1}`` = drive to the k-th neighbour of the current waypoint
(``FloorPlan.neighbours`` order), ``charge`` (dock only), ``stay`` (only at a reveal).
Spec: G(battery > 0) ∧ GF(found) under G(the human is in a candidate room, fixed within a
round).  See docs/service_robot.md.
"""
from __future__ import annotations

from collections import deque
from functools import cached_property
import math
import os
import time
import warnings

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from rsr_ros.bundle import format as bundles
from rsr_ros.core import costs as costs_mod
from rsr_ros.core import polytopes
from rsr_ros.core.game import Game, GR1, Strategy
from rsr_ros.core.gr1 import winning_region
from rsr_ros.core.optimal import optimal_strategy
from rsr_ros.core.simplex import validate_distribution
from rsr_ros.domains.config import config_dir, load_yaml, need
from rsr_ros.domains.floorplan import FloorPlan
from rsr_ros.domains.knowledge_dp import KnowledgeDP
from rsr_ros.domains.protocol import LinearDomain, Progress
from rsr_ros.domains.recovery import build_recovery
from rsr_ros.domains.synthesis import config_digest, game_summary, verified_strategy
from rsr_ros.errors import ConfigError, Unrealizable, UsageError

#: Slack for float rounding in ceil/floor of battery levels (levels, not percent).
LEVEL_TOL = 1e-9
SEARCH, FOUND, RETURN = 'SEARCH', 'FOUND', 'RETURN'
PHASES = (SEARCH, FOUND, RETURN)
INPUTS = ('none', 'here', 'not_here')
NONE, HERE, NOT_HERE = range(3)


def _optional(cfg: dict, key: str, where: str, default: float = 0.0) -> float:
    """An optional non-negative number ``cfg[key]`` (``default`` when absent)."""
    value = need(cfg, key, float, where) if key in cfg else float(default)
    if not value >= 0:
        raise ConfigError(f'config key {where}.{key} must be >= 0, got {value}')
    return value


class PremiseWarning(UserWarning):
    """The floor plan breaks the paper's premise that two candidate rooms need two charges."""


class Battery:
    """The config's battery model, discretised to levels of ``resolution`` percent."""

    def __init__(self, cfg: dict, nav_speed: float, where: str = 'battery'):
        """Read and validate ``cfg`` (the config's ``battery`` mapping)."""
        self.capacity = need(cfg, 'capacity', float, where)
        self.drain_per_metre = need(cfg, 'drain_per_metre', float, where)
        self.drain_per_second = need(cfg, 'drain_per_second', float, where)
        self.charge_per_second = need(cfg, 'charge_per_second', float, where)
        self.resolution = need(cfg, 'resolution', float, where)
        self.charge_step = need(cfg, 'charge_step', float, where)
        # optional: 0 keeps the paper's model (Table I)
        self.reserve = _optional(cfg, 'reserve', where)
        self.idle_drain = _optional(cfg, 'idle_drain', where)
        self.nav_speed = nav_speed
        for key in ('capacity', 'resolution', 'charge_step', 'charge_per_second'):
            if getattr(self, key) <= 0:
                raise ConfigError(f'config key {where}.{key} must be > 0, '
                                  f'got {getattr(self, key)}')
        levels = self.capacity / self.resolution
        if abs(levels - round(levels)) > LEVEL_TOL * max(1.0, levels):
            raise ConfigError(f'config key {where}.resolution {self.resolution} must divide '
                              f'capacity {self.capacity}')
        self.B = int(round(levels))
        #: The game's empty level: a move may not end at or below it (G(battery > reserve)).
        self.empty = math.ceil(self.reserve / self.resolution - LEVEL_TOL)
        if self.empty >= self.B - 1:
            raise ConfigError(f'config key {where}.reserve {self.reserve} % leaves no usable '
                              f'battery of {self.capacity} %')
        # A charging step gains charge_per_second minus the electronics' idle drain.
        self.charge_levels = math.floor(self.charge_step
                                        * (self.charge_per_second - self.idle_drain)
                                        / self.resolution + LEVEL_TOL)
        if self.charge_levels < 1:
            raise ConfigError(f'config key {where}.charge_step {self.charge_step} s charges less '
                              f'than one level of {self.resolution} %')

    def drain(self, d: float) -> float:
        """Percent that driving d metres at nav_speed takes (distance and electronics)."""
        return d * self.drain_per_metre + d / self.nav_speed * self.drain_per_second

    def edge_levels(self, d: float) -> int:
        """Levels an edge of d metres costs: rounded up, so the game never over-reports."""
        return max(1, math.ceil(self.drain(d) / self.resolution - LEVEL_TOL)) if d > 0 else 0


class Sensing:
    """The look model: a look misses a present human with probability ``missed_detection``.

    Environment assumption (docs/service_robot.md, "Sensing misses"): at most
    ``max_misses`` = k misses per room and round, so the (k+1)-th look into the human's
    room sees them.  Misses are i.i.d. otherwise (a truncated geometric), which makes the
    per-room counts of not-seen looks an exact sufficient statistic of the search.
    """

    def __init__(self, cfg: dict, where: str = 'sensing'):
        """Read ``cfg`` (the config's optional ``sensing`` mapping; empty = perfect)."""
        self.missed = _optional(cfg, 'missed_detection', where)
        k = cfg.get('max_misses', 0)
        if isinstance(k, bool) or not isinstance(k, int) or k < 0:
            raise ConfigError(f'config key {where}.max_misses must be an integer >= 0, '
                              f'got {k!r}')
        if not self.missed < 1:
            raise ConfigError(f'config key {where}.missed_detection must be < 1, '
                              f'got {self.missed}')
        if self.missed > 0 and k < 1:
            raise ConfigError(f'config key {where}.max_misses must be >= 1 when '
                              f'missed_detection is {self.missed} > 0')
        #: k: misses allowed per room and round (0: perfect sensing, the paper's model).
        self.max_misses = k if self.missed > 0 else 0

    def assumption_text(self) -> str:
        """The miss assumption in words ('' for perfect sensing)."""
        if not self.max_misses:
            return ''
        return (f', a look misses a present human w.p. {self.missed:g}, at most '
                f'{self.max_misses} times per room and round')

    def see(self, misses: int) -> float:
        """P(seen | human present) at a look after ``misses`` earlier misses there."""
        return 1.0 if misses >= self.max_misses else 1.0 - self.missed

    def likelihood(self, misses: int) -> float:
        """P(``misses`` not-seen looks | human present): m^n for n ≤ k, 0 beyond."""
        return self.missed ** misses if misses <= self.max_misses else 0.0

    def p_here(self, q: np.ndarray, misses: tuple, r: int) -> float:
        """P(the look into candidate r sees the human | prior q, per-room miss counts).

        The Bayes posterior of room r given the not-seen looks so far (rooms whose count
        exceeds the bound are impossible; the last possible room is certain), times the
        chance this look sees a present human."""
        lik = np.array([self.likelihood(c) for c in misses])
        U = np.flatnonzero(lik > 0)
        w = q * lik
        mass = w[U].sum()
        post = w[r] / mass if mass > 0 else lik[r] / lik[U].sum()
        if len(U) == 1:
            post = 1.0
        return post * self.see(misses[r])


class ServiceRobot(LinearDomain):
    """The domain object: game, spec, cost arrays and cost-optimal synthesis for p."""

    name = 'service_robot'
    #: The packaged config file the domain is built from by default.
    default_config = 'service_robot.yaml'
    SPEC_TEXT = ('G(battery > {empty}) ∧ GF(found) under G(human in one candidate room, '
                 'fixed within a round)')
    #: A round's play is fixed by ρ and the human's room j: C(ρ, p) = Σ_j q_j C(ρ, e_j).
    assumption2 = True
    costs_meaning = ('costs[i][j] = C(rho_i, e_j), time from the round start until the '
                     'human is found in candidate room j')

    def __init__(self, cfg: dict, config_path: str | None = None, *, build: bool = True):
        """Build the game from a parsed config (``config_path`` only names it).

        ``build=False`` reads and checks the config only (no explicit game): the knowledge
        DP (``rsr_ros.domains.knowledge_dp``) works from the floor plan and battery.
        """
        where = os.path.basename(config_path) if config_path else 'config'
        self.config_path = config_path
        self.floorplan = FloorPlan(need(cfg, 'floorplan', dict, where), 'floorplan')
        robot = need(cfg, 'robot', dict, where)
        self.nav_speed = need(robot, 'nav_speed', float, 'robot')
        if self.nav_speed <= 0:
            raise ConfigError(f'config key robot.nav_speed must be > 0, got {self.nav_speed}')
        self.battery = Battery(need(cfg, 'battery', dict, where), self.nav_speed)
        human = need(cfg, 'human', dict, where)
        self.labels = list(need(human, 'candidate_rooms', list, 'human'))
        for r in self.labels:
            if r not in self.floorplan.rooms:
                raise ConfigError(f'config key human.candidate_rooms: unknown room {r!r}')
        if len(set(self.labels)) != len(self.labels) or not self.labels:
            raise ConfigError(f'config key human.candidate_rooms must be distinct rooms, '
                              f'got {self.labels}')
        cand = np.asarray(need(cfg, 'candidates', list, where), dtype=float)
        if cand.ndim != 2 or cand.shape[1] != len(self.labels):
            raise ConfigError(f'config key candidates must be N x {len(self.labels)}')
        for i, p in enumerate(cand):
            try:
                validate_distribution(p, len(self.labels), f'candidates[{i}]')
            except UsageError as exc:
                raise ConfigError(f'config key {exc}') from None
        self.candidates = cand
        self.sensing = Sensing(cfg.get('sensing') or {}, 'sensing')
        empty = '0' if not self.battery.reserve else f'{self.battery.reserve:g} % reserve'
        self.spec_text = self.SPEC_TEXT.format(empty=empty) + self.sensing.assumption_text()
        fp = self.floorplan
        self.dock = fp.node('dock')
        self.look = [fp.node(f'{r}_look') for r in self.labels]
        self.nbrs = [fp.neighbours(i) for i in range(len(fp.node_names))]
        self.degree = max(len(n) for n in self.nbrs)
        self.check_premise()
        if build:
            self._build()

    @classmethod
    def from_config(cls, path: str | None = None) -> 'ServiceRobot':
        """Build from a YAML file (default: the packaged config/service_robot.yaml)."""
        path = path or os.path.join(config_dir(), cls.default_config)
        return cls(load_yaml(path), path)

    # -- battery premise (§V-A) ---------------------------------------------------------
    def level_distance(self) -> np.ndarray:
        """All-pairs minimum battery levels over the waypoint graph."""
        fp = self.floorplan
        src, dst, w = [], [], []
        for a, b in fp.edges:
            lv = self.battery.edge_levels(fp.edge_length(a, b))
            src += [a, b]
            dst += [b, a]
            w += [lv, lv]
        n = len(fp.node_names)
        return dijkstra(csr_matrix((w, (src, dst)), shape=(n, n)))

    def check_premise(self) -> None:
        """Require dock → r → dock to fit on a charge (else ConfigError: no plan finds r).

        The paper's second premise, that dock → a → b → dock does not fit for a ≠ b (so a
        strategy's choice is the order of visits), is not needed by the method: breaking
        it only warns (:class:`PremiseWarning`, also in ``premise_warnings``).
        """
        L, d, bat = self.level_distance(), self.dock, self.battery
        usable = bat.B - 1 - bat.empty
        for r, x in zip(self.labels, self.look):
            need_lv = L[d, x] + L[x, d]
            if need_lv > usable:
                raise ConfigError(
                    f'battery premise violated for {r}: dock → {r} → dock needs {need_lv:.0f} '
                    f'levels of {bat.resolution} % but a full battery allows {usable} '
                    f'(battery > reserve {bat.reserve:g} %); lower battery.resolution, '
                    'the drain or the reserve')
        self.premise_warnings = []
        for a, xa in zip(self.labels, self.look):
            for b, xb in zip(self.labels, self.look):
                trip = L[d, xa] + L[xa, xb] + L[xb, d]
                if a != b and trip <= usable:
                    self.premise_warnings.append(
                        f'{a}, {b}: dock → {a} → {b} → dock fits on one charge ({trip:.0f} of '
                        f'{usable} levels), unlike the paper’s setup (the game stays exact)')
        if self.premise_warnings:
            warnings.warn(f'battery premise of §V-A not met for {len(self.premise_warnings)} '
                          f'ordered room pairs, e.g. {self.premise_warnings[0]}',
                          PremiseWarning, stacklevel=3)

    # -- the game -----------------------------------------------------------------------
    def _canon(self, node, b, n, phase, reveal):
        if phase == RETURN and node == self.dock and b == self.battery.B:
            return (self.dock, b, self._zero, SEARCH, 'none')   # the round restarts
        return (node, b, n if phase == SEARCH else self._zero, phase, reveal)

    def _reveal_room(self, key) -> int:
        node, _, n, phase, reveal = key
        if phase != SEARCH or reveal != 'none':
            return -1
        k = self.sensing.max_misses
        for j, x in enumerate(self.look):
            if node == x and n[j] <= k:
                return j
        return -1

    def _last_look(self, n, j: int) -> bool:
        """True iff a `not_here` at room j would clear the last room that may hold the human."""
        k = self.sensing.max_misses
        return n[j] == k and all(c > k for i, c in enumerate(n) if i != j)

    def _successors(self, key):
        """[(e, a, successor key, cost)] for the (input, output) pairs of a state.

        At a look where a `not_here` would clear the last possible room (forbidden by the
        environment assumption) and misses are modelled, δ still leads to the state with
        the counts reset: the runtime follows it when the miss bound is exceeded.
        """
        node, b, n, phase, reveal = key
        bat, fp, D = self.battery, self.floorplan, self.degree
        j = self._reveal_room(key)
        if j >= 0:
            out = [(HERE, D + 1, (node, b, n, FOUND, 'here'), 0.0)]
            if not self._last_look(n, j):
                n2 = n[:j] + (n[j] + 1,) + n[j + 1:]
                out.append((NOT_HERE, D + 1, (node, b, n2, SEARCH, 'not_here'), 0.0))
            elif self.sensing.max_misses:
                out.append((NOT_HERE, D + 1, (node, b, self._zero, SEARCH, 'not_here'), 0.0))
            return out
        out = []
        nxt_phase = SEARCH if phase == SEARCH else RETURN
        for k, nb in enumerate(self.nbrs[node]):
            d = fp.edge_length(node, nb)
            b2 = b - bat.edge_levels(d)
            if b2 > bat.empty:                                   # G(battery > reserve)
                out.append((NONE, k, self._canon(nb, b2, n, nxt_phase, 'none'),
                            d / self.nav_speed))
        if node == self.dock:
            b2 = min(b + bat.charge_levels, bat.B)
            out.append((NONE, D, self._canon(node, b2, n, phase, 'none'), bat.charge_step))
        return out

    def _build(self) -> None:
        B, D = self.battery.B, self.degree
        self._zero = (0,) * len(self.labels)
        start = (self.dock, B, self._zero, SEARCH, 'none')
        keys, index, edges = [start], {start: 0}, []
        queue = deque([start])
        while queue:
            key = queue.popleft()
            s = index[key]
            for e, a, nk, c in self._successors(key):
                if nk not in index:
                    index[nk] = len(keys)
                    keys.append(nk)
                    queue.append(nk)
                edges.append((s, e, a, index[nk], c))
        S, E, A = len(keys), len(INPUTS), D + 2
        tr = np.array(edges, dtype=float)
        s_i, e_i, a_i, t_i = (tr[:, k].astype(np.int64) for k in range(4))
        delta = np.repeat(np.arange(S, dtype=np.int32), E * A).reshape(S, E, A)
        delta[s_i, e_i, a_i] = t_i
        self.reveal_room = np.array([self._reveal_room(k) for k in keys])
        reveal = self.reveal_room >= 0
        last = np.array([r >= 0 and self._last_look(k[2], r)
                         for k, r in zip(keys, self.reveal_room)])
        # the environment's inputs do not depend on whether the agent has a legal output
        env_safe = np.stack([~reveal, reveal, reveal & ~last], axis=1)
        sys_safe = np.zeros((S, E, A), dtype=bool)
        sys_safe[s_i, e_i, a_i] = True
        sys_safe &= env_safe[:, :, None]       # δ's assumption-violation edges are not moves
        self.cost = np.zeros((S, E, A))
        self.cost[s_i, e_i, a_i] = tr[:, 4]
        self._keys, self._index = keys, index
        self.round_start = 0
        self.found = np.array([k[3] == FOUND for k in keys])
        names = tuple(self._state_name(k) for k in keys)
        outputs = tuple(f'move{k}' for k in range(D)) + ('charge', 'stay')
        init = np.zeros(S, dtype=bool)
        init[0] = True
        self.game = Game(delta, init, names, INPUTS, outputs)
        self.spec = GR1(env_safe=env_safe, sys_safe=sys_safe, guarantees=(self.found,),
                        guarantee_names=('found',))
        self.spec.validate(self.game)
        self._built = (self.game, self.spec)      # what the knowledge DP's region is of

    def _state_name(self, key) -> str:
        node, b, n, phase, reveal = key
        k = self.sensing.max_misses
        searched = ','.join(r if c > k else f'{r}:{c}' for r, c in zip(self.labels, n) if c)
        return f'{self.floorplan.node_names[node]}/b{b}/K{{{searched}}}/{phase}/{reveal}'

    @cached_property
    def win(self) -> np.ndarray:
        """GR(1) winning region, computed on first use and cached.

        By the knowledge DP (``rsr_ros.domains.knowledge_dp``: 0.2 s instead of 6 s for the
        paper's game, 0.4 s instead of ~60 s with misses); state by state equal to
        ``rsr_ros.core.gr1.winning_region`` (tested), which ``gr1_winning_region`` runs.
        A game or spec replaced after construction gets the generic fixpoint.  Raises
        Unrealizable naming the round start if the environment wins from it.
        """
        if self.game is self._built[0] and self.spec is self._built[1]:
            win = KnowledgeDP(self).winning(self._keys)
        else:
            win = self.gr1_winning_region()
        if not win[self.round_start]:
            raise Unrealizable(f'unrealizable: the environment wins from the initial state '
                               f'{self._state_name(self._keys[self.round_start])}')
        return win

    def gr1_winning_region(self) -> np.ndarray:
        """The winning region by the generic GR(1) fixpoint (``core.gr1``), uncached."""
        return winning_region(self.game, self.spec)

    # -- state encoding -----------------------------------------------------------------
    def encode(self, node: int, battery_level: int, searched: frozenset[str], phase: str,
               reveal: str, misses: dict | None = None) -> int | None:
        """Return the state's index, None if it is not a state of the (reachable) game.

        ``searched``: rooms cleared this round (k + 1 not-seen looks; k = 0: one);
        ``misses``: {room: not-seen looks} of rooms not yet cleared (misses modelled only).
        """
        k, misses = self.sensing.max_misses, misses or {}
        n = tuple(k + 1 if r in searched else int(misses.get(r, 0)) for r in self.labels)
        key = (int(node), int(battery_level), n, phase, reveal)
        return self._index.get(key)

    def decode(self, s: int) -> dict:
        node, b, n, phase, reveal = self._keys[int(s)]
        k = self.sensing.max_misses
        return {'node': self.floorplan.node_names[node], 'node_index': node,
                'battery_level': b,
                'searched': frozenset(r for r, c in zip(self.labels, n) if c > k),
                'misses': {r: c for r, c in zip(self.labels, n) if 0 < c <= k},
                'phase': phase, 'reveal': reveal}

    def battery_level(self, percent: float) -> int:
        """The game level of a real battery reading: floor, so the game is conservative."""
        lv = math.floor(float(percent) / self.battery.resolution + LEVEL_TOL)
        return int(min(max(lv, 0), self.battery.B))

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
        for s in np.flatnonzero(self.reveal_room >= 0):
            ph = sense.p_here(q, self._keys[s][2], self.reveal_room[s])
            P[s] = (0.0, ph, 1.0 - ph)
        return P

    def _validate(self, p) -> np.ndarray:
        return validate_distribution(p, len(self.labels), 'p')

    def _optimise(self, p):
        q = self._validate(p)
        strategy, V = optimal_strategy(self.game, self.spec, self.win, self.cost,
                                       self.env_probabilities(q), self.found)
        strategy.meta.update({'p': q.tolist(), 'value': float(V[self.round_start])})
        return strategy, V

    def synthesize(self, p) -> Strategy:
        """The cost-optimal winning strategy for p (memoryless, lowest output on ties)."""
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
        """P(input | state) with the human in room j: a look there sees w.p. ``see(n_j)``."""
        P = np.zeros((self.game.num_states, len(INPUTS)))
        P[self.reveal_room < 0, NONE] = 1.0
        P[self.reveal_room >= 0, NOT_HERE] = 1.0
        for s in np.flatnonzero(self.reveal_room == j):
            ph = self.sensing.see(self._keys[s][2][j])
            P[s] = (0.0, ph, 1.0 - ph)
        return P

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
