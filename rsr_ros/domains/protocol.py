"""The Domain protocol: what a domain gives the offline pipeline, the CLI and the runtime.

A domain turns its config file into a game structure and a GR(1) specification (paper §II),
a set of runtime-information candidates p_i and a cost model C(ρ, p) (§III), and builds the
bundle of verified strategies (§IV).  Every domain declares the protocol by subclassing
:class:`Domain`; members are abstract, so a domain that misses one cannot be built.
``rsr_ros.domains.get(name)`` returns one.

Cost models differ: the service robot's C(ρ, p) = Σ_j q_j C(ρ, e_j) is linear in p
(Assumption 2: polytopes and Theorem-1 bounds exist, see :class:`LinearDomain`); UAM's
C(ρ, p) = max_i delay(V_i, ρ)·q_i is not (no bounds, switching must still be correct).
"""
from __future__ import annotations

from abc import abstractmethod
import hashlib
import os
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from rsr_ros.core.game import Game, GR1, Strategy

#: A progress callback: one human-readable line per synthesis step.
Progress = Callable[[str], None]


def game_fingerprint(game: Game, spec: GR1) -> str:
    """sha256 over δ, both safety relations and the goal sets, each with its shape.

    A bundle records it (``game.fingerprint``); a runtime or ``rsr verify`` that rebuilds
    a different game from the config refuses the bundle.  The initial states are not
    hashed: every domain derives them from δ's construction (the round start).
    """
    h = hashlib.sha256()
    for arr in (game.delta, spec.env_safe, spec.sys_safe, *spec.guarantees):
        h.update(str(arr.shape).encode())
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


def config_digest(domain) -> str:
    """sha256 of the domain's config file ('' without one); a bundle records it
    (``config_sha256``) and is stale when it changes."""
    path = domain.config_path
    if not path or not os.path.exists(path):
        return ''
    with open(path, 'rb') as f:
        return hashlib.sha256(f.read()).hexdigest()


def game_summary(domain) -> dict:
    """The bundle's ``game`` entry: sizes, spec, fingerprint, initial states, goals."""
    game, spec = domain.game, domain.spec
    return {
        'num_states': game.num_states, 'num_inputs': game.num_inputs,
        'num_outputs': game.num_outputs,
        'num_transitions': int(spec.sys_safe.sum()),
        'm': spec.m, 'n': spec.n, 'spec': domain.spec_text,
        'fingerprint': domain.fingerprint(),
        'initial': np.flatnonzero(game.init).tolist(),
        'round_start': int(domain.round_start),
        'guarantees': [np.flatnonzero(f).tolist() for f in spec.guarantees],
        'input_names': list(game.input_names), 'output_names': list(game.output_names),
    }


@runtime_checkable
class Domain(Protocol):
    """A synthesis domain: game, spec, candidates, cost model, bundle building."""

    #: Registry name (``rsr --domain``) and the bundle's ``domain`` field.
    name: str
    #: What the runtime information p is a distribution over.
    labels: list[str]
    #: The candidates p_i (N × len(labels)), one strategy each.
    candidates: np.ndarray
    #: The YAML file the domain was built from (its sha256 makes a bundle stale).
    config_path: str | None
    #: The game structure and the GR(1) specification φ (paper §II).
    game: Game
    spec: GR1
    #: φ in words, written into the bundle.
    spec_text: str
    #: The state a round (service robot) or the mission (UAM) starts from.
    round_start: int
    #: True iff C(ρ, p) = Σ_j q_j C(ρ, e_j) (paper Assumption 2): polytopes and bounds exist.
    assumption2: bool
    #: What ``costs(ρ)`` and the bundle's ``costs[i][j]`` are for this domain.
    costs_meaning: str

    @property
    @abstractmethod
    def win(self) -> np.ndarray:
        """The GR(1) winning region, bool [S]."""

    def fingerprint(self) -> str:
        """The game's fingerprint, :func:`game_fingerprint` (the same helper for every domain)."""
        return game_fingerprint(self.game, self.spec)

    @abstractmethod
    def synthesize(self, p, warm=None) -> Strategy:
        """The domain's cost-optimal (or best searched) winning strategy for p.

        ``warm``: strategies already held (e.g. synthesized at other p, a runtime library's),
        which a domain may use to start its search; the result's optimality does not depend
        on them, and a domain without a use for them ignores them.
        """

    @abstractmethod
    def costs(self, strategy: Strategy) -> np.ndarray:
        """The strategy's row of the bundle's cost matrix (see ``costs_meaning``)."""

    @abstractmethod
    def evaluate(self, strategy: Strategy, p) -> float:
        """C(ρ, p): the strategy's cost under runtime information p."""

    @abstractmethod
    def describe(self, strategy: Strategy) -> str:
        """One line on how the strategy behaves, for bundles and reports."""

    @abstractmethod
    def details(self, strategy: Strategy) -> dict:
        """Domain-specific facts about a strategy (JSON-able) for bundles and reports."""

    @abstractmethod
    def build_bundle(self, epsilon: float | None = None,
                     progress: Progress | None = None) -> dict:
        """The bundle dict (``rsr_ros.bundle.format``): verified strategies and costs.

        ``epsilon`` is the polytopes' ε (None: the smallest by Proposition 1); a domain
        without Assumption 2 has no polytopes and refuses one with a UsageError.
        """

    @classmethod
    @abstractmethod
    def from_config(cls, path: str | None = None) -> 'Domain':
        """Build from a YAML file (None: the packaged ``config/<name>.yaml``)."""

    def rederive_claims(self, bundle, strategies: list) -> None:
        """Re-derive the bundle fields this domain's ``build_bundle`` adds to those
        :func:`rsr_ros.domains.rederive.rederive` checks for every domain (default: none);
        a mismatch is a BundleError naming the field."""


@runtime_checkable
class LinearDomain(Domain, Protocol):
    """A domain whose cost satisfies Assumption 2: C(ρ, p) = Σ_j q_j C(ρ, e_j).

    ``costs(ρ)`` is then the vector C(ρ, e_j), j = 1..n, and C*(p) is computable exactly
    (``rsr optimum``, ``rsr table``, the vertex optima ℓ of Proposition 1).
    """

    @abstractmethod
    def optimum(self, p) -> float:
        """C*(p), the least cost over all winning strategies, by exact re-synthesis."""

    @abstractmethod
    def optimal_costs(self, p) -> np.ndarray:
        """C(ρ*_p, e_j) for the optimal strategy ρ*_p at p."""

    @abstractmethod
    def vertex_optimum(self) -> np.ndarray:
        """ℓ_j = C*(e_j), j = 1..n."""
