"""rsr_ros: near-optimal reactive synthesis incorporating runtime information.

The public Python API (README "Python API"): load a strategy bundle, build the switched
controller or the robot's mission runtime, pick a domain::

    bundle = rsr_ros.load_bundle(path)
    controller = rsr_ros.SwitchedController.from_bundle(bundle, domain.game)
    runtime = rsr_ros.MissionRuntime(bundle, rsr_ros.domains.get('service_robot'))

The layers (docs/CONVENTIONS.md): ``core`` (paper maths), ``specs``/``bundle`` (formats),
``domains``, ``runtime`` (robot side, no rclpy), ``sim``/``logs``, ``nodes`` (the only
rclpy importers), ``apps`` (CLI, experiments, benchmarks, plots).

The names are loaded on first use (PEP 562), so ``import rsr_ros`` (and every ``rsr``
command, which imports the package first) does not pay for numpy, scipy and the games
until a name is used.
"""
import importlib

from rsr_ros.version import __version__

#: Public name → (module, attribute) it is loaded from on first use.
_API = {
    'Bundle': ('rsr_ros.bundle.format', 'Bundle'),
    'ControlStep': ('rsr_ros.core.controller', 'ControlStep'),
    'Decision': ('rsr_ros.runtime.mission', 'Decision'),
    'load_bundle': ('rsr_ros.bundle.format', 'load'),
    'MissionRuntime': ('rsr_ros.runtime.mission', 'MissionRuntime'),
    'SwitchDecision': ('rsr_ros.core.switching', 'SwitchDecision'),
    'SwitchedController': ('rsr_ros.core.controller', 'SwitchedController'),
    'Switcher': ('rsr_ros.core.switching', 'Switcher'),
}
#: Subpackages reachable as attributes (``rsr_ros.domains.get``) after ``import rsr_ros``.
_SUBPACKAGES = ('apps', 'bundle', 'core', 'domains', 'logs', 'nodes', 'runtime', 'sim',
                'specs')

__all__ = ['__version__', 'Bundle', 'ControlStep', 'Decision', 'domains', 'load_bundle',
           'MissionRuntime', 'SwitchDecision', 'SwitchedController', 'Switcher']


def __getattr__(name: str):
    """Load a public name or a subpackage on first use (then it is a plain attribute)."""
    if name in _API:
        module, attr = _API[name]
        value = getattr(importlib.import_module(module), attr)
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f'{__name__}.{name}')
    else:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_API) | set(_SUBPACKAGES))
