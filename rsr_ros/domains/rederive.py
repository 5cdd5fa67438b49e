"""A bundle's claims, re-derived from its strategies and the game before they are believed.

A bundle read from disk is data from outside (docs/robot_contract.md): a schema-valid file
can say ρ1 costs a tenth of what it costs, or carry ρ2's table under ρ1's bounds.  So every
number and word the file states about its strategies is recomputed here from the tables
and the domain's game, and compared within named tolerances:

* every domain: ``domain``, ``labels``, ``candidates`` (the config's, then any a run's
  library learned, entries marked ``learned``), ``assumption2``, ``costs_meaning``,
  the ``game`` entry (sizes, spec, fingerprint, initial states, round start, goals, names),
  each strategy's ``index``, ``p``, ``memory`` and ``winning`` (W_i, the strategy's own
  region by the checker, which must hold the round start), its ``costs`` and the cost
  matrix ``costs`` (``Domain.costs`` of each table);
* a domain with Assumption 2 (:func:`_linear`): each strategy's ``expected_cost``,
  ``describe``, its ``details`` fields (``visit_order``) and
  ``worst_costs`` when present; the ``recovery`` entry's W, levels and per-waypoint minimum
  level; ℓ = ``vertex_optimum`` (C*(e_j) by exact synthesis); ε (Proposition 1, or a
  ``given`` ε that Proposition 1 and the LP of each S_i ∩ P accept), the
  ``proposition1_epsilon`` and the ``polytopes`` (eqs. (6)–(7)); and each candidate's
  optimality, C_i·p_i = C*(p_i) by exact synthesis;
* what else a domain's bundle holds: ``Domain.rederive_claims`` (UAM: its costs at p_i,
  performance, bounds, re-synthesis, the uninformed strategy, the switched loop).

Not claims, so not checked: timings (``synthesis_seconds``, ``generated_by``) and
``config_sha256`` (a changed config makes a bundle stale, ``rsr synth --if-stale``; what
it changes in the game or the costs is caught here).  The first mismatch is a
BundleError naming the field, e.g. ``strategies[0].costs[1]: file says 16.85,
recomputed 168.5``.
"""
from __future__ import annotations

import numpy as np

from rsr_ros.core import polytopes
from rsr_ros.core.check import strategy_region
from rsr_ros.core.simplex import validate_distribution
from rsr_ros.domains.protocol import game_summary
from rsr_ros.domains.recovery import load_recovery, TARGET
from rsr_ros.errors import BundleError, UsageError

#: Relative and absolute slack between a number the file states and its recomputed value:
#: the recomputation runs the code that wrote it (equal to the last bit in practice); the
#: absolute part covers a bundle's rounding (UAM writes 9 decimals).
CLAIM_RTOL = 1e-9
CLAIM_ATOL = 1e-8
#: A message quotes at most this many characters of a value (a region, a goal list).
QUOTE = 80


def fmt(value) -> str:
    """A number as a message shows it (short; exact when short would hide a change)."""
    return f'{value:.6g}'


def same_numbers(field: str, claimed, recomputed) -> None:
    """Raise a BundleError naming the first entry of ``claimed`` off ``recomputed``."""
    want = np.asarray(recomputed, dtype=float)
    try:
        have = np.asarray(claimed, dtype=float)
    except (TypeError, ValueError):
        raise BundleError(f'{field}: file says {quote(claimed)}, not numbers; recomputed '
                          f'{quote(np.round(want, 6).tolist())}') from None
    if have.shape != want.shape:
        raise BundleError(f'{field}: file has shape {have.shape}, recomputed {want.shape}')
    bad = ~np.isclose(have, want, rtol=CLAIM_RTOL, atol=CLAIM_ATOL)
    if bad.any():
        at = tuple(int(k) for k in np.argwhere(bad)[0])
        a, b = float(have[at]), float(want[at])
        text = (fmt(a), fmt(b)) if fmt(a) != fmt(b) else (repr(a), repr(b))
        raise BundleError(f'{field}{"".join(f"[{k}]" for k in at)}: file says {text[0]}, '
                          f'recomputed {text[1]}')


def quote(value) -> str:
    """``repr(value)``, cut to QUOTE characters (one line stays readable)."""
    text = repr(value)
    return text if len(text) <= QUOTE else f'{text[:QUOTE]}…'


def same_value(field: str, claimed, recomputed) -> None:
    """Raise a BundleError when a non-numeric claim (a name, a list of names) differs."""
    if claimed != recomputed:
        raise BundleError(f'{field}: file says {quote(claimed)}, recomputed {quote(recomputed)}')


def same_tree(field: str, claimed, recomputed) -> None:
    """``same_numbers`` / ``same_value`` through nested dicts and lists (a trace, a
    performance record): the first differing leaf is named by its path."""
    if isinstance(recomputed, dict):
        if not isinstance(claimed, dict) or set(claimed) != set(recomputed):
            have = sorted(claimed) if isinstance(claimed, dict) else claimed
            raise BundleError(f'{field}: file has {quote(have)}, recomputed keys '
                              f'{quote(sorted(recomputed))}')
        for key in recomputed:
            same_tree(f'{field}.{key}', claimed[key], recomputed[key])
    elif isinstance(recomputed, (list, tuple)):
        if not isinstance(claimed, list) or len(claimed) != len(recomputed):
            raise BundleError(f'{field}: file says {quote(claimed)}, recomputed '
                              f'{quote(list(recomputed))}')
        for k, (a, b) in enumerate(zip(claimed, recomputed)):
            same_tree(f'{field}[{k}]', a, b)
    elif isinstance(recomputed, (int, float, np.number)) and not isinstance(recomputed, bool):
        if isinstance(claimed, bool) or not isinstance(claimed, (int, float)):
            raise BundleError(f'{field}: file says {quote(claimed)}, recomputed '
                              f'{quote(recomputed)}')
        same_numbers(field, claimed, recomputed)
    else:
        same_value(field, claimed, recomputed)


def strategy_field(i: int, key: str) -> str:
    """How a message names a strategy's field: ``strategies[0].costs`` (ρ1's)."""
    return f'strategies[{i}].{key}'


def rederive(domain, bundle) -> None:
    """Recompute every claim of ``bundle`` (checked by the fingerprint and the checker
    already: ``rsr_ros.domains.integrity.check_bundle``); BundleError on the first one the
    strategies and the game do not give."""
    _header(domain, bundle)
    strategies = [bundle.strategy(i) for i in range(len(bundle['strategies']))]
    C = []
    for i, st in enumerate(strategies):
        _strategy(domain, bundle, i, st)
        C.append(_costs(domain, i, st))
        if 'costs' in bundle['strategies'][i]:
            same_numbers(strategy_field(i, 'costs'), bundle['strategies'][i]['costs'], C[i])
        same_numbers(f'costs[{i}]', bundle['costs'][i], C[i])
    if domain.assumption2:
        _linear(domain, bundle, strategies, np.asarray(C, dtype=float))
    domain.rederive_claims(bundle, strategies)


def candidates(domain, bundle) -> np.ndarray:
    """The bundle's candidates p_i, checked: the config's, in order, then those of strategies
    a run's library learned (``rsr synth --from-log``: entries marked ``learned``), each a
    distribution over the labels (their optimality is re-derived with everyone's)."""
    config = np.asarray(domain.candidates, dtype=float)
    P = np.asarray(bundle['candidates'], dtype=float)
    n = len(config)
    if P.ndim != 2 or len(P) < n:
        same_numbers('candidates', bundle['candidates'], domain.candidates)
    same_numbers('candidates', P[:n].tolist(), config)
    for i in range(n, len(P)):
        if not bundle['strategies'][i].get('learned', False):
            raise BundleError(f'candidates[{i}]: not a candidate of the config and '
                              f'{strategy_field(i, "learned")} is not set')
        try:
            validate_distribution(P[i], len(domain.labels), f'candidates[{i}]')
        except UsageError as exc:
            raise BundleError(str(exc)) from None
    return P


def _header(domain, bundle) -> None:
    same_value('domain', bundle['domain'], domain.name)
    same_value('labels', list(bundle['labels']), list(domain.labels))
    candidates(domain, bundle)
    same_value('assumption2', bool(bundle.get('assumption2', True)), bool(domain.assumption2))
    if 'costs_meaning' in bundle:
        same_value('costs_meaning', bundle['costs_meaning'], domain.costs_meaning)
    want = game_summary(domain)
    for key, value in want.items():
        if key in bundle['game']:       # an older bundle may lack a key: nothing claimed
            same_value(f'game.{key}', bundle['game'][key], value)


def _strategy(domain, bundle, i: int, st) -> None:
    """The entry's index, p and memory, and W_i: the strategy's own region by the checker."""
    entry = bundle['strategies'][i]
    if 'index' in entry:
        same_value(strategy_field(i, 'index'), entry['index'], i)
    if 'p' in entry:
        same_numbers(strategy_field(i, 'p'), entry['p'], bundle['candidates'][i])
    if 'memory' in entry:
        same_value(strategy_field(i, 'memory'), entry['memory'], st.num_memory)
    region = strategy_region(domain.game, domain.spec, st)
    claimed = bundle.winning(i)
    if not np.array_equal(claimed, region):
        extra = np.flatnonzero(claimed & ~region)
        state = int(extra[0] if extra.size else np.flatnonzero(region & ~claimed)[0])
        raise BundleError(f'{strategy_field(i, "winning")}: file says {int(claimed.sum())} '
                          f'states, the checker gives {int(region.sum())} (first difference: '
                          f'{domain.game.state_name(state)})')
    start = int(domain.round_start)
    if not region[start]:
        raise BundleError(f'{strategy_field(i, "winning")}: does not hold the round start '
                          f'{domain.game.state_name(start)}')


def _costs(domain, i: int, st) -> np.ndarray:
    """The strategy's cost row from its table (one line naming it when that fails)."""
    try:
        return np.asarray(domain.costs(st), dtype=float)
    except (ValueError, RuntimeError, IndexError) as exc:
        raise BundleError(f'{strategy_field(i, "costs")}: cannot be recomputed from the '
                          f'table ({exc})') from None


def _linear(domain, bundle, strategies, C: np.ndarray) -> None:
    """The claims of a domain with Assumption 2: per strategy, recovery, ℓ, ε, S_i, optimality."""
    P = candidates(domain, bundle)
    for i, st in enumerate(strategies):
        entry = bundle['strategies'][i]
        if 'expected_cost' in entry:
            same_numbers(strategy_field(i, 'expected_cost'), entry['expected_cost'], C[i] @ P[i])
        if 'describe' in entry:
            same_value(strategy_field(i, 'describe'), entry['describe'], domain.describe(st))
        for key, value in domain.details(st).items():
            if key in entry:
                same_value(strategy_field(i, key), entry[key], value)
        if 'worst_costs' in entry:
            same_numbers(strategy_field(i, 'worst_costs'), entry['worst_costs'],
                         domain.worst_costs(st))
    if 'recovery' in bundle:
        _recovery(domain, bundle['recovery'])
    ell = np.asarray(domain.vertex_optimum(), dtype=float)
    same_numbers('vertex_optimum', bundle['vertex_optimum'], ell)
    if 'epsilon' in bundle:
        _epsilon(bundle, C, ell, P)
    if 'polytopes' in bundle:
        eps = float(bundle['epsilon'])
        for i, (H, b) in enumerate(polytopes.halfspaces(C, ell, eps)):
            same_numbers(f'polytopes[{i}].H', bundle['polytopes'][i]['H'], H)
            same_numbers(f'polytopes[{i}].b', bundle['polytopes'][i]['b'], b)
    for i, p in enumerate(P):        # ρ_i is optimal at p_i: C_i·p_i = C*(p_i)
        best = float(domain.optimum(p))
        if not np.isclose(C[i] @ p, best, rtol=CLAIM_RTOL, atol=CLAIM_ATOL):
            raise BundleError(f'strategies[{i}] (ρ{i + 1}) is not optimal at its candidate '
                              f'p_{i + 1}: C_{i + 1}·p_{i + 1} = {fmt(C[i] @ p)}, C*(p_{i + 1}) '
                              f'= {fmt(best)} by exact synthesis')


def _epsilon(bundle, C, ell, P) -> None:
    """ε is Proposition 1's (recomputed) or a given one that Proposition 1 and the LPs accept."""
    eps_min = polytopes.proposition1_epsilon(C, ell, P)
    if 'proposition1_epsilon' in bundle:
        same_numbers('proposition1_epsilon', bundle['proposition1_epsilon'], eps_min)
    source = bundle.get('epsilon_source', 'proposition1')
    if source == 'proposition1':
        same_numbers('epsilon', bundle['epsilon'], eps_min)
    elif source == 'given':
        try:
            polytopes.check_epsilon(C, ell, P, float(bundle['epsilon']))
        except UsageError as exc:
            raise BundleError(f'epsilon (given): {exc}') from None
    else:
        raise BundleError(f"epsilon_source: file says {source!r}, not 'proposition1' or "
                          f"'given'")


def _recovery(domain, entry: dict) -> None:
    """The recovery entry's claims beyond the checker's (``load_recovery``): its W is the
    strategy's region, its levels, waypoints, target and per-waypoint minimum levels."""
    rg, strategy, win = load_recovery(domain, entry)
    region = strategy_region(rg.game, rg.spec, strategy)
    if not np.array_equal(win, region):
        raise BundleError(f'recovery.winning: file says {int(win.sum())} states, the checker '
                          f'gives {int(region.sum())}')
    L = rg.top + 1
    same_value('recovery.target', entry.get('target', TARGET), TARGET)
    same_value('recovery.levels', entry['levels'], L)
    same_value('recovery.nodes', list(entry['nodes']), list(rg.names))
    if 'resolution' in entry:
        same_numbers('recovery.resolution', entry['resolution'], rg.resolution)
    if 'memory' in entry:
        same_value('recovery.memory', entry['memory'], strategy.num_memory)
    if 'min_level' in entry:
        rows = region.reshape(len(rg.names), L)
        want = {n: int(np.argmax(r)) if r.any() else -1 for n, r in zip(rg.names, rows)}
        same_value('recovery.min_level', entry['min_level'], want)
