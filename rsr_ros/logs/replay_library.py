"""The strategy library in a log: its settings, its outcomes re-checked, its decision fields.

A run with the runtime strategy library logs every outcome of a synthesis request on
``/strategy_library`` (:func:`rsr_ros.runtime.wire.library_record`: the event, the request,
the decision ``seq`` it was applied at and, for a strategy, its bundle-format entry, cost
rows and W's hash); its start record carries the library's settings.  Replay re-checks every
logged strategy independently (:func:`rsr_ros.runtime.worker.outcome_from_message`: content
hash, W by the checker, cost rows recomputed) — a mismatch is a one-line LogError (exit 2) —
and hands the outcomes to a fresh runtime through a
:class:`~rsr_ros.runtime.worker.ReplaySource`, each at the decision it was applied at: no
synthesis.  ``rsr synth --from-log`` reads the same outcomes (:func:`learned`).
"""
from __future__ import annotations

from rsr_ros.errors import BundleError, ConfigError
from rsr_ros.logs.reader import LogError
from rsr_ros.runtime import wire
from rsr_ros.runtime.library import LibrarySettings
from rsr_ros.runtime.worker import outcome_from_message, ReplaySource

#: Certificate bounds in a record and in the replay may differ by this much (cost units):
#: LP optima (HiGHS) of the same data, equal in practice to the last bits.
CERTIFICATE_TOL = 1e-6
#: Fields of a decision record's ``library`` entry that must be reproduced exactly.
EXACT_LIBRARY_FIELDS = ('from_id', 'to_id', 'adopted', 'size')
#: Numbers of a certificate compared within CERTIFICATE_TOL.
CERTIFICATE_FIELDS = ('lower', 'upper', 'envelope')


def settings(records: list) -> LibrarySettings | None:
    """The library settings of the log's first start record (None: no library)."""
    start = next((r for r in records if r.get('kind') == 'start'), None)
    lib = (start or {}).get('library')
    if not isinstance(lib, dict) or not isinstance(lib.get('settings'), dict):
        return None
    try:
        return LibrarySettings.from_dict(lib['settings'])
    except ConfigError as exc:
        raise LogError(f'library settings of the start record: {exc}') from None


def messages(run) -> list[tuple[float, dict]]:
    """(log time, parsed message) of every ``/strategy_library`` message, in log order."""
    out = []
    for index, (t, text) in enumerate(run.library):
        try:
            out.append((t, wire.parse_decision_record(text, 'library message')))
        except wire.WireError as exc:
            raise LogError(f'{run.path}: {wire.STRATEGY_LIBRARY.absolute} message #{index} at '
                           f't = {t:.3f} s: {exc}') from None
    return out


def outcomes(domain, run) -> list:
    """Every logged outcome, each strategy re-checked against ``domain``; LogError (naming
    the message) on the first that fails."""
    out = []
    for index, (t, msg) in enumerate(messages(run)):
        where = f'{run.path}: {wire.STRATEGY_LIBRARY.absolute} message #{index} at t = {t:.3f} s'
        try:
            out.append(outcome_from_message(domain, msg, where))
        except BundleError as exc:
            raise LogError(str(exc)) from None
    return out


def source(domain, run) -> ReplaySource:
    """The replay source of the log's checked outcomes."""
    return ReplaySource(outcomes(domain, run))


def learned(domain, run) -> list:
    """The checked outcomes that brought a new strategy (event 'adopted'), in log order."""
    return [o for o in outcomes(domain, run) if o.message.get('event') == 'adopted']


def differs(rec: dict, mine: dict) -> tuple[str, object, object] | None:
    """The first library field in which the replayed decision ``mine`` differs from the
    recorded ``rec``: (field, recorded, replayed), else None."""
    a, b = rec.get('library'), mine.get('library')
    if a is None or b is None:
        return None if a is b else ('library', a, b)
    for name in EXACT_LIBRARY_FIELDS:
        if a.get(name) != b.get(name):
            return f'library.{name}', a.get(name), b.get(name)
    ca, cb = a.get('certificate'), b.get('certificate')
    if (ca is None) != (cb is None):
        return 'library.certificate', ca, cb
    if ca is not None:
        for name in CERTIFICATE_FIELDS:
            if not abs(float(ca[name]) - float(cb[name])) <= CERTIFICATE_TOL:
                return f'library.certificate.{name}', ca[name], cb[name]
    return None
