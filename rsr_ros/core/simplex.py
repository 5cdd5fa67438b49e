"""Runtime-information vectors on the probability simplex: parsing and validation."""
from __future__ import annotations

import math

import numpy as np

from rsr_ros.errors import UsageError

#: A distribution's entries must sum to 1 within this tolerance.
SUM_TOL = 1e-6


def validate_distribution(p, n: int | None = None, name: str = 'p') -> np.ndarray:
    """``p`` as a float array if it is a probability vector (of length ``n``), else UsageError."""
    try:
        arr = np.asarray(p, dtype=float)
    except (TypeError, ValueError):
        raise UsageError(f'{name} = {p!r} is not a vector of numbers') from None
    if arr.ndim != 1 or arr.size == 0:
        raise UsageError(f'{name} = {p!r} must be a non-empty vector')
    if n is not None and arr.size != n:
        raise UsageError(f'{name} = {_fmt(arr)} has {arr.size} entries, expected {n}')
    if not np.all(np.isfinite(arr)):
        raise UsageError(f'{name} = {_fmt(arr)} contains NaN or infinity')
    if np.any(arr < 0):
        raise UsageError(f'{name} = {_fmt(arr)} has a negative entry')
    if abs(arr.sum() - 1.0) > SUM_TOL:
        raise UsageError(f'{name} = {_fmt(arr)} sums to {arr.sum():.6g}, not 1')
    return arr


def parse_distribution(text: str, n: int | None = None, name: str = '--p') -> np.ndarray:
    """Parse ``"0.6,0.3,0.1"`` into a validated probability vector."""
    try:
        values = [float(x) for x in str(text).split(',')]
    except ValueError:
        raise UsageError(f'{name} {text!r} is not a comma-separated list of numbers') from None
    if any(math.isnan(v) for v in values):
        raise UsageError(f'{name} {text!r} contains NaN')
    return validate_distribution(values, n, name)


def _fmt(arr) -> str:
    return '[' + ', '.join(f'{v:g}' for v in np.ravel(arr)) + ']'
