"""A node's declared parameters, checked at start-up and as one batch at every change.

Both nodes declare their ``ParamSpec``s (parameters.py) through ``NodeParameters``: each value
is checked by its spec, then all together by the node's ``check``; a failure is a
``StartupError`` naming the parameter at start-up, and vetoes a change at run time before any
of it applies (rclpy calls the check per parameter for SetParameters, once for
SetParametersAtomically). After a change ``values`` holds the new values and ``on_change`` gets
the names set. A start-up value of an unknown name is refused with the closest known name,
except the names rclpy owns (docs/ros-interface.md#parameters).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
import difflib
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from servo_backlash.core.model.params import PlantParams
from servo_backlash.nodes.parameters import (
    coerce_integer_overrides,
    declare_all,
    doubles_from_integers,
    ParamSpec,
    PLANT_PHYSICS,
    values_of,
)
from servo_backlash.nodes.runner import StartupError

__all__ = ['NodeParameters', 'physics_from', 'physics_reason', 'unknown_reason']

Check = Callable[[dict[str, Any]], str | None]
Derived = Callable[[dict[str, Any]], Sequence[ParamSpec]]


def physics_from(values: dict[str, Any]) -> PlantParams:
    """The model of the physics parameters in ``values`` (ValueError naming a bad one)."""
    return PlantParams(*(float(values[spec.name]) for spec in PLANT_PHYSICS))


def physics_reason(values: dict[str, Any]) -> str | None:
    """Why the physics parameters in ``values`` make no model, or None."""
    try:
        physics_from(values)
    except (TypeError, ValueError) as error:
        return str(error)
    return None


# Start-up values of parameters rclpy declares only as they are used (QoS overrides).
RCLPY_PREFIXES = ('qos_overrides.',)


def unknown_reason(node: Node, known: Iterable[str]) -> str | None:
    """Why the start-up values given to ``node`` name a parameter that is neither in ``known``
    nor declared on it already nor rclpy's (see the module docstring), or None."""
    overrides = getattr(node, '_parameter_overrides', None)  # name -> Parameter (rclpy)
    if not isinstance(overrides, dict):
        return None
    names = set(known)
    unknown = sorted(name for name in overrides if name not in names
                     and not node.has_parameter(name) and not name.startswith(RCLPY_PREFIXES))
    if not unknown:
        return None
    candidates = sorted(names | set(node.list_parameters([], 0).names))

    def named(name: str) -> str:
        close = difflib.get_close_matches(name, candidates, n=1)
        return f'{name!r} (did you mean {close[0]!r}?)' if close else repr(name)

    plural = 's' if len(unknown) > 1 else ''
    return f'unknown parameter{plural} ' + ', '.join(named(name) for name in unknown)


class NodeParameters:
    """``specs`` declared on ``node`` (see the module docstring). ``check`` gives the reason a
    full set of values (name -> value) is refused, or None; ``on_change`` gets the names set,
    after ``values`` took them; ``derived`` gives the further parameters the start-up values
    call for (the plant's ``<joint>.<name>``), declared after them (StartupError for values
    that make none)."""

    def __init__(self, node: Node, specs: Sequence[ParamSpec], check: Check,
                 on_change: Callable[[set[str]], None], derived: Derived | None = None
                 ) -> None:
        self._specs = {spec.name: spec for spec in specs}
        self._check, self._on_change = check, on_change
        if derived is None:
            self._refuse_unknown(node)
        self._declare(node, specs)
        self.values = values_of(node, specs)
        self._check_each(self.values)
        if derived is not None:
            more = tuple(derived(self.values))
            self._specs.update((spec.name, spec) for spec in more)
            self._refuse_unknown(node)
            self._declare(node, more)
            further = values_of(node, more)
            self._check_each(further)
            self.values.update(further)
        specs = tuple(self._specs.values())
        reason = check(self.values)
        if reason:
            raise StartupError(reason)
        node.add_pre_set_parameters_callback(
            lambda parameters: doubles_from_integers(parameters, specs))
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def _check_each(self, values: dict[str, Any]) -> None:
        for name, value in values.items():
            reason = self._specs[name].check(value)
            if reason:
                raise StartupError(reason)

    def _refuse_unknown(self, node: Node) -> None:
        reason = unknown_reason(node, self._specs)
        if reason:
            raise StartupError(reason)

    @staticmethod
    def _declare(node: Node, specs: Sequence[ParamSpec]) -> None:
        coerce_integer_overrides(node, specs)
        try:
            declare_all(node, specs)
        except Exception as error:  # rclpy's InvalidParameter*Exception: name + reason
            raise StartupError(str(error)) from None

    def _validate(self, parameters: Sequence[Parameter]) -> SetParametersResult:
        """Veto a bad value with the reason; nothing of the call changes."""
        merged = dict(self.values)
        for parameter in parameters:
            spec = self._specs.get(parameter.name)
            if spec is None:
                continue
            if parameter.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(
                    successful=False, reason=f'{parameter.name} cannot be undeclared')
            reason = spec.check(parameter.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            merged[parameter.name] = parameter.value
        reason = self._check(merged)
        return SetParametersResult(successful=reason is None, reason=reason or '')

    def _apply(self, parameters: Sequence[Parameter]) -> None:
        for parameter in parameters:
            if parameter.name in self._specs:
                self.values[parameter.name] = parameter.value
        self._on_change({parameter.name for parameter in parameters})
