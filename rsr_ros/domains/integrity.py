"""Bundle integrity: a loaded bundle is re-checked against the domain it is used with.

The JSON schema check (``rsr_ros.bundle.format.validate``) cannot see a flipped action or
a changed number: the file is still well formed.  Before a bundle is believed, its game
fingerprint is compared with the domain's, every strategy is re-checked by the
independent fair-SCC checker (``rsr_ros.core.check``, not the fixpoint that made it) from
every state of its claimed winning region W_i, the recovery strategy likewise, and every
claim of the file (costs, ℓ, ε, polytopes, W_i, descriptions, optimality: see
``rsr_ros.domains.rederive``) is recomputed.  ``rsr synth --if-stale`` rebuilds a bundle
that fails; switcher_node and the commands refuse one (exit 2, one line).

The re-derivation re-synthesizes (seconds for the robust service robot, tens of seconds
for UAM), so a pass is remembered under a key computed from the content, never read from
it: the sha256 of the bundle's canonical bytes (``bundles.content_digest``), of the source
of the code that checks it (``core``, ``domains``, ``bundle``) with the numpy and scipy
versions, and of the domain's config file and game.  Passes are kept in this process and
as empty-ish files in ``$RSR_CACHE_DIR/bundle-checks`` (default
``$XDG_CACHE_HOME/rsr_ros`` or ``~/.cache/rsr_ros``; ``RSR_CACHE_DIR=none``: no files);
failures are never cached.
"""
from __future__ import annotations

import hashlib
import json
import os
import time

import numpy as np
import scipy

from rsr_ros.bundle import format as bundles
from rsr_ros.core.check import check_strategy
from rsr_ros.domains.protocol import config_digest
from rsr_ros.domains.recovery import load_recovery
from rsr_ros.domains.rederive import rederive
from rsr_ros.errors import BundleError
from rsr_ros.version import __version__

#: Domains whose runtime plays the bundle's recovery strategy on a safety alarm: a bundle
#: of theirs without one is stale (``rsr synth --if-stale`` adds it; the runtime runs it,
#: but a safety alarm then holds the robot where it is).
RECOVERY_DOMAINS = ('service_robot', 'service_robot_robust')
#: The environment variable naming the cache folder (``none``: keep passes in memory only).
CACHE_ENV = 'RSR_CACHE_DIR'
#: The packages whose source decides whether a bundle passes (part of the cache key).
CHECKING_PACKAGES = ('core', 'domains', 'bundle')

_passed: set[str] = set()       # cache keys that passed in this process
_code: list[str] = []           # the code digest, once per process


def check_bundle(domain, bundle) -> str:
    """Raise BundleError naming the first thing of ``bundle`` the domain does not give
    (another game, a strategy the checker refutes, a claim that does not re-derive);
    return the bundle's content digest (``bundles.content_digest``)."""
    digest = bundles.content_digest(bundle)
    key = check_key(domain, digest)
    if key is not None and (key in _passed or _cached(key)):
        _passed.add(key)
        return digest
    t0 = time.perf_counter()
    _check(domain, bundle)
    if key is not None:
        _passed.add(key)
        _store(key, {'domain': domain.name, 'bundle_sha256': digest, 'rsr_ros': __version__,
                     'seconds': round(time.perf_counter() - t0, 3)})
    return digest


def load_checked(domain, path: str):
    """``bundles.load(path)`` checked against ``domain`` (check_bundle); errors name the file."""
    bundle = bundles.load(path)
    try:
        check_bundle(domain, bundle)
    except BundleError as exc:
        raise BundleError(f'{path}: {exc}') from None
    return bundle


def _check(domain, bundle) -> None:
    have, want = bundle['game'].get('fingerprint'), domain.fingerprint()
    if have != want:
        raise BundleError(f'bundle game.fingerprint {str(have)[:12]} does not match the '
                          f'domain game {want[:12]} (re-run `rsr synth`)')
    for i in range(len(bundle['strategies'])):
        result = check_strategy(domain.game, domain.spec, bundle.strategy(i), bundle.winning(i))
        if not result.ok:
            raise BundleError(f'strategies[{i}] (ρ{i + 1}) fails the independent checker on '
                              f'its claimed winning region: {result.message}')
    if 'recovery' in bundle:
        load_recovery(domain, bundle['recovery'])
    rederive(domain, bundle)


def missing(domain, bundle) -> str | None:
    """What a checked bundle lacks for its domain's runtime, or None."""
    if domain.name in RECOVERY_DOMAINS and 'recovery' not in bundle:
        return 'it has no recovery strategy'
    return None


# -- the cache of passed checks ------------------------------------------------------------
def code_digest() -> str:
    """sha256 of the checking code's source and the numerical libraries' versions."""
    if not _code:
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        h = hashlib.sha256(f'{__version__} numpy {np.__version__} scipy '
                           f'{scipy.__version__}'.encode())
        for package in CHECKING_PACKAGES:
            for folder, dirs, files in sorted(os.walk(os.path.join(root, package))):
                dirs.sort()
                for name in sorted(f for f in files if f.endswith('.py')):
                    path = os.path.join(folder, name)
                    h.update(os.path.relpath(path, root).encode())
                    with open(path, 'rb') as f:
                        h.update(hashlib.sha256(f.read()).digest())
        _code.append(h.hexdigest())
    return _code[0]


def check_key(domain, digest: str) -> str | None:
    """The cache key of a check of the bundle ``digest`` against ``domain`` (None for a
    domain built without a config file: nothing names what its costs come from)."""
    config = config_digest(domain)
    if not config:
        return None
    text = '\n'.join((digest, code_digest(), domain.name, config, domain.fingerprint()))
    return hashlib.sha256(text.encode()).hexdigest()


def cache_dir() -> str | None:
    """The folder of passed checks, or None when ``RSR_CACHE_DIR=none``."""
    root = os.environ.get(CACHE_ENV)
    if root is not None and root.strip().lower() in ('', 'none'):
        return None
    if root is None:
        home = os.path.join(os.path.expanduser('~'), '.cache')
        base = os.environ.get('XDG_CACHE_HOME') or home
        root = os.path.join(base, 'rsr_ros')
    return os.path.join(root, 'bundle-checks')


def _cached(key: str) -> bool:
    folder = cache_dir()
    return folder is not None and os.path.isfile(os.path.join(folder, f'{key}.json'))


def _store(key: str, info: dict) -> None:
    """Remember a pass on disk (atomically; a folder that cannot be written is skipped)."""
    folder = cache_dir()
    if folder is None:
        return
    path = os.path.join(folder, f'{key}.json')
    try:
        os.makedirs(folder, exist_ok=True)
        tmp = f'{path}.{os.getpid()}.tmp'
        with open(tmp, 'w', encoding='utf-8') as f:
            json.dump(info, f)
        os.replace(tmp, path)
    except OSError:
        pass            # a read-only home: every process checks again, nothing breaks
