"""The service-robot knowledge game (paper §V-A): find the human in R1, R4 or R8, forever.

A state is (waypoint, battery level, K = candidate rooms found empty this round, phase,
last reveal); only states reachable from the round start (dock, B, ∅, SEARCH, none) are
kept.  Inputs (environment): the reveal ``none`` / ``here`` / ``not_here``.  Outputs
(agent): ``move0..move{D-1}`` = drive to the k-th neighbour of the current waypoint
(``FloorPlan.neighbours`` order), ``charge`` (dock only), ``stay`` (only at a reveal).
Spec: G(battery > 0) ∧ GF(found) under G(the human is in a candidate room, fixed within a
round).  The domain object with its costs and synthesis is
``rsr_ros.domains.service_robot.domain``.  See docs/service_robot.md.
"""
from __future__ import annotations

from collections import deque
from functools import cached_property
import os
import warnings

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from rsr_ros.core.game import Game, GR1
from rsr_ros.core.gr1 import winning_region
from rsr_ros.core.simplex import validate_distribution
from rsr_ros.domains.config import need
from rsr_ros.domains.service_robot.battery import Battery
from rsr_ros.domains.service_robot.floorplan import FloorPlan
from rsr_ros.domains.service_robot.knowledge_dp import KnowledgeDP
from rsr_ros.domains.service_robot.robot import check_robot
from rsr_ros.domains.service_robot.sensing import Sensing
from rsr_ros.errors import ConfigError, Unrealizable, UsageError

SEARCH, FOUND, RETURN = 'SEARCH', 'FOUND', 'RETURN'
PHASES = (SEARCH, FOUND, RETURN)
INPUTS = ('none', 'here', 'not_here')
NONE, HERE, NOT_HERE = range(3)


class PremiseWarning(UserWarning):
    """The floor plan breaks the paper's premise that two candidate rooms need two charges."""


class KnowledgeGame:
    """The knowledge game and its GR(1) spec, built from a parsed service-robot config."""

    SPEC_TEXT = ('G(battery > {empty}) ∧ GF(found) under G(human in one candidate room, '
                 'fixed within a round)')

    def __init__(self, cfg: dict, config_path: str | None = None, *, build: bool = True):
        """Build the game from a parsed config (``config_path`` only names it).

        ``build=False`` reads and checks the config only (no explicit game): the knowledge
        DP (``knowledge_dp``) works from the floor plan and battery.
        """
        where = os.path.basename(config_path) if config_path else 'config'
        self.config_path = config_path
        self.floorplan = FloorPlan(need(cfg, 'floorplan', dict, where), 'floorplan')
        robot = check_robot(need(cfg, 'robot', dict, where))
        self.nav_speed = robot['nav_speed']
        if self.floorplan.door_width <= 2 * robot['radius']:
            raise ConfigError(f'config key floorplan.door_width {self.floorplan.door_width:g} '
                              f'm does not let the robot (robot.radius {robot["radius"]:g} m) '
                              f'through')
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
        # per waypoint, its moves (k, neighbour, metres, levels): once, not once per state
        self._moves = []
        for i, nbrs in enumerate(self.nbrs):
            metres = [fp.edge_length(i, nb) for nb in nbrs]
            self._moves.append([(k, nb, d, self.battery.edge_levels(d))
                                for k, (nb, d) in enumerate(zip(nbrs, metres))])
        self.degree = max(len(n) for n in self.nbrs)
        self.check_premise()
        if build:
            self._build()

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
        bat, D = self.battery, self.degree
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
        for k, nb, d, levels in self._moves[node]:
            b2 = b - levels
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

        By the knowledge DP (``rsr_ros.domains.service_robot.knowledge_dp``: 0.2 s instead
        of 6 s for the paper's game, 0.4 s instead of ~60 s with misses); state by state
        equal to ``rsr_ros.core.gr1.winning_region`` (tested), which ``gr1_winning_region``
        runs.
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

    def decode_all(self) -> list[dict]:
        """``decode(s)`` of every state, in order (read-only: states that differ in their
        battery level only share the decoded fields' objects; ~5× faster than one by one)."""
        out, parts = [], {}
        for node, b, n, phase, reveal in self._keys:
            part = parts.get((node, n, phase, reveal))
            if part is None:
                d = self.decode(len(out))
                part = parts[node, n, phase, reveal] = (d['searched'], d['misses'])
            out.append({'node': self.floorplan.node_names[node], 'node_index': node,
                        'battery_level': b, 'searched': part[0], 'misses': part[1],
                        'phase': phase, 'reveal': reveal})
        return out

    def battery_level(self, percent: float) -> int:
        """The game level of a real battery reading: floor, so the game is conservative."""
        return self.battery.level(percent)
