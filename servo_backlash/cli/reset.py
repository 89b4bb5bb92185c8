"""``servo-backlash reset``: call the plant's ``reset`` service (std_srvs/Trigger, ``<ns>/reset``;
what ``ros2 service call /servo/reset std_srvs/srv/Trigger`` does on a full ROS install)."""

from __future__ import annotations

from collections.abc import Sequence
import sys
from typing import Any

from servo_backlash.cli.common import add_target_flags
from servo_backlash.cli.main import CliError

__all__ = ['command', 'register']


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'reset', help='return the plant to its initial state',
        description='Call the plant\'s reset service (std_srvs/Trigger, NAMESPACE/reset): it '
        'goes back to its initial angles and input, now; print its answer.')
    add_target_flags(parser, 'the service, and again for its answer')
    parser.set_defaults(handler=lambda a: command(a.ns, a.timeout, a.ros_args))


def command(namespace: str = '', timeout: float = 15.0, ros_args: Sequence[str] = ()) -> int:
    """Reset the plant in ``namespace``: 0 when it did (its message printed), 1 when it
    refused or did not answer, CliError when no service appeared within ``timeout`` s."""
    from std_srvs.srv import Trigger

    from servo_backlash.cli.param import open_caller
    from servo_backlash.nodes.client import NoResponse, ServiceUnavailable

    with open_caller(namespace, ros_args, 'servo_reset') as caller:
        service = caller.node.resolve_service_name('reset')
        try:
            response = caller.call(Trigger, 'reset', Trigger.Request(), timeout)
        except ServiceUnavailable:
            raise CliError(f'no service {service} within {timeout:g} s: is the plant running '
                           'in this namespace and ROS_DOMAIN_ID?') from None
        except NoResponse:
            print(f'servo-backlash: error: {service} did not answer within {timeout:g} s',
                  file=sys.stderr)
            return 1
    if not response.success:
        print(f'servo-backlash: error: {service} refused: {response.message}', file=sys.stderr)
        return 1
    print(f'{service}: {response.message}')
    return 0
