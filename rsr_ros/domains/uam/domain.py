"""The urban-air-mobility domain of paper §V-B: its cost, strategy search and domain object.

The game is ``rsr_ros.domains.uam.game``.  Cost (eq. cost_UAM): C(ρ, p) = max_i
delay(V_i, ρ)·q_i with delay the mean waiting time in the stationary closed loop, a
diverted request charged H minutes; it is not linear in p (no Assumption 2).  Strategies:
a documented priority family plus a rounded LP strategy, each verified by the checker; the
bundle is built by ``rsr_ros.domains.uam.bundle``.  See docs/uam.md.
"""
from __future__ import annotations

import hashlib
import os

import numpy as np
from scipy.sparse import csc_matrix, csr_matrix, identity
from scipy.sparse.linalg import splu

from rsr_ros.core.check import check_strategy
from rsr_ros.core.game import Game, GR1, NO_ACTION, Strategy
from rsr_ros.core.gr1 import synthesize as gr1_synthesize, winning_region
from rsr_ros.domains.config import config_dir, load_yaml, need
from rsr_ros.domains.protocol import Domain, Progress
from rsr_ros.domains.uam import bundle as uam_bundle, lp as uam_lp, worst_case
from rsr_ros.domains.uam.game import build_game, HOLD, Hub, LABELS, NONE, probability, VERTIPORTS
from rsr_ros.errors import ConfigError, UsageError, VerificationError


# -- the closed loop as a Markov chain ---------------------------------------------------
def effective_input(spec: GR1) -> np.ndarray:
    """The input the game sees, int [S, E]; a request at a full hub is turned away (none)."""
    E = spec.env_safe.shape[1]
    return np.where(spec.env_safe, np.arange(E)[None, :], NONE)


def _reached(game: Game, spec: GR1, strategy: Strategy, p) -> np.ndarray:
    """The (memory, state) nodes k = m·S + s, sorted, that the closed loop reaches from the
    initial node with positive probability (breadth first on the strategy's tables)."""
    S, E = spec.env_safe.shape
    eff = effective_input(spec)
    inputs = np.flatnonzero(np.asarray(p, dtype=float) > 0)
    seen = np.zeros(strategy.num_memory * S, dtype=bool)
    frontier = np.array([strategy.initial_memory * S + int(np.flatnonzero(game.init)[0])])
    seen[frontier] = True
    while len(frontier):
        m, st = np.divmod(frontier, S)
        e = eff[st[:, None], inputs[None, :]]                            # [n, inputs]
        act = strategy.action[m[:, None], st[:, None], e]
        nxt = (strategy.memory[m[:, None], st[:, None], e].astype(np.int64) * S
               + game.delta[st[:, None], e, np.where(act == NO_ACTION, HOLD, act)])
        nxt = np.unique(nxt)
        frontier = nxt[~seen[nxt]]
        seen[frontier] = True
    return np.flatnonzero(seen)


def stationary(game: Game, spec: GR1, strategy: Strategy, p) -> tuple[np.ndarray, np.ndarray]:
    """Stationary distribution of the closed loop under i.i.d. inputs p.

    Returns (pi over the reached (memory, state) nodes, their state indices).  Nodes are
    those reached from the initial node with positive probability; the chain on them has
    one recurrent class (every work-conserving or winning strategy empties the hub).
    """
    p = np.asarray(p, dtype=float)
    S, E = spec.env_safe.shape
    eff = effective_input(spec)                                         # [S, E]
    w_e = np.broadcast_to(p, (S, E))
    if np.any((strategy.action[:, np.arange(S)[:, None], eff] == NO_ACTION) & (w_e > 0)):
        raise ValueError('strategy undefined on an input of positive probability')
    nodes = _reached(game, spec, strategy, p)
    k = len(nodes)
    m_i, s_i = np.repeat(np.divmod(nodes, S), E, axis=1)
    e_i = eff[s_i, np.tile(np.arange(E), k)]
    w = np.tile(p, k)
    act = strategy.action[m_i, s_i, e_i]
    act = np.where(act == NO_ACTION, HOLD, act)
    dst = strategy.memory[m_i, s_i, e_i].astype(np.int64) * S + game.delta[s_i, e_i, act]
    keep = w > 0
    src = np.repeat(np.arange(k), E)[keep]
    Q = csr_matrix((w[keep], (src, np.searchsorted(nodes, dst[keep]))), shape=(k, k))
    start = strategy.initial_memory * S + int(np.flatnonzero(game.init)[0])
    return _solve_stationary(Q, int(np.searchsorted(nodes, start))), nodes % S


#: Stationary distributions are accepted when π Q = π holds to this tolerance.
STATIONARY_TOL = 1e-9


def _solve_stationary(Q, start: int) -> np.ndarray:
    """π with π Q = π, Σπ = 1, for a row-stochastic sparse Q with one recurrent class.

    π M = e_start with M = I − Q, its ``start`` column replaced by ones (the columns of I − Q
    sum to 0, so any one of them may go): one sparse LU and a transposed solve.
    """
    k = Q.shape[0]
    if k == 1:
        return np.ones(1)
    coo = (identity(k, format='csr') - Q).tocoo()
    keep = coo.col != start
    M = csc_matrix((np.r_[coo.data[keep], np.ones(k)],
                    (np.r_[coo.row[keep], np.arange(k)], np.r_[coo.col[keep], np.full(k, start)])),
                   shape=(k, k))
    e = np.zeros(k)
    e[start] = 1.0
    pi = splu(M).solve(e, trans='T')
    pi = np.maximum(pi, 0.0)
    pi /= pi.sum()
    if np.abs(Q.T @ pi - pi).max() > STATIONARY_TOL:
        raise ValueError('internal: stationary solve did not converge')
    return pi


def performance(game: Game, spec: GR1, fields: dict, hub: Hub, strategy: Strategy, p) -> dict:
    """Mean queue lengths L_i, diversion rate, delays (Little's law) and the cost.

    A request that finds R outstanding is diverted (the environment assumption forbids
    it) and charged ``hub.H`` minutes, so that turning aircraft away never pays:
    q_i·delay_i = L_i + q_i·P(full)·H with L_i = q_i·P(not full)·(mean wait of the
    accepted ones) by Little's law in discrete time.
    """
    p = np.asarray(p, dtype=float)
    pi, states = stationary(game, spec, strategy, p)
    L = pi @ fields['n'][states]                            # mean aircraft waiting per V_i
    full = float(pi @ (fields['n'][states].sum(1) >= hub.R))
    weighted = L + p[:3] * full * hub.H                     # q_i · delay(V_i), eq. cost_UAM
    with np.errstate(divide='ignore', invalid='ignore'):
        delay = np.where(p[:3] > 0, weighted / np.where(p[:3] > 0, p[:3], 1), 0.0)
    return {'cost': float(weighted.max()), 'weighted_delay': weighted.tolist(),
            'delay': delay.tolist(), 'queue': L.tolist(), 'diverted': full,
            'landing_rate': float((1 - full) * p[:3].sum())}


# -- the documented strategy family -------------------------------------------------------
SCORES = ('count', 'age')


def priority_table(spec: GR1, fields: dict, weights, patience: int, score: str) -> np.ndarray:
    """Action table int [S, E]: grant the waiting vertiport of highest priority if a pad is free.

    Vertiports whose goal has been unmet for ≥ ``patience`` minutes come first (longest
    wait first); otherwise the highest w_i·n_i ('count') or w_i·(a_i + 1) ('age'); ties
    go to the longer wait, then A before B before C.  Work-conserving and memoryless.
    """
    w = np.asarray(weights, dtype=float)
    arrive = np.eye(3, 4, dtype=np.int64).T                 # [E, 3]: the request's vertiport
    n = fields['n'][:, None, :] + arrive[None] * spec.env_safe[:, :, None]
    age = np.broadcast_to(fields['a'][:, None, :], n.shape)
    sc = np.rint(w * (n if score == 'count' else age + 1) * 1000).astype(np.int64)
    key = np.where(age >= patience, 10 ** 9 + age * 10 ** 6 + sc, sc * 100 + age)
    key = np.where(n >= 1, key, -1)
    best = key.argmax(axis=2)
    S, E = spec.env_safe.shape
    free = spec.sys_safe[np.arange(S)[:, None], np.arange(E)[None, :], best]
    table = np.where((key.max(axis=2) >= 0) & free, best, HOLD)
    return np.where(spec.env_safe, table, NO_ACTION).astype(np.int32)


def fifo_table(spec: GR1, fields: dict) -> np.ndarray:
    """First come, first served (by head waiting time), p-independent."""
    return priority_table(spec, fields, (1, 1, 1), patience=10 ** 6, score='age')


class Search:
    """The family searched for 'optimal': weights on a simplex grid × patience × score."""

    def __init__(self, weight_step: float, patience: list[int], scores: list[str],
                 cost_grid: float):
        self.weight_step, self.patience, self.scores = weight_step, patience, scores
        self.cost_grid = cost_grid
        k = int(round(1 / weight_step))
        self.weights = [(i / k, j / k, (k - i - j) / k)
                        for i in range(k + 1) for j in range(k + 1 - i)]

    @classmethod
    def from_config(cls, cfg: dict, where: str, hub: Hub) -> 'Search':
        step = need(cfg, 'weight_step', float, where)
        if not 0 < step <= 1 or abs(1 / step - round(1 / step)) > 1e-9:
            raise ConfigError(f'config key {where}.weight_step must be 1/k for an integer k, '
                              f'got {step}')
        patience = need(cfg, 'patience', list, where)
        if not patience or not all(isinstance(k, int) and 1 <= k <= hub.K for k in patience):
            raise ConfigError(f'config key {where}.patience must list integers in '
                              f'1..age_cap ({hub.K}), got {patience!r}')
        scores = need(cfg, 'scores', list, where)
        if not scores or any(s not in SCORES for s in scores):
            raise ConfigError(f'config key {where}.scores must be a non-empty subset of '
                              f'{list(SCORES)}, got {scores!r}')
        grid = need(cfg, 'cost_grid', float, where)
        if not 0 < grid <= 0.5:
            raise ConfigError(f'config key {where}.cost_grid must be in (0, 0.5], got {grid}')
        return cls(step, patience, scores, grid)


COSTS = ('expected', 'worst_case')


#: Largest wait bound the config may name (d_max, worst_case_cap): a safety cap on memory.
D_LIMIT = 64


class Exact:
    """The exact synthesis (config ``exact``): the bound search's start, safety cap and
    stopping rule (tolerance, stall_tolerance over stall_steps raises, growth), and the
    worst-case cap."""

    def __init__(self, cfg: dict, where: str):
        """Read and validate ``cfg`` (the config's ``exact`` mapping)."""
        self.d_start = need(cfg, 'd_start', int, where)
        self.d_max = need(cfg, 'd_max', int, where)
        self.tol = need(cfg, 'tolerance', float, where)
        self.stall_tol = need(cfg, 'stall_tolerance', float, where)
        self.stall_steps = need(cfg, 'stall_steps', int, where)
        self.growth = need(cfg, 'growth', float, where)
        self.d_cap = need(cfg, 'worst_case_cap', int, where)
        if not 1 <= self.d_start <= self.d_max <= D_LIMIT or not 1 <= self.d_cap <= 20:
            raise ConfigError(f'config keys {where}.d_start <= d_max must be in 1..{D_LIMIT} '
                              f'and worst_case_cap in 1..20, got {self.d_start}, '
                              f'{self.d_max}, {self.d_cap}')
        for key, val in (('tolerance', self.tol), ('stall_tolerance', self.stall_tol)):
            if not 0 <= val < 0.1:
                raise ConfigError(f'config key {where}.{key} must be in [0, 0.1), got {val}')
        if self.stall_steps < 1:
            raise ConfigError(f'config key {where}.stall_steps must be >= 1, '
                              f'got {self.stall_steps}')
        if not 0 <= self.growth <= 4:
            raise ConfigError(f'config key {where}.growth must be in [0, 4], got {self.growth}')

    def as_dict(self) -> dict:
        """The parameters under their config names (for the bundle)."""
        return {'d_start': self.d_start, 'd_max': self.d_max, 'tolerance': self.tol,
                'stall_tolerance': self.stall_tol, 'stall_steps': self.stall_steps,
                'growth': self.growth, 'worst_case_cap': self.d_cap}

    def search(self) -> dict:
        """The keyword arguments of ``uam_lp.bounded_wait_search``."""
        return {'d_start': self.d_start, 'd_max': self.d_max, 'tol': self.tol,
                'stall_tol': self.stall_tol, 'stall_steps': self.stall_steps,
                'growth': self.growth}


def config_path_default() -> str:
    """The packaged config/uam.yaml."""
    return os.path.join(config_dir(), 'uam.yaml')


class UAM(Domain):
    """The UAM domain object used by ``rsr synth --domain uam`` and ``rsr uam``."""

    name = 'uam'
    labels = list(LABELS)
    #: C(ρ, p) = max_i delay(V_i, ρ)·q_i is not linear in p: no polytopes, no bounds.
    assumption2 = False
    costs_meaning = 'costs[i][j] = C(rho_i, p_j), cost of strategy i at candidate j'

    def __init__(self, cfg: dict, config_path: str | None = None):
        """Build the hub game from a parsed config (``config_path`` only names it)."""
        where = os.path.basename(config_path) if config_path else 'uam'
        self.config_path = config_path
        self.hub = Hub(need(cfg, 'hub', dict, where), f'{where}.hub')
        cands = need(cfg, 'candidates', list, where)
        if not cands:
            raise ConfigError(f'config key {where}.candidates is empty')
        self.candidates = np.array([probability(c, f'{where}.candidates[{i}]')
                                    for i, c in enumerate(cands)])
        self.search = Search.from_config(need(cfg, 'search', dict, where), f'{where}.search',
                                         self.hub)
        self.experiment_cfg = need(cfg, 'experiment', dict, where)
        self.cost = cfg.get('cost', 'expected')
        if self.cost not in COSTS:
            raise ConfigError(f'config key {where}.cost must be one of {list(COSTS)}, '
                              f'got {self.cost!r}')
        self.exact = Exact(need(cfg, 'exact', dict, where), f'{where}.exact')
        self.game, self.spec, self.fields = build_game(self.hub)
        self.round_start = int(np.flatnonzero(self.game.init)[0])     # the empty hub
        self.spec_text = (f'G(requests < {self.hub.R}) -> G(landing < {self.hub.M}) & '
                          + ' & '.join(f'GF(queue_{v} empty | {v} granted)'
                                       for v in VERTIPORTS))
        self._win = None
        self._family = None
        self._lp = {}
        self._worst = {}

    @classmethod
    def from_config(cls, path: str | None = None) -> 'UAM':
        """Build from a YAML file (default: the packaged config/uam.yaml)."""
        path = path or config_path_default()
        return cls(load_yaml(path), path)

    @property
    def win(self) -> np.ndarray:
        """The GR(1) winning region (the fixpoint of rsr_ros.core.gr1)."""
        if self._win is None:
            self._win = winning_region(self.game, self.spec)
        return self._win

    # -- costs ------------------------------------------------------------------------
    def performance(self, strategy: Strategy, p) -> dict:
        """Queues, diversion rate, delays and the cost of a strategy at p (``performance``)."""
        return performance(self.game, self.spec, self.fields, self.hub, strategy, p)

    def evaluate(self, strategy: Strategy, p) -> float:
        """C(ρ, p) = max_i delay(V_i, ρ)·q_i (eq. cost_UAM), exactly, in the configured
        reading: the stationary expected delay (Markov chain) or the worst-case wait."""
        if self.cost == 'worst_case':
            return float(np.max(np.asarray(p, dtype=float)[:3] * self.worst_waits(strategy)))
        return self.performance(strategy, p)['cost']

    def worst_waits(self, strategy: Strategy) -> np.ndarray:
        """d_i(ρ): most consecutive minutes V_i's goal fails from the empty hub (cached)."""
        key = hashlib.sha1(strategy.action.tobytes() + strategy.memory.tobytes()).hexdigest()
        if key not in self._worst:
            self._worst[key] = worst_case.worst_waits(self.game, self.spec, strategy)
        return self._worst[key]

    def lp(self, p) -> float:
        """The liveness-free occupation LP's value at p (``uam_lp.lp_value``), cached."""
        key = tuple(np.round(np.asarray(p, dtype=float), 12))
        if key not in self._lp:
            self._lp[key] = uam_lp.lp_value(self.game, self.spec, self.fields, self.hub,
                                            uam_lp.free_product(self.game, self.spec,
                                                                self.hub), p)
        return self._lp[key]

    def costs(self, strategy: Strategy) -> np.ndarray:
        """C(ρ, p_j) at every candidate p_j (the bundle's row, see ``costs_meaning``)."""
        return np.array([self.evaluate(strategy, q) for q in self.candidates])

    def lower_bound(self, p) -> float:
        """A lower bound on C(ρ, p) over all strategies ρ: the liveness-free occupation LP
        (expected reading) or the exact optimum T* (worst-case reading)."""
        if self.cost == 'worst_case':
            fifo = fifo_table(self.spec, self.fields)
            return worst_case.worst_case_search(self.game, self.spec, self.fields, self.hub,
                                                np.asarray(p, dtype=float), fifo,
                                                self.exact.d_cap)[1]
        return self.lp(p)

    # -- strategies -------------------------------------------------------------------
    def policy(self, weights, patience: int, score: str) -> Strategy:
        """The family member with these parameters (memoryless)."""
        table = priority_table(self.spec, self.fields, weights, patience, score)
        return Strategy.memoryless(table, meta={
            'kind': 'priority', 'weights': [float(x) for x in weights],
            'patience': int(patience), 'score': score})

    def family(self) -> list[Strategy]:
        """Every distinct strategy of the search family, each verified winning once."""
        if self._family is None:
            seen, out = set(), []
            for score in self.search.scores:
                for k in self.search.patience:
                    for w in self.search.weights:
                        st = self.policy(w, k, score)
                        key = hashlib.sha1(st.action.tobytes()).hexdigest()
                        if key in seen:
                            continue
                        seen.add(key)
                        res = check_strategy(self.game, self.spec, st, self.win)
                        if res.ok:          # members that can starve a vertiport are dropped
                            out.append(st)
            self._family = out
        return self._family

    def synthesize(self, p, with_costs: bool = False, method: str = 'cg', warm=None):
        """The optimal verified strategy at p under the configured cost (``uam_lp``).

        expected: the bounded-wait LP raised in d, derandomised (``method``: ``cg`` column
        generation; ``cg-cold`` and ``highs``, the previous and the reference paths, for
        comparison); worst_case: the least max_i q_i·d_i by binary search over safety games.
        ``warm``: strategies already held (e.g. synthesized at other p, a runtime library's)
        that seed the column generation where they fit (``bounded_wait_search``); the value
        reached and its certificate do not depend on them.  Off the strategy's safety region
        (only after a switch) it plays FIFO.  With ``with_costs``: (strategy, trace).
        """
        p = np.asarray(p, dtype=float)
        fifo = fifo_table(self.spec, self.fields)
        if self.cost == 'worst_case':
            st, value, bounds = worst_case.worst_case_search(self.game, self.spec, self.fields,
                                                             self.hub, p, fifo,
                                                             self.exact.d_cap)
            trace = [{'value': value, 'bounds': bounds.tolist()}]
            cost = float(self.evaluate(st, p))
        else:
            bound = (self.lower_bound(p) if method == 'cg' else
                     uam_lp.lp_value(self.game, self.spec, self.fields, self.hub,
                                     uam_lp.free_product(self.game, self.spec, self.hub), p,
                                     method))
            st, trace = uam_lp.bounded_wait_search(
                self.game, self.spec, self.fields, self.hub, p, bound, fifo,
                lambda s: self.evaluate(s, p), method=method, warm=list(warm or ()),
                **self.exact.search())
            cost = trace[-1]['exact']                   # self.evaluate(st, p), just computed
        res = check_strategy(self.game, self.spec, st, self.game.init)
        if not res.ok:
            raise VerificationError(f'exact UAM strategy at p = {p.tolist()} fails the '
                                    f'checker: {res.message}')
        st.meta.update({'p': [float(x) for x in p], 'cost': cost, 'reading': self.cost})
        return (st, trace) if with_costs else st

    def uninformed(self) -> Strategy:
        """The p-independent strategy standard GR(1) synthesis gives (goal counter)."""
        st = gr1_synthesize(self.game, self.spec)
        st.meta = {**st.meta, 'kind': 'gr1-counter'}
        return st

    def describe(self, st) -> str:
        """One line on how a strategy (or its meta dict) decides."""
        m = st if isinstance(st, dict) else st.meta
        if m.get('kind') == 'priority':
            w = ', '.join(f'{v}={x:.1f}' for v, x in zip(VERTIPORTS, m['weights']))
            return f'priority {m["score"]} w=({w}), serve after {m["patience"]} min waiting'
        if m.get('kind') == 'lp':
            return (f'rounded LP occupation policy, serve after {self.hub.K} min waiting '
                    f'(elsewhere: {self.describe(m["base"])})')
        if m.get('kind') == 'bounded-wait-lp':
            d = '/'.join(str(x) for x in m['d'])
            return (f'optimal LP policy of the bounded-wait game d = {d} min (A/B/C), '
                    f'derandomised '
                    f'(LP {m["lp_value"]:.5g}, bound {m["lower_bound"]:.5g}, gap '
                    f'{100 * m["relative_gap"]:.2g} %)')
        if m.get('kind') == 'worst-case':
            return (f'worst-case optimal: waits bounded by {m["bounds"]} min, '
                    f'max_i q_i d_i = {m["value"]:.4g}; most urgent grant')
        if m.get('kind') == 'gr1-counter':
            return 'GR(1) goal-counter strategy (round robin over A, B, C), p-independent'
        return str(m.get('kind', 'strategy'))

    def details(self, strategy: Strategy) -> dict:
        """The parameters of a strategy: priority weights, or the bound d and LP value."""
        keys = ('weights', 'patience', 'score', 'd', 'stop', 'lp_value', 'bounds', 'value')
        return {'params': {k: (round(v, 9) if isinstance(v, float) else v)
                           for k, v in strategy.meta.items() if k in keys}}

    def build_bundle(self, epsilon: float | None = None,
                     progress: Progress | None = None) -> dict:
        """The complete, deterministic bundle (``rsr_ros.domains.uam.bundle``)."""
        if epsilon is not None:
            raise UsageError(f'--epsilon {epsilon}: the UAM cost is not linear in p '
                             '(no Assumption 2), so its bundle has no polytopes')
        return uam_bundle.build_bundle(self, progress=progress)

    def rederive_claims(self, bundle, strategies: list) -> None:
        """The UAM fields of a loaded bundle, re-derived (``uam_bundle.rederive``)."""
        uam_bundle.rederive(self, bundle, strategies)
