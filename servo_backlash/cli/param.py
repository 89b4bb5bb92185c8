"""``servo-backlash param get|set|list``: a node's parameters through its standard services
``<node>/get_parameters``, ``<node>/set_parameters`` and ``<node>/list_parameters``
(rcl_interfaces; what ``ros2 param`` does on a full ROS install).

A VALUE is read as ``ros2 param set`` reads it: a YAML scalar gives a bool, an integer, a
double or a string; a YAML list of bools, integers, doubles or strings the array of that type;
anything else (a list of mixed types, a mapping, text that is not YAML) the string as given.
One difference: a number in exponent form without a point (``1e-3``) is a double, as in YAML
1.2, where PyYAML (YAML 1.1, hence ``ros2 param set``) reads a string.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import difflib
import functools
import math
import re
import sys
from typing import Any

from servo_backlash.cli.common import add_target_flags, start_client
from servo_backlash.cli.main import CliError
from servo_backlash.cli.step import NUMBER_LIKE

__all__ = ['command', 'format_value', 'open_caller', 'parse_value', 'register', 'shown']

_INT64 = (-2**63, 2**63 - 1)
# The floats of YAML 1.2 that YAML 1.1 reads as strings: an exponent without a point.
_EXPONENT = re.compile(r'^[-+]?[0-9]+[eE][-+]?[0-9]+$')


@functools.cache
def _loader() -> Any:
    """PyYAML's SafeLoader that reads ``_EXPONENT`` plain scalars as floats (not quoted ones)."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver('tag:yaml.org,2002:float', _EXPONENT, list('-+0123456789'))
    return Loader


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'param', help='get, set or list a node\'s parameters',
        description='Get, set or list the parameters of a running node (e.g. '
        '/servo/servo_plant) through its get_parameters, set_parameters and list_parameters '
        'services.')
    verbs = parser.add_subparsers(dest='verb', metavar='VERB', parser_class=type(parser))
    verbs.required = True
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument('node', metavar='NODE',
                        help='the node: a full name such as /servo/servo_plant, or a name in '
                        'the namespace of --ns')
    add_target_flags(common, 'the node\'s service, and again for each answer',
                     'the namespace of a NODE given without one (default: root; a --ros-args '
                     '-r __ns:=NS remap does the same)')
    get = verbs.add_parser('get', parents=[common], help='print one parameter\'s value',
                           description='Print the value and type of parameter NAME.')
    get.add_argument('name', metavar='NAME', help='the parameter')
    set_ = verbs.add_parser(
        'set', parents=[common], help='set one parameter',
        description='Set parameter NAME to VALUE (read as YAML, as ros2 param set does) and '
        'print the value the node holds then, or the reason it refused.')
    set_.add_argument('name', metavar='NAME', help='the parameter')
    set_.add_argument('value', metavar='VALUE',
                      help='the new value: 1.5, 3, true, auto, "[a, b]"')
    set_._negative_number_matcher = NUMBER_LIKE
    verbs.add_parser('list', parents=[common], help='print the node\'s parameter names',
                     description='Print the names of the node\'s parameters, one a line.')
    parser.set_defaults(handler=lambda a: command(
        a.verb, a.node, getattr(a, 'name', None), getattr(a, 'value', None), a.ns, a.timeout,
        a.ros_args))


def parse_value(text: str) -> Any:
    """The rcl_interfaces ParameterValue that ``text`` gives (see the module docstring);
    CliError for an integer beyond 64 bits."""
    from rcl_interfaces.msg import ParameterType as T
    from rcl_interfaces.msg import ParameterValue
    import yaml

    try:
        loaded = yaml.load(text, Loader=_loader())  # (a SafeLoader)
    except yaml.YAMLError:
        loaded = text
    # (Python type, scalar type, array type, field stem); bool first: a bool is an int to
    # Python, and an empty list is a bool array, as for ros2 param set.
    kinds = ((bool, T.PARAMETER_BOOL, T.PARAMETER_BOOL_ARRAY, 'bool'),
             (int, T.PARAMETER_INTEGER, T.PARAMETER_INTEGER_ARRAY, 'integer'),
             (float, T.PARAMETER_DOUBLE, T.PARAMETER_DOUBLE_ARRAY, 'double'),
             (str, T.PARAMETER_STRING, T.PARAMETER_STRING_ARRAY, 'string'))
    is_list = isinstance(loaded, list)
    items = loaded if is_list else [loaded]
    value = ParameterValue(type=T.PARAMETER_STRING, string_value=text)
    for kind, scalar, array, field in kinds:
        if all(isinstance(item, kind) and (kind is bool or not isinstance(item, bool))
               for item in items):
            if kind is int and not all(_INT64[0] <= item <= _INT64[1] for item in items):
                raise CliError(f'VALUE {text!r}: beyond the 64-bit integer range')
            value = ParameterValue(type=array if is_list else scalar)
            setattr(value, f'{field}_array_value' if is_list else f'{field}_value', loaded)
            break
    return value


def _text(item: Any) -> str:
    """One value as YAML reads it back."""
    import yaml

    if isinstance(item, bool):
        return 'true' if item else 'false'
    if isinstance(item, float):
        if math.isnan(item):
            return '.nan'
        return repr(item) if math.isfinite(item) else ('.inf' if item > 0 else '-.inf')
    if isinstance(item, str):
        try:
            plain = yaml.safe_load(item) == item
        except yaml.YAMLError:
            plain = False
        return item if plain and item else repr(item)
    return str(item)


def shown(value: Any) -> str:
    """A ParameterValue as YAML would write it inline (``set`` takes it back): ``2.5``,
    ``auto``, ``'true'`` (a string), ``[a, b]``; ``not set`` for none."""
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import parameter_value_to_python

    if value.type == ParameterType.PARAMETER_NOT_SET:
        return 'not set'
    python = parameter_value_to_python(value)
    if isinstance(python, str) or not hasattr(python, '__iter__'):
        return _text(python)
    return '[' + ', '.join(_text(item) for item in python) + ']'


def format_value(value: Any) -> str:
    """``shown(value)`` and its type: ``2.5 (double)``, ``[a, b] (string_array)``."""
    from rclpy.parameter import Parameter

    return f'{shown(value)} ({Parameter.Type(value.type).name.lower()})'


def open_caller(namespace: str, ros_args: Sequence[str], name: str) -> Any:
    """A ServiceCaller node ``name`` in ``namespace``; CliError for a namespace that is not a
    ROS name or bad --ros-args."""
    from servo_backlash.nodes.client import ServiceCaller

    return start_client(lambda: ServiceCaller(name, namespace, args=ros_args), namespace,
                        ros_args)


def _node_name(node: str, namespace: str) -> str:
    """The full name of ``node`` (relative: in ``namespace``); CliError if it is none."""
    from rclpy.exceptions import NameValidationException
    from rclpy.validate_full_topic_name import validate_full_topic_name
    from rclpy.validate_node_name import validate_node_name

    from servo_backlash.nodes.client import topic_in

    full = node if node.startswith('/') else topic_in(namespace, node)
    try:
        validate_full_topic_name(full)
        validate_node_name(full.rsplit('/', 1)[-1])
    except NameValidationException as error:
        raise CliError(f'NODE {node!r}: {str(error).splitlines()[0]}') from None
    return full


class _Parameters:
    """The parameter services of node ``full`` through ``caller``."""

    def __init__(self, caller: Any, full: str, timeout: float) -> None:
        self.caller, self.full, self.timeout = caller, full, timeout

    def _call(self, srv_type: Any, service: str, request: Any) -> Any:
        from servo_backlash.nodes.client import NoResponse, ServiceUnavailable

        try:
            return self.caller.call(srv_type, f'{self.full}/{service}', request, self.timeout)
        except ServiceUnavailable as error:
            raise CliError(f'no node {self.full} answering on {error.args[0]} within '
                           f'{self.timeout:g} s: is it running, in this ROS_DOMAIN_ID?') from None
        except NoResponse as error:
            raise _Failed(f'{error.args[0]} did not answer within {self.timeout:g} s') from None

    def names(self) -> list[str]:
        from rcl_interfaces.srv import ListParameters

        response = self._call(ListParameters, 'list_parameters', ListParameters.Request())
        return sorted(response.result.names)

    def get(self, name: str) -> Any:
        """The ParameterValue of ``name``; CliError naming the closest name if it has none."""
        from rcl_interfaces.srv import GetParameters

        response = self._call(GetParameters, 'get_parameters',
                              GetParameters.Request(names=[name]))
        if len(response.values) == 1:
            return response.values[0]
        close = difflib.get_close_matches(name, self.names(), n=1)
        hint = f' (did you mean {close[0]!r}?)' if close else ''
        raise CliError(f'{self.full} has no parameter {name!r}{hint}')

    def set(self, name: str, value: Any) -> Any:
        """The SetParametersResult of setting ``name`` to the ParameterValue ``value``."""
        from rcl_interfaces.msg import Parameter as ParameterMsg
        from rcl_interfaces.srv import SetParameters

        response = self._call(SetParameters, 'set_parameters', SetParameters.Request(
            parameters=[ParameterMsg(name=name, value=value)]))
        if len(response.results) != 1:
            raise _Failed(f'{self.full}/set_parameters gave {len(response.results)} results '
                          'for one parameter')
        return response.results[0]


class _Failed(Exception):
    """The call went wrong after the node was found: one line, exit status 1."""


def command(verb: str, node: str, name: str | None = None, value: str | None = None,
            namespace: str = '', timeout: float = 15.0, ros_args: Sequence[str] = ()) -> int:
    """``param get NODE NAME`` (prints ``NAME = VALUE (type)``), ``param set NODE NAME
    VALUE`` (0 once the node took it; 1, with its reason, when it refused) or ``param list
    NODE`` (the names, one a line)."""
    parsed = parse_value(value) if verb == 'set' and value is not None else None
    with open_caller(namespace, ros_args, 'servo_param') as caller:
        full = _node_name(node, caller.node.get_namespace())
        parameters = _Parameters(caller, full, timeout)
        try:
            if verb == 'list':
                print('\n'.join(parameters.names()))
            elif verb == 'get':
                assert name is not None
                print(f'{name} = {format_value(parameters.get(name))}')
            else:
                assert name is not None and parsed is not None
                return _set(parameters, name, parsed)
        except _Failed as error:
            print(f'servo-backlash: error: {error}', file=sys.stderr)
            return 1
    return 0


def _set(parameters: _Parameters, name: str, value: Any) -> int:
    before = parameters.get(name)
    result = parameters.set(name, value)
    if not result.successful:
        print(f'servo-backlash: error: {parameters.full} refused {name} = '
              f'{format_value(value)}: {result.reason or "no reason given"}', file=sys.stderr)
        return 1
    print(f'{name} = {format_value(parameters.get(name))} on {parameters.full} '
          f'(was {shown(before)})')
    return 0
