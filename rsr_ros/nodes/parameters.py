"""A node's parameters from one table: declared together, read as a dict, checked by one
function at start and on every set (the rejection's reason names the parameter), applied
after a successful set."""
from __future__ import annotations

from rcl_interfaces.msg import SetParametersResult

from rsr_ros.errors import ConfigError


class ParameterTable:
    """The parameters ``table`` (``{name: (default, ParameterDescriptor)}``) of ``node``.

    ``check(values)`` raises ConfigError naming a bad value; it runs on the declared values
    here (a bad start-up value raises, and the node's ``main`` exits 2 with that line) and
    in the on-set callback, on the values a set would leave.  ``apply(values, names)``, if
    given, runs after a successful set with the new values and the names that were set.
    """

    def __init__(self, node, table: dict, check, apply=None):
        self._node, self.table, self._check, self._apply = node, table, check, apply
        for name, (default, descriptor) in table.items():
            node.declare_parameter(name, default, descriptor)
        check(self.values())
        node.add_on_set_parameters_callback(self._validate)
        if apply is not None:
            node.add_post_set_parameters_callback(self._applied)

    def values(self, overrides=()) -> dict:
        """The table's current values, with a pending set's ``overrides`` applied."""
        values = {name: self._node.get_parameter(name).value for name in self.table}
        values.update({p.name: p.value for p in overrides if p.name in self.table})
        return values

    def _validate(self, parameters) -> SetParametersResult:
        """On-set callback: accept only values ``check`` accepts; the reason names the bad one."""
        try:
            self._check(self.values(parameters))
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except TypeError as exc:
            return SetParametersResult(successful=False, reason=f'wrong type: {exc}')
        return SetParametersResult(successful=True)

    def _applied(self, parameters) -> None:
        names = {p.name for p in parameters} & self.table.keys()
        if names:
            self._apply(self.values(), names)
