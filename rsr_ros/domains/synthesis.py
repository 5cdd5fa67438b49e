"""The bundle pipeline's shared steps: verified strategies and staleness.

Each domain builds its own bundle (``Domain.build_bundle``) from these (the ``game`` entry
is :func:`rsr_ros.domains.protocol.game_summary`).  Every strategy is checked by the
independent checker (``rsr_ros.core.check``) before it goes into a bundle; a strategy that
fails is never written.  :func:`merge_learned` adds strategies a run's
library learned (``rsr synth --from-log``).
"""
from __future__ import annotations

import os

import numpy as np

from rsr_ros.bundle import format as bundles
from rsr_ros.core import polytopes
from rsr_ros.core.check import check_strategy, strategy_region
from rsr_ros.core.library import ROW_TOL
from rsr_ros.domains.integrity import check_bundle, missing
from rsr_ros.domains.protocol import config_digest, Domain
from rsr_ros.errors import VerificationError


def is_stale(domain: Domain, path: str) -> str | None:
    """Why the bundle at ``path`` must be regenerated, or None if it is current."""
    if not os.path.exists(path):
        return 'no bundle yet'
    try:
        b = bundles.load(path)
    except bundles.BundleError as exc:
        return f'unreadable ({exc})'
    if b['game'].get('fingerprint') != domain.fingerprint():
        return 'the game changed'
    if b.get('config_sha256', '') != config_digest(domain):
        return 'the config changed'
    if not np.allclose(b.P, np.asarray(domain.candidates, dtype=float)):
        return 'the candidates changed'
    try:
        check_bundle(domain, b)
    except bundles.BundleError as exc:
        return f'it fails the integrity check ({exc})'
    return missing(domain, b)


def verified_strategy(domain: Domain, p, index: int):
    """Synthesize the optimal strategy for p and verify it; returns (strategy, W)."""
    strategy = domain.synthesize(p)
    result = check_strategy(domain.game, domain.spec, strategy, domain.win)
    if not result.ok:
        raise VerificationError(f'strategy {index + 1} for p = {list(p)} fails the checker: '
                                f'{result.message}')
    return strategy, strategy_region(domain.game, domain.spec, strategy)


def merge_learned(domain: Domain, bundle, learned, epsilon: float | None = None) -> dict:
    """``bundle`` with strategies learned at runtime as new candidates at their p.

    ``learned``: (p, strategy) pairs; each is checked from its own region W (recomputed by
    the checker) and its cost row recomputed; one whose row duplicates a held one within
    ``core.library.ROW_TOL`` is skipped.  C, ε (Proposition 1 over all candidates unless
    ``epsilon``, which must then be at least that) and the polytopes are recomputed; ℓ, the
    game and the recovery strategy are the bundle's.  Returns the new bundle dict.
    """
    if not bundle.get('assumption2', True) or 'vertex_optimum' not in bundle:
        raise VerificationError(f'bundle of {bundle["domain"]}: merging needs Assumption 2 '
                                f'(ℓ, ε and polytopes)')
    data = dict(bundle)
    rows, cand = [list(r) for r in bundle.C], [list(p) for p in bundle.P]
    entries = list(bundle['strategies'])
    for p, strategy in learned:
        win = strategy_region(domain.game, domain.spec, strategy)
        result = check_strategy(domain.game, domain.spec, strategy, win)
        if not result.ok or not win[domain.round_start]:
            raise VerificationError(f'learned strategy at p = {list(p)} fails the checker: '
                                    f'{result.message or "no win from the round start"}')
        c = np.asarray(domain.costs(strategy), dtype=float)
        if np.min(np.max(np.abs(np.asarray(rows) - c), axis=1)) <= ROW_TOL:
            continue
        q = [float(v) for v in p]
        entries.append(bundles.strategy_entry(
            len(entries), q, strategy, win, describe=domain.describe(strategy),
            **domain.details(strategy), costs=c.tolist(), expected_cost=float(c @ q),
            learned=True))
        rows.append(c.tolist())
        cand.append(q)
    C, P, ell = np.array(rows), np.array(cand), bundle.ell
    need = polytopes.proposition1_epsilon(C, ell, P)
    eps = need if epsilon is None else float(epsilon)
    polys = polytopes.check_epsilon(C, ell, P, eps)
    data.update(candidates=P.tolist(), costs=C.tolist(), strategies=entries,
                epsilon=float(eps), proposition1_epsilon=float(need),
                epsilon_source='proposition1' if epsilon is None else 'given',
                polytopes=[{'H': H.tolist(), 'b': b.tolist()} for H, b in polys])
    return data
