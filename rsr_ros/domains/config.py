"""Config helpers shared by the domains, the simulator and the loop: find and read YAML.

Every reader checks its keys with ``need`` so that an error names the offending key
(``where.key``); a malformed file is a one-line ConfigError, never a traceback.
"""
from __future__ import annotations

import math
import os

import numpy as np
import yaml

from rsr_ros.errors import ConfigError


def config_dir() -> str:
    """The package's config folder: the source tree's, else the installed share folder."""
    here = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
        os.path.abspath(__file__)))), 'config')
    if os.path.isdir(here):
        return here
    try:   # optional dependency: only an installed (colcon) package has an ament index
        from ament_index_python.packages import get_package_share_directory
        return os.path.join(get_package_share_directory('rsr_ros'), 'config')
    except Exception:  # noqa: BLE001 - no ament index: fall through to the error
        raise ConfigError('cannot find the rsr_ros config folder') from None


def load_yaml(path: str) -> dict:
    """Read a YAML mapping, with a one-line error for a missing or malformed file."""
    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f)
    except FileNotFoundError:
        raise ConfigError(f'{path}: no such config file') from None
    except IsADirectoryError:
        raise ConfigError(f'{path}: is a directory, not a config file') from None
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read: {exc.strerror}') from None
    except UnicodeDecodeError:
        raise ConfigError(f'{path}: not a text file (invalid UTF-8)') from None
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: not valid YAML ({exc.__class__.__name__})') from None
    except RecursionError:
        raise ConfigError(f'{path}: nested too deeply to be a config') from None
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: expected a mapping at top level')
    return data


def need(cfg: dict, key: str, kind, where: str):
    """cfg[key] checked for type ``kind`` (a type or tuple); errors name ``where.key``."""
    if not isinstance(cfg, dict) or key not in cfg:
        raise ConfigError(f'config key {where}.{key} is missing')
    value = cfg[key]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        name = kind.__name__ if isinstance(kind, type) else '/'.join(k.__name__ for k in kind)
        raise ConfigError(f'config key {where}.{key} must be {name}, got {value!r}')
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f'config key {where}.{key} must be a finite number, got {value!r}')
    return value


def in_range(value, field: str, low=None, high=None, *, above: bool = False,
             below: bool = False):
    """``value`` if low <= value <= high (``above``: low < value; ``below``: value < high;
    None: no bound), else a ConfigError naming ``field`` and the range."""
    words = []
    if low is not None:
        words.append(f'{">" if above else ">="} {low:g}')
    if high is not None:
        words.append(f'{"<" if below else "<="} {high:g}')
    ok = (low is None or (value > low if above else value >= low)) and \
        (high is None or (value < high if below else value <= high))
    if not ok:
        raise ConfigError(f'config key {field} must be {" and ".join(words)}, got {value!r}')
    return value


def need_in(cfg: dict, key: str, kind, where: str, low=None, high=None, **open_ends):
    """``need(cfg, key, kind, where)`` checked by :func:`in_range` (a physical parameter's
    range: a drain >= 0, a speed > 0, a probability in [0, 1], a count >= 1, ...)."""
    return in_range(need(cfg, key, kind, where), f'{where}.{key}', low, high, **open_ends)


def positive(cfg: dict, key: str, where: str) -> float:
    """A number > 0 (a speed, a length, a capacity, a duration)."""
    return need_in(cfg, key, float, where, 0.0, above=True)


def nonnegative(cfg: dict, key: str, where: str) -> float:
    """A number >= 0 (a drain, a time, a rate)."""
    return need_in(cfg, key, float, where, 0.0)


def optional_nonnegative(cfg: dict, key: str, where: str, default: float = 0.0) -> float:
    """An optional non-negative number ``cfg[key]`` (``default`` when absent)."""
    return nonnegative(cfg, key, where) if key in cfg else float(default)


def point(value, where: str) -> np.ndarray:
    """A 2-D point [x, y] from config."""
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       and math.isfinite(v) for v in value)):
        raise ConfigError(f'config key {where} must be [x, y] in metres, got {value!r}')
    return np.array(value, dtype=float)


def interval(value, where: str) -> tuple[float, float]:
    """A range [low, high] with low < high from config."""
    lo, hi = point(value, where)
    if not lo < hi:
        raise ConfigError(f'config key {where} must be [low, high] with low < high, got {value!r}')
    return float(lo), float(hi)
