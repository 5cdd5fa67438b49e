"""The strategy bundle: one JSON file holding everything the runtime needs.

Schema (``schema_version`` 1; other tools read these names)::

    schema_version   1
    domain           "service_robot" | "uam"
    labels           names of the n components of p (e.g. rooms R1, R4, R8)
    candidates       N x n, the candidate instantiations p_i
    costs            N x n, C[i][j] = C(rho_i, e_j) (service robot); for a domain without
                     Assumption 2 (uam) the cost of strategy i evaluated at candidate j
    vertex_optimum   n, l_j = C*(e_j)             (absent when assumption2 is false)
    epsilon          the epsilon of the polytopes (absent when assumption2 is false)
    polytopes        N x {"H": (N+1) x n, "b": N+1}, eq. (6)-(7), in candidate order
    assumption2      true when C(rho, p) = sum_j C(rho, e_j) q_j holds (Theorem 1 applies)
    strategies       N x {index, p, memory, initial_memory, action, next_memory, winning,
                          describe, ...}: action/next_memory are M x S x E integer tables
                     (-1 = undefined), either as nested lists or {"encoding": "zlib-int32",
                     "shape": [M, S, E], "data": base64}; winning = the state indices W_i
    game             {num_states, num_inputs, num_outputs, m, n, spec, fingerprint,
                      initial: [state indices], guarantees: n lists of state indices, ...}
    recovery         optional (service robot; an additive key, so schema 1 still holds):
                     {target, resolution, levels, nodes, fingerprint, min_level, memory,
                      initial_memory, action, next_memory, winning}: the dock-reaching
                     strategy of ``rsr_ros.domains.recovery``, tables as for strategies

``load`` validates everything and raises :class:`BundleError` naming the bad field.
"""
from __future__ import annotations

import base64
import hashlib
import json
import os
import zlib

import numpy as np

from rsr_ros.core.game import Strategy
from rsr_ros.core.simplex import SUM_TOL
from rsr_ros.errors import BundleError

SCHEMA_VERSION = 1
#: Tables with more entries than this are stored compressed.
DENSE_LIMIT = 200_000
#: Bytes per entry of a compressed table (little-endian int32).
TABLE_ITEM_BYTES = 4
#: Largest table a compressed entry may declare (the committed bundles' largest is 2.6 MB;
#: a crafted shape must not license a zlib bomb).
MAX_TABLE_BYTES = 256 * 1024 * 1024
REQUIRED = ('schema_version', 'domain', 'labels', 'candidates', 'costs', 'strategies', 'game')


def default_path(domain: str, root: str | None = None) -> str:
    """``strategies/<domain>/bundle.json`` in the source tree, else the installed share."""
    if root is None:
        here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        root = os.path.join(here, 'strategies')
        if not os.path.isdir(root):
            try:
                from ament_index_python.packages import get_package_share_directory
                root = os.path.join(get_package_share_directory('rsr_ros'), 'strategies')
            except Exception:  # noqa: BLE001 - not installed: keep the source-tree path
                pass
    return os.path.join(root, domain, 'bundle.json')


# -- integer tables --------------------------------------------------------------------
def encode_table(arr: np.ndarray):
    """An integer table as nested lists, or compressed when large."""
    arr = np.asarray(arr, dtype=np.int32)
    if arr.size <= DENSE_LIMIT:
        return arr.tolist()
    data = base64.b64encode(zlib.compress(arr.astype('<i4').tobytes(), 6)).decode('ascii')
    return {'encoding': 'zlib-int32', 'shape': list(arr.shape), 'data': data}


def _declared_bytes(obj, field: str) -> int:
    """The bytes a compressed table's ``shape`` declares (3 non-negative integers, at most
    MAX_TABLE_BYTES): the most its data may inflate to."""
    shape = obj.get('shape')
    if not isinstance(shape, list) or len(shape) != 3 or not all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape):
        raise BundleError(f'{field}: shape must be 3 non-negative integers [M, S, E], '
                          f'got {str(shape)[:60]}')
    size = int(np.prod(shape, dtype=object)) * TABLE_ITEM_BYTES
    if size > MAX_TABLE_BYTES:
        raise BundleError(f'{field}: shape {shape} declares {size} bytes, more than '
                          f'{MAX_TABLE_BYTES}')
    return size


def _inflate(data: bytes, size: int, field: str) -> bytes:
    """The zlib ``data`` inflated to at most ``size`` bytes (a zlib bomb stops there)."""
    inflater = zlib.decompressobj()
    raw = inflater.decompress(data, size + 1)    # one byte more: room for the stream's end
    if len(raw) > size:
        raise BundleError(f'{field}: compressed table inflates beyond its declared shape '
                          f'({size} bytes)')
    if not inflater.eof:
        raise BundleError(f'{field}: compressed table is truncated')
    if len(raw) != size:
        raise BundleError(f'{field}: compressed table inflates to {len(raw)} bytes, its '
                          f'shape declares {size}')
    return raw


def decode_table(obj, field: str) -> np.ndarray:
    """An integer table from nested lists or the compressed form (inflated no further
    than its declared shape); BundleError naming ``field``."""
    if isinstance(obj, dict):
        if obj.get('encoding') != 'zlib-int32':
            raise BundleError(f'{field}: unknown table encoding {obj.get("encoding")!r}')
        size = _declared_bytes(obj, field)
        try:
            data = base64.b64decode(obj['data'], validate=True)
        except (KeyError, TypeError, ValueError) as exc:
            raise BundleError(f'{field}: corrupt compressed table ({exc})') from None
        try:
            raw = _inflate(data, size, field)
        except zlib.error as exc:
            raise BundleError(f'{field}: corrupt compressed table ({exc})') from None
        return np.frombuffer(raw, dtype='<i4').reshape(obj['shape']).astype(np.int32)
    try:
        arr = np.asarray(obj, dtype=np.int64)
    except (TypeError, ValueError):
        raise BundleError(f'{field}: not a rectangular integer table') from None
    if arr.ndim != 3:
        raise BundleError(f'{field}: expected an M x S x E table, got {arr.ndim} dimensions')
    return arr.astype(np.int32)


# -- the bundle object ------------------------------------------------------------------
class Bundle(dict):
    """A validated bundle: the JSON dict, with attribute access and numpy views."""

    def __getattr__(self, key):
        try:
            return self[key]
        except KeyError:
            raise AttributeError(key) from None

    @property
    def C(self) -> np.ndarray:
        return np.asarray(self['costs'], dtype=float)

    @property
    def ell(self) -> np.ndarray:
        return np.asarray(self['vertex_optimum'], dtype=float)

    @property
    def P(self) -> np.ndarray:
        return np.asarray(self['candidates'], dtype=float)

    @property
    def num_states(self) -> int:
        return int(self['game']['num_states'])

    def polytope_arrays(self) -> list[tuple[np.ndarray, np.ndarray]]:
        return [(np.asarray(q['H'], float), np.asarray(q['b'], float))
                for q in self.get('polytopes', [])]

    def strategy(self, i: int) -> Strategy:
        s = self['strategies'][i]
        return Strategy(action=decode_table(s['action'], f'strategies[{i}].action'),
                        memory=decode_table(s['next_memory'], f'strategies[{i}].next_memory'),
                        initial_memory=int(s['initial_memory']),
                        meta={'index': i, 'describe': s.get('describe', '')})

    def winning(self, i: int) -> np.ndarray:
        w = np.zeros(self.num_states, dtype=bool)
        w[np.asarray(self['strategies'][i]['winning'], dtype=np.int64)] = True
        return w

    def guarantees(self) -> list[np.ndarray]:
        out = []
        for states in self['game']['guarantees']:
            f = np.zeros(self.num_states, dtype=bool)
            f[np.asarray(states, dtype=np.int64)] = True
            out.append(f)
        return out


def _matrix(b: dict, key: str, rows: int | None, cols: int | None, where: str) -> np.ndarray:
    try:
        arr = np.asarray(b[key], dtype=float)
    except (TypeError, ValueError):
        raise BundleError(f'{where}{key}: not a numeric matrix') from None
    want = 1 if cols is None else 2
    if arr.ndim != want:
        raise BundleError(f'{where}{key}: expected {want} dimensions, got shape {arr.shape}')
    if rows is not None and arr.shape[0] != rows or cols is not None and arr.shape[1] != cols:
        raise BundleError(f'{where}{key}: expected shape ({rows}, {cols}), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise BundleError(f'{where}{key}: contains NaN or infinity')
    return arr


def validate(data) -> Bundle:
    """Check a bundle dict against the schema; return it as a :class:`Bundle`."""
    if not isinstance(data, dict):
        raise BundleError('bundle: top level must be a JSON object')
    for key in REQUIRED:
        if key not in data:
            raise BundleError(f'bundle: missing top-level key {key!r}')
    if data['schema_version'] != SCHEMA_VERSION:
        raise BundleError(f'schema_version: {data["schema_version"]!r} is not supported '
                          f'(expected {SCHEMA_VERSION})')
    if not isinstance(data['domain'], str):
        raise BundleError('domain: must be a string')
    labels = data['labels']
    if not isinstance(labels, list) or not all(isinstance(x, str) for x in labels):
        raise BundleError('labels: must be a list of strings')
    n = len(labels)
    cand = _matrix(data, 'candidates', None, n, '')
    N = cand.shape[0]
    if N == 0:
        raise BundleError('candidates: empty')
    for i, p in enumerate(cand):
        if np.any(p < 0) or abs(p.sum() - 1) > SUM_TOL:
            raise BundleError(f'candidates[{i}] = {p.tolist()} is not a probability vector')
    costs = np.asarray(data['costs'], dtype=object)
    if costs.ndim != 2 or costs.shape[0] != N:
        raise BundleError(f'costs: expected {N} rows (one per candidate), got shape {costs.shape}')
    _matrix(data, 'costs', N, costs.shape[1], '')
    if data.get('assumption2', True):
        _matrix(data, 'costs', N, n, '')
        _matrix(data, 'vertex_optimum', n, None, '')
        if 'polytopes' in data:
            eps = data.get('epsilon')
            if not isinstance(eps, (int, float)) or isinstance(eps, bool) \
                    or not 0 <= eps < float('inf'):
                raise BundleError(f'epsilon: must be a finite non-negative number, got {eps!r}')
            polys = data['polytopes']
            if not isinstance(polys, list) or len(polys) != N:
                raise BundleError(f'polytopes: expected a list of {N} {{H, b}} objects')
            for i, q in enumerate(polys):
                if not isinstance(q, dict):
                    raise BundleError(f'polytopes[{i}]: must be an object with H and b')
                _matrix(q, 'H', N + 1, n, f'polytopes[{i}].')
                _matrix(q, 'b', N + 1, None, f'polytopes[{i}].')
    game = data['game']
    if not isinstance(game, dict):
        raise BundleError('game: must be an object')
    sizes = {}
    for key in ('num_states', 'num_inputs', 'num_outputs'):
        v = game.get(key)
        if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
            raise BundleError(f'game.{key}: must be a positive integer, got {v!r}')
        sizes[key] = v
    S, E, A = sizes['num_states'], sizes['num_inputs'], sizes['num_outputs']
    goals = game.get('guarantees')
    if not isinstance(goals, list) or not goals:
        raise BundleError('game.guarantees: must be a non-empty list of state-index lists')
    for j, states in enumerate(goals):
        _indices(states, S, f'game.guarantees[{j}]')
    strategies = data['strategies']
    if not isinstance(strategies, list) or len(strategies) != N:
        raise BundleError(f'strategies: expected a list of {N} strategies (one per candidate)')
    b = Bundle(data)
    for i, s in enumerate(strategies):
        where = f'strategies[{i}]'
        if not isinstance(s, dict):
            raise BundleError(f'{where}: must be an object')
        for key in ('action', 'next_memory', 'initial_memory', 'winning'):
            if key not in s:
                raise BundleError(f'{where}: missing key {key!r}')
        act = decode_table(s['action'], f'{where}.action')
        mem = decode_table(s['next_memory'], f'{where}.next_memory')
        if act.shape[1:] != (S, E) or mem.shape != act.shape:
            raise BundleError(f'{where}.action: shape {act.shape} does not fit the game '
                              f'(M, {S}, {E}) or next_memory {mem.shape}')
        if act.min() < -1 or act.max() >= A:
            raise BundleError(f'{where}.action: outputs must be in -1..{A - 1}')
        M = act.shape[0]
        if mem.min() < 0 or mem.max() >= M:
            raise BundleError(f'{where}.next_memory: memory values must be in 0..{M - 1}')
        if not isinstance(s['initial_memory'], int) or not 0 <= s['initial_memory'] < M:
            raise BundleError(f'{where}.initial_memory: must be an integer in 0..{M - 1}')
        _indices(s['winning'], S, f'{where}.winning')
    if 'recovery' in data:
        _validate_recovery(data['recovery'])
    return b


def _validate_recovery(r) -> None:
    """The optional ``recovery`` entry: keys, table shapes and ranges (its game is checked
    against the domain by ``rsr_ros.domains.recovery.load_recovery``)."""
    if not isinstance(r, dict):
        raise BundleError('recovery: must be an object')
    for key in ('fingerprint', 'levels', 'nodes', 'action', 'next_memory', 'initial_memory',
                'winning'):
        if key not in r:
            raise BundleError(f'recovery: missing key {key!r}')
    act = decode_table(r['action'], 'recovery.action')
    mem = decode_table(r['next_memory'], 'recovery.next_memory')
    if mem.shape != act.shape:
        raise BundleError(f'recovery.next_memory: shape {mem.shape} differs from '
                          f'recovery.action {act.shape}')
    M, S = act.shape[0], act.shape[1]
    if not isinstance(r['levels'], int) or not isinstance(r['nodes'], list) \
            or r['levels'] * len(r['nodes']) != S:
        raise BundleError(f'recovery: {S} states is not levels × nodes')
    if act.min() < -1 or mem.min() < 0 or mem.max() >= M:
        raise BundleError('recovery.action / next_memory: values out of range')
    if not isinstance(r['initial_memory'], int) or not 0 <= r['initial_memory'] < M:
        raise BundleError(f'recovery.initial_memory: must be an integer in 0..{M - 1}')
    _indices(r['winning'], S, 'recovery.winning')


def _indices(values, S: int, field: str) -> None:
    if not isinstance(values, list) or not all(isinstance(v, int) and not isinstance(v, bool)
                                               for v in values):
        raise BundleError(f'{field}: must be a list of state indices')
    bad = [v for v in values if not 0 <= v < S]
    if bad:
        raise BundleError(f'{field}: state index {bad[0]} is out of range 0..{S - 1}')


def load(path: str) -> Bundle:
    """Read and validate a bundle; one-line BundleError for every kind of bad file."""
    try:
        with open(path, encoding='utf-8') as f:
            data = json.load(f)
    except FileNotFoundError:
        raise BundleError(f'{path}: no such bundle (run `rsr synth` first)') from None
    except IsADirectoryError:
        raise BundleError(f'{path}: is a directory, not a bundle file') from None
    except OSError as exc:
        raise BundleError(f'{path}: cannot read: {exc.strerror}') from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise BundleError(f'{path}: not valid JSON ({exc})') from None
    except RecursionError:
        raise BundleError(f'{path}: nested too deeply to be a bundle') from None
    try:
        return validate(data)
    except BundleError as exc:
        raise BundleError(f'{path}: {exc}') from None


def canonical_text(data: dict) -> str:
    """The bundle as :func:`save` writes it: compact JSON, keys in their order, a newline."""
    return json.dumps(data, separators=(',', ':')) + '\n'


def content_digest(data: dict) -> str:
    """sha256 of :func:`canonical_text`: of a file ``save`` wrote, what ``sha256sum`` says.

    Computed from the content every time (never read from a field), so a bundle changed in
    memory or on disk never keeps the digest of what it was; the integrity cache and the
    switcher's start record key a bundle by it.
    """
    return hashlib.sha256(canonical_text(data).encode('utf-8')).hexdigest()


def save(path: str, data: dict) -> None:
    """Validate, then write atomically (a crash never leaves a half-written bundle)."""
    validate(data)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = path + '.tmp'
    with open(tmp, 'w', encoding='utf-8') as f:
        f.write(canonical_text(data))
    os.replace(tmp, path)


def strategy_entry(index: int, p, strategy: Strategy, winning: np.ndarray, **extra) -> dict:
    """The JSON form of one strategy."""
    return {'index': index, 'p': [float(x) for x in p], 'memory': strategy.num_memory,
            'initial_memory': int(strategy.initial_memory),
            'action': encode_table(strategy.action), 'next_memory': encode_table(strategy.memory),
            'winning': np.flatnonzero(winning).tolist(), **extra}
