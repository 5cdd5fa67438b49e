"""rsr_ros: near-optimal reactive synthesis incorporating runtime information.

The public Python API (README "Python API"): load a strategy bundle, build the switched
controller or the robot's mission runtime, pick a domain::

    bundle = rsr_ros.load_bundle(path)
    controller = rsr_ros.SwitchedController.from_bundle(bundle, domain.game)
    runtime = rsr_ros.MissionRuntime(bundle, rsr_ros.domains.get('service_robot'))

The layers (docs/CONVENTIONS.md): ``core`` (paper maths), ``specs``/``bundle`` (formats),
``domains``, ``runtime`` (robot side, no rclpy), ``sim``/``logs``, ``nodes`` (the only
rclpy importers), ``apps`` (CLI, experiments, benchmarks, plots).
"""
from rsr_ros import domains
from rsr_ros.bundle.format import Bundle, load as load_bundle
from rsr_ros.core.controller import ControlStep, SwitchedController
from rsr_ros.core.switching import SwitchDecision, Switcher
from rsr_ros.runtime.mission import Decision, MissionRuntime
from rsr_ros.version import __version__

__all__ = ['__version__', 'Bundle', 'ControlStep', 'Decision', 'domains', 'load_bundle',
           'MissionRuntime', 'SwitchDecision', 'SwitchedController', 'Switcher']
