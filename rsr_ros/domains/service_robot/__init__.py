"""The service-robot domain of paper §V-A (docs/service_robot.md): the knowledge game
(``game``), the domain object with its costs, synthesis and bundle (``domain``), the
battery (``battery``) and sensing (``sensing``) models, the floor plan (``floorplan``),
exact synthesis by the knowledge DP (``knowledge_dp``) and the scaling benchmark's rooms
(``apartment``).

The names below are imported on first use (PEP 562): a process that needs only a part,
e.g. the simulator its floor plan, does not pay for the domain's scipy.optimize machinery.
"""
import importlib

#: public name -> the submodule that defines it
_WHERE = {'ServiceRobot': 'domain', 'ServiceRobotRobust': 'domain',
          **dict.fromkeys(('FOUND', 'HERE', 'INPUTS', 'NONE', 'NOT_HERE', 'PHASES',
                           'PremiseWarning', 'RETURN', 'SEARCH'), 'game')}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    """Import a public name's submodule on first use."""
    if name not in _WHERE:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(importlib.import_module(f'{__name__}.{_WHERE[name]}'), name)
    globals()[name] = value
    return value


def __dir__():
    """The module's names, the lazy ones included."""
    return sorted(set(globals()) | set(_WHERE))
