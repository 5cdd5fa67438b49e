"""The urban-air-mobility hub of paper §V-B as an explicit GR(1) game structure.

Three vertiports A, B, C; each minute one landing request arrives at A, B or C, or none
(env input, probabilities p = [q_A, q_B, q_C, q_none]); the agent then grants one waiting
aircraft a landing or holds.  State: per vertiport the queue length n_i and a_i, the minutes
since its liveness goal was last met (capped), plus which of the last D-1 minutes started
a landing.  φ = G(requests < R) → G(landing < M) ∧ ⋀_i GF F_i with F_i = {a_i = 0}
("V_i has no waiting aircraft or was just granted").  The cost and the domain object are in
``rsr_ros.domains.uam``; see docs/uam.md.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order

from rsr_ros.core.game import Game, GR1
from rsr_ros.core.simplex import SUM_TOL
from rsr_ros.domains.config import need
from rsr_ros.errors import ConfigError

LABELS = ('A', 'B', 'C', 'none')
VERTIPORTS = LABELS[:3]
NONE = 3                       # env input: no request this minute
HOLD = 3                       # agent output: grant nobody
OUTPUT_NAMES = ('land A', 'land B', 'land C', 'hold')


class Hub:
    """The hub's parameters (config ``hub``): R, M, landing duration D, age cap K, diversion H."""

    def __init__(self, cfg: dict, where: str = 'hub'):
        """Read and validate ``cfg`` (the config's ``hub`` mapping)."""
        self.R = need(cfg, 'max_requests', int, where)
        self.M = need(cfg, 'max_landings', int, where)
        self.D = need(cfg, 'landing_minutes', int, where)
        self.K = need(cfg, 'age_cap', int, where)
        self.H = need(cfg, 'diversion_minutes', float, where)
        if not 0 <= self.H <= 1000:
            raise ConfigError(f'config key {where}.diversion_minutes must be in 0..1000, '
                              f'got {self.H}')
        for key, v, lo in (('max_requests', self.R, 1), ('max_landings', self.M, 1),
                           ('landing_minutes', self.D, 1), ('age_cap', self.K, 1)):
            if v < lo or v > 12:
                raise ConfigError(f'config key {where}.{key} must be in {lo}..12, got {v}')

    def as_dict(self) -> dict:
        """The parameters under their config names (for the bundle and the summary)."""
        return {'max_requests': self.R, 'max_landings': self.M,
                'landing_minutes': self.D, 'age_cap': self.K, 'diversion_minutes': self.H}


def probability(value, where: str) -> np.ndarray:
    """A request distribution [q_A, q_B, q_C, q_none] from config, checked."""
    arr = np.asarray(value, dtype=float) if isinstance(value, list) else None
    if (arr is None or arr.shape != (4,) or np.any(arr < 0)
            or abs(arr.sum() - 1) > SUM_TOL):
        raise ConfigError(f'config key {where} must be [q_A, q_B, q_C, q_none] '
                          f'summing to 1, got {value!r}')
    return arr


def build_game(hub: Hub):
    """The reachable game: (Game, GR1, fields) with fields n [S,3], a [S,3], hist [S]."""
    R, M, D, K = hub.R, hub.M, hub.D, hub.K
    H = 1 << (D - 1)                                   # landing-start history bitmasks
    grid = np.indices((R + 1,) * 3 + (K + 1,) * 3 + (H,)).reshape(7, -1).T
    n, a, hist = grid[:, :3], grid[:, 3:6], grid[:, 6]
    valid = (n.sum(1) <= R) & np.all((n > 0) | (a == 0), axis=1)
    radix = np.array([(R + 1) ** 2 * (K + 1) ** 3 * H, (R + 1) * (K + 1) ** 3 * H,
                      (K + 1) ** 3 * H, (K + 1) ** 2 * H, (K + 1) * H, H, 1])
    busy = np.array([bin(h).count('1') for h in range(H)])[hist]
    G = len(grid)
    succ = np.zeros((G, 4, 4), dtype=np.int64)
    env_ok = np.zeros((G, 4), dtype=bool)
    sys_ok = np.zeros((G, 4, 4), dtype=bool)
    eye = np.eye(3, dtype=np.int64)
    for e in range(4):
        ok_e = n.sum(1) < R if e < 3 else np.ones(G, dtype=bool)
        env_ok[:, e] = ok_e
        n1 = n + (eye[e] * ok_e[:, None] if e < 3 else 0)   # an unsafe request is dropped
        for g in range(4):
            ok_g = (n1[:, g] >= 1) & (busy < M) if g < 3 else np.ones(G, dtype=bool)
            sys_ok[:, e, g] = ok_g
            granted = (eye[g] * ok_g[:, None]) if g < 3 else np.zeros_like(n1)
            n2 = n1 - granted                                   # an unsafe grant holds
            a2 = np.where((granted == 1) | (n2 == 0), 0, np.minimum(a + 1, K))
            started = ok_g.astype(np.int64) if g < 3 else np.zeros(G, dtype=np.int64)
            h2 = ((hist << 1) | started) & (H - 1) if D > 1 else hist
            succ[:, e, g] = np.c_[n2, a2, h2] @ radix
    init = int(np.zeros(7, dtype=np.int64) @ radix)
    graph = csr_matrix((np.ones(succ.size), (np.repeat(np.arange(G), 16), succ.reshape(-1))),
                       shape=(G, G))
    order = np.sort(breadth_first_order(graph, init, directed=True, return_predecessors=False))
    assert valid[order].all(), 'internal: an invalid hub state is reachable'
    index = np.full(G, -1, dtype=np.int64)
    index[order] = np.arange(len(order))
    delta = index[succ[order]]
    fields = {'n': n[order], 'a': a[order], 'hist': hist[order], 'busy': busy[order]}
    names = tuple(f'n={tuple(fields["n"][k].tolist())} a={tuple(fields["a"][k].tolist())} '
                  f'pads={int(fields["hist"][k]):0{max(D - 1, 1)}b}' for k in range(len(order)))
    game = Game(delta=delta, init=index[order] == index[init], state_names=names,
                input_names=tuple(f'request {x}' if x != 'none' else 'no request'
                                  for x in LABELS),
                output_names=OUTPUT_NAMES)
    guarantees = tuple(fields['a'][:, i] == 0 for i in range(3))
    spec = GR1(env_safe=env_ok[order], sys_safe=sys_ok[order], guarantees=guarantees,
               guarantee_names=tuple(f'GF served_{v}' for v in VERTIPORTS))
    return game, spec, fields
