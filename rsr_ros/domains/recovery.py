"""The recovery strategy: reach the dock safely from as low a battery as physically possible.

When the abstraction monitor finds the robot in a state outside every W_i (a re-anchored
battery too low for any mission strategy), the runtime raises a safety alarm and plays this
strategy instead (see docs/robot_contract.md).  Its game is the floor plan with the
physical battery only: states (waypoint, level) for the levels 0..capacity/resolution of
the readings themselves (no reserve, no search knowledge), outputs ``move0..move{D-1}``
(the mission game's neighbour order) and ``charge``; a move costs the mission game's edge
levels (rounded up) and is allowed only when the level after it is ≥ 1 (battery > 0); the
dock is absorbing (only ``charge``).  The GR(1) goal GF dock is then "reach the dock", its
winning region the attractor to the dock under the battery constraint (Zielonka/Thomas
attractor, computed by ``core.gr1``), and the extracted strategy descends its rings.  It is
verified by the independent checker (``core.check``) before it goes into a bundle, and
again by the runtime when it loads one.
"""
from __future__ import annotations

import numpy as np

from rsr_ros.bundle import format as bundles
from rsr_ros.core.check import check_strategy
from rsr_ros.core.game import Game, GR1, Strategy
from rsr_ros.core.gr1 import synthesize, winning_region
from rsr_ros.domains.protocol import game_fingerprint
from rsr_ros.errors import BundleError, VerificationError

#: The target of the recovery strategy (a waypoint name of the floor plan).
TARGET = 'dock'


class RecoveryGame:
    """The dock-reaching game of a service-robot domain (states node·(L+1) + level)."""

    def __init__(self, domain):
        fp, bat = domain.floorplan, domain.battery
        self.resolution = float(bat.resolution)
        self.top = int(round(bat.capacity / bat.resolution))     # physical levels 0..top
        self.names = list(fp.node_names)
        self.dock = fp.node(TARGET)
        self.nbrs = [fp.neighbours(i) for i in range(len(self.names))]
        D = max(len(n) for n in self.nbrs)
        self.CHARGE = D
        L = self.top + 1
        S, A = len(self.names) * L, D + 1
        delta = np.repeat(np.arange(S, dtype=np.int32), A).reshape(S, 1, A)
        sys_safe = np.zeros((S, 1, A), dtype=bool)
        for node, nbrs in enumerate(self.nbrs):
            base = node * L
            if node == self.dock:
                sys_safe[base:base + L, 0, self.CHARGE] = True      # absorbing: stay docked
                continue
            for k, nb in enumerate(nbrs):
                lv = bat.edge_levels(fp.edge_length(node, nb))
                b = np.arange(lv + 1, L)                           # level after the move ≥ 1
                delta[base + b, 0, k] = nb * L + b - lv
                sys_safe[base + b, 0, k] = True
        names = tuple(f'{n}/b{b}' for n in self.names for b in range(L))
        outputs = tuple(f'move{k}' for k in range(D)) + ('charge',)
        at_dock = np.zeros(S, dtype=bool)
        at_dock[self.dock * L:(self.dock + 1) * L] = True
        self.game = Game(delta, at_dock.copy(), names, ('none',), outputs)
        self.spec = GR1(env_safe=np.ones((S, 1), dtype=bool), sys_safe=sys_safe,
                        guarantees=(at_dock,), guarantee_names=(TARGET,))
        self.spec.validate(self.game)

    def state(self, node: int, level: int) -> int:
        """The state index of (waypoint, level), the level clamped to 0..top."""
        return int(node) * (self.top + 1) + int(min(max(level, 0), self.top))

    def fingerprint(self) -> str:
        """:func:`~rsr_ros.domains.protocol.game_fingerprint` of the recovery game."""
        return game_fingerprint(self.game, self.spec)


def build_recovery(domain) -> dict:
    """The bundle's ``recovery`` entry: the verified attractor strategy to the dock."""
    rg = RecoveryGame(domain)
    win = winning_region(rg.game, rg.spec)
    strategy = synthesize(rg.game, rg.spec, require_init=False)
    result = check_strategy(rg.game, rg.spec, strategy, win)
    if not result.ok:
        raise VerificationError(f'recovery strategy fails the checker: {result.message}')
    L = rg.top + 1
    w = win.reshape(len(rg.names), L)
    min_level = [int(np.argmax(row)) if row.any() else -1 for row in w]
    return {'target': TARGET, 'resolution': rg.resolution, 'levels': L,
            'nodes': rg.names, 'fingerprint': rg.fingerprint(),
            'min_level': dict(zip(rg.names, min_level)),
            'memory': strategy.num_memory, 'initial_memory': int(strategy.initial_memory),
            'action': bundles.encode_table(strategy.action),
            'next_memory': bundles.encode_table(strategy.memory),
            'winning': np.flatnonzero(win).tolist()}


def load_recovery(domain, entry: dict) -> tuple[RecoveryGame, Strategy, np.ndarray]:
    """(game, strategy, W) of a bundle's ``recovery`` entry, re-checked against the domain.

    Raises BundleError naming the problem: another game, or a strategy that the checker
    refutes from a state it claims (a tampered table).
    """
    rg = RecoveryGame(domain)
    if entry.get('fingerprint') != rg.fingerprint():
        raise BundleError("recovery.fingerprint does not match the domain's recovery game "
                          '(re-run `rsr synth`)')
    strategy = Strategy(action=bundles.decode_table(entry['action'], 'recovery.action'),
                        memory=bundles.decode_table(entry['next_memory'],
                                                    'recovery.next_memory'),
                        initial_memory=int(entry['initial_memory']))
    if strategy.action.shape[1:] != rg.game.delta.shape[:2]:
        raise BundleError(f'recovery.action: shape {strategy.action.shape} does not fit the '
                          f'recovery game {rg.game.delta.shape[:2]}')
    win = np.zeros(rg.game.num_states, dtype=bool)
    win[np.asarray(entry['winning'], dtype=np.int64)] = True
    result = check_strategy(rg.game, rg.spec, strategy, win)
    if not result.ok:
        raise BundleError(f'recovery strategy fails the checker: {result.message}')
    return rg, strategy, win
