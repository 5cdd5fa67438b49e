"""Battery model calibration from a recorded run (``rsr calibrate RUN``).

The game's battery abstraction is only as good as its three rates (config ``battery``):
drain per metre driven, drain per second of time, charge per second on the dock.  This
fits them to the poses and battery readings of a log by least squares over consecutive
readings (Δb = −k_d·Δs − k_t·Δt while discharging, Δb = k_c·Δt while charging), then
replays every traversal between two waypoints to report

* the fitted model's error per traversal (measured − predicted drop, percent),
* the game's margin per traversal (the game's charged levels × resolution − measured),
* and the battery reserve it recommends: the worst shortfall of the game over one trip
  (dock → … → dock) rounded up to a level, plus one level for reading rounding.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
import math

import numpy as np

from rsr_ros.errors import UsageError
from rsr_ros.logs.runlog import read_run
from rsr_ros.runtime.wire import AMCL_POSE, BATTERY_STATE, LEGACY_INPUT_TOPICS

#: Pose topics, preferred first (a map-frame pose; the sim's map-frame odom otherwise).
POSE_TOPICS = (AMCL_POSE.absolute, LEGACY_INPUT_TOPICS[AMCL_POSE.absolute])
#: Battery topics, preferred first (REP 2003 / Nav2 name, then the loop's old name).
BATTERY_TOPICS = (BATTERY_STATE.absolute, LEGACY_INPUT_TOPICS[BATTERY_STATE.absolute])
#: A rise of more than this (percent) between two readings counts as charging.
CHARGE_TOL = 1e-6
#: The robot is at a waypoint within this distance (m): Nav2's default goal tolerance.
AT_WAYPOINT_M = 0.25
#: Fewest readings a fit needs per rate.
MIN_SAMPLES = 10


@dataclass
class Stats:
    """Median, 99th percentile and maximum (``worst``) of a set of values (percent)."""

    n: int
    median: float
    p99: float
    worst: float                          # the maximum

    @classmethod
    def of(cls, values) -> 'Stats':
        v = np.asarray(values, dtype=float)
        if v.size == 0:
            return cls(0, math.nan, math.nan, math.nan)
        return cls(int(v.size), float(np.median(v)), float(np.quantile(v, 0.99)),
                   float(v.max()))


@dataclass
class Calibration:
    """Fitted rates, per-traversal errors and the recommended reserve."""

    drain_per_metre: float
    drain_per_second: float
    charge_per_second: float | None
    samples: dict
    model_error: Stats                    # |measured − fitted prediction| per traversal
    game_margin: Stats                    # game's charge − measured drop per traversal
    worst_trip_shortfall: float           # max over trips of Σ (measured − game), ≥ 0
    recommended_reserve: float
    traversals: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)


def _series(run, kind: str, topics, width: int, what: str):
    """The first ``width`` columns of the log's ``kind`` inputs (runlog.RunLog.series:
    ``topics[0]``, else the older name ``topics[1]``) as an array."""
    rows = [row[:width] for row in run.series(kind)]
    if rows:
        return np.array(rows, dtype=float), run.topics[kind]
    raise UsageError(f'the log has no {what} (looked for {", ".join(topics)})')


def fit_rates(t_pose, s_pose, t_bat, bat) -> tuple[float, float, float | None, dict]:
    """(drain/m, drain/s, charge/s, sample counts) from path length s(t) and readings b(t)."""
    s = np.interp(t_bat, t_pose, s_pose)
    ds, dt, db = np.diff(s), np.diff(t_bat), np.diff(bat)
    ok = dt > 0
    charging = ok & (db > CHARGE_TOL)
    draining = ok & ~charging & (db < -CHARGE_TOL)
    if draining.sum() < MIN_SAMPLES:
        raise UsageError(f'only {int(draining.sum())} discharging intervals in the log '
                         f'(need {MIN_SAMPLES})')
    A = np.stack([ds[draining], dt[draining]], axis=1)
    (k_d, k_t), _, rank, _ = np.linalg.lstsq(A, -db[draining], rcond=None)
    if rank < 2:        # every interval at one speed: metres and seconds are collinear
        raise UsageError('the log cannot separate drain per metre from drain per second: '
                         'it needs discharging at different speeds (e.g. stops off the dock)')
    k_c = float(db[charging].sum() / dt[charging].sum()) \
        if charging.sum() >= MIN_SAMPLES else None
    return float(k_d), float(k_t), k_c, {'discharging': int(draining.sum()),
                                         'charging': int(charging.sum())}


def traversals(fp, t_pose, xy) -> list[tuple[int, int, float, float]]:
    """(from node, to node, leave time, arrival time) between consecutive waypoint visits."""
    at = np.full(len(xy), -1)
    for i, p in enumerate(xy):
        d = np.linalg.norm(fp.positions - p, axis=1)
        k = int(d.argmin())
        at[i] = k if d[k] <= AT_WAYPOINT_M else -1
    out, last, leave = [], -1, None
    for i, k in enumerate(at):
        if k < 0:
            continue
        if k == last:
            leave = t_pose[i]
            continue
        if last >= 0:
            out.append((int(last), int(k), float(leave), float(t_pose[i])))
        last, leave = int(k), t_pose[i]
    return out


def calibrate(path: str, domain) -> Calibration:
    """Fit the battery model of ``domain`` (a service robot) to the run at ``path``."""
    run, _ = read_run(path)         # streamed: (t, x, y) and (t, percent) per reading
    pose, _ = _series(run, 'pose', POSE_TOPICS, 3, 'poses')
    bat, _ = _series(run, 'battery', BATTERY_TOPICS, 2, 'battery readings')
    pose = pose[np.argsort(pose[:, 0], kind='stable')]
    bat = bat[np.argsort(bat[:, 0], kind='stable')]
    xy = pose[:, 1:3]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    k_d, k_t, k_c, samples = fit_rates(pose[:, 0], s, bat[:, 0], bat[:, 1])
    fp, model = domain.floorplan, domain.battery
    dock = fp.node('dock')
    rows, trip, worst = [], 0.0, 0.0
    for a, b, t0, t1 in traversals(fp, pose[:, 0], xy):
        b0, b1 = np.interp([t0, t1], bat[:, 0], bat[:, 1])
        if b1 > b0 + CHARGE_TOL:
            continue                        # charged on the way: not a drive
        dist = float(np.interp(t1, pose[:, 0], s) - np.interp(t0, pose[:, 0], s))
        measured = float(b0 - b1)
        predicted = k_d * dist + k_t * (t1 - t0)
        legs = fp.path(a, b)
        game = model.resolution * sum(model.edge_levels(fp.edge_length(u, v))
                                      for u, v in zip(legs, legs[1:]))
        rows.append({'from': fp.node_names[a], 'to': fp.node_names[b], 'seconds': t1 - t0,
                     'metres': dist, 'measured': measured, 'model_error': measured - predicted,
                     'game_margin': game - measured})
        trip = 0.0 if a == dock else trip
        trip += measured - game
        worst = max(worst, trip)
    if not rows:
        raise UsageError(f'{path}: no traversal between two waypoints found')
    res = model.resolution
    reserve = res * math.ceil(worst / res - 1e-9) + res
    return Calibration(k_d, k_t, k_c, samples, Stats.of([abs(r['model_error']) for r in rows]),
                       Stats.of([r['game_margin'] for r in rows]), worst, reserve, rows)
