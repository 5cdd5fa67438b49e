"""One synthesis per distinct p for many simulated runs: a cache in front of a synthesis source.

An experiment that simulates many runs of a runtime library (``rsr uam``'s library policy)
has every run request ρ_p at its own belief, rounded to a grid; runs that request the same
point share one strategy.  :class:`SynthesisCache` submits each distinct point once to its
source (a :class:`~rsr_ros.runtime.worker.SynthesisWorker`: the domain's own ``synthesize``,
the independent checker and the cost rows, in a separate process) and hands the outcome to
every run that asks for it, waiting for it when it is not in yet (deterministic: what a run
gets does not depend on the worker's speed, only whether a synthesis fails or times out).
"""
from __future__ import annotations

import numpy as np

from rsr_ros.errors import UsageError
from rsr_ros.runtime.worker import OK, Outcome, Request

#: Decimals of p that name a cache entry (grid points differ in the second decimal).
KEY_DECIMALS = 9


def point_key(p) -> tuple:
    """The cache key of a point: its components rounded to KEY_DECIMALS."""
    return tuple(round(float(v), KEY_DECIMALS) for v in np.asarray(p, dtype=float))


class SynthesisCache:
    """ρ_p by point, each synthesized once by ``source`` (started here, ended by :meth:`close`).

    ``request(p)`` submits p unless it is known (never blocks); ``outcome(p)`` returns its
    :class:`~rsr_ros.runtime.worker.Outcome`, blocking until the source delivers it (the
    source's time limit bounds the wait).  Requests run in submission order.
    """

    def __init__(self, source):
        self.source = source
        self.source.start()
        self._serial: dict[tuple, int] = {}        # key → request serial
        self._done: dict[int, Outcome] = {}         # serial → outcome

    def request(self, p) -> tuple:
        """Submit p if it was never requested; returns its key."""
        key = point_key(p)
        if key not in self._serial:
            self._serial[key] = len(self._serial)
            self.source.submit([Request(self._serial[key], key, 'trigger')])
        return key

    def ready(self, p) -> bool:
        """Whether p's outcome is in (never blocks)."""
        self._take(self.source.collect())
        return self._serial.get(point_key(p)) in self._done

    def outcome(self, p) -> Outcome:
        """The outcome for p (requested first if needed), waiting for the source."""
        serial = self._serial[self.request(p)]
        while serial not in self._done:
            got = self.source.collect() or self.source.wait(None)
            if not got and not self.source.pending:
                raise UsageError(f'the synthesis source has nothing more for p = {list(p)}')
            self._take(got)
        return self._done[serial]

    def _take(self, outcomes) -> None:
        for o in outcomes:
            self._done[o.serial] = o

    def stats(self) -> dict:
        """Distinct points requested, strategies returned, failures by status (and where), the
        worker's CPU (total, largest) and wall seconds over every synthesis delivered (checks
        included; a killed one reports no CPU)."""
        done = list(self._done.values())
        failures: dict[str, int] = {}
        for o in done:
            if o.status != OK:
                failures[o.status] = failures.get(o.status, 0) + 1
        return {'points': len(self._serial), 'strategies': sum(o.status == OK for o in done),
                'failures': failures,
                'failed_points': [[list(o.p), o.status] for o in done if o.status != OK],
                'cpu_seconds': round(sum(o.cpu_seconds for o in done), 3),
                'cpu_seconds_max': round(max((o.cpu_seconds for o in done), default=0.0), 3),
                'wall_seconds': round(sum(o.seconds for o in done), 3)}

    def close(self) -> None:
        """End the source's process."""
        self.source.close()
