"""Offline synthesis of a domain's bundle: verified strategies, cost matrix, ℓ, ε, S_i.

Every strategy is checked by the independent checker (``rsr_ros.core.check``) before it goes
into the bundle; a strategy that fails is never written.
"""
from __future__ import annotations

import hashlib
import os
import time

import numpy as np

from rsr_ros.bundle import format as bundles
from rsr_ros.errors import VerificationError


def config_digest(domain) -> str:
    """sha256 of the domain's config file (a bundle is stale when it changes)."""
    path = getattr(domain, 'config_path', None)
    if not path or not os.path.exists(path):
        return ''
    with open(path, 'rb') as f:
        return hashlib.sha256(f.read()).hexdigest()


def is_stale(domain, path: str) -> str | None:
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
    return None


def verified_strategy(domain, p, index: int):
    """Synthesize the optimal strategy for p and verify it; returns (strategy, W)."""
    from rsr_ros.core.check import check_strategy, strategy_region
    strategy = domain.synthesize(p)
    result = check_strategy(domain.game, domain.spec, strategy, domain.win)
    if not result.ok:
        raise VerificationError(f'strategy {index + 1} for p = {list(p)} fails the checker: '
                                f'{result.message}')
    return strategy, strategy_region(domain.game, domain.spec, strategy)


def game_summary(domain) -> dict:
    """The bundle's ``game`` entry: sizes, spec, fingerprint, initial states, goals."""
    game, spec = domain.game, domain.spec
    return {
        'num_states': game.num_states, 'num_inputs': game.num_inputs,
        'num_outputs': game.num_outputs,
        'num_transitions': int(spec.sys_safe.sum()),
        'm': spec.m, 'n': spec.n, 'spec': getattr(domain, 'spec_text', ''),
        'fingerprint': domain.fingerprint(),
        'initial': np.flatnonzero(game.init).tolist(),
        'round_start': int(getattr(domain, 'round_start', int(np.flatnonzero(game.init)[0]))),
        'guarantees': [np.flatnonzero(f).tolist() for f in spec.guarantees],
        'input_names': list(game.input_names), 'output_names': list(game.output_names),
    }


def build_bundle(domain, epsilon: float | None = None, progress=None) -> dict:
    """All strategies, costs and polytopes of a domain with Assumption 2 (service robot)."""
    from rsr_ros.core import polytopes
    t0 = time.perf_counter()
    cand = np.asarray(domain.candidates, dtype=float)
    entries, rows, times = [], [], []
    for i, p in enumerate(cand):
        if progress:
            progress(f'strategy {i + 1}/{len(cand)} for p = {p.tolist()}')
        t = time.perf_counter()
        strategy, win = verified_strategy(domain, p, i)
        times.append(time.perf_counter() - t)
        c = np.asarray(domain.costs(strategy), dtype=float)
        rows.append(c)
        entries.append(bundles.strategy_entry(
            i, p, strategy, win, describe=domain.describe(strategy),
            visit_order=domain.visit_order(strategy), costs=c.tolist(),
            expected_cost=float(c @ p), synthesis_seconds=round(times[-1], 4)))
    if progress:
        progress('vertex optima ℓ_j = C*(e_j)')
    C, ell = np.array(rows), np.asarray(domain.vertex_optimum(), dtype=float)
    eps_min = polytopes.proposition1_epsilon(C, ell, cand)
    eps = eps_min if epsilon is None else float(epsilon)
    if epsilon is not None:
        polytopes.check_epsilon(C, ell, cand, eps)
    polys = polytopes.halfspaces(C, ell, eps)
    return {
        'schema_version': bundles.SCHEMA_VERSION, 'domain': domain.name,
        'labels': list(domain.labels), 'candidates': cand.tolist(), 'costs': C.tolist(),
        'vertex_optimum': ell.tolist(), 'assumption2': True,
        'epsilon': float(eps), 'epsilon_source': 'proposition1' if epsilon is None else 'given',
        'proposition1_epsilon': float(eps_min),
        'polytopes': [{'H': H.tolist(), 'b': b.tolist()} for H, b in polys],
        'strategies': entries, 'game': game_summary(domain),
        'config_sha256': config_digest(domain),
        'generated_by': {'command': 'rsr synth', 'seconds': round(time.perf_counter() - t0, 3),
                         'seconds_per_strategy': [round(t, 4) for t in times]},
    }
