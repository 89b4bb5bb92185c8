"""What the plant's event history costs in memory: resident memory of one process after it
published N events (a typical plant event, ~0.3 kB of CDR) on a writer with the plant's
``EVENTS_QOS`` (transient local, history 10 000) against a volatile depth-100 writer, each in a
fresh process of its own (same run), in a ROS_DOMAIN_ID leased for the run on localhost
discovery.

    python -m bench.bench_event_history [--events 12000]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

from servo_backlash.launching.domains import from_this_process, lease_domain_id
from servo_backlash.launching.processes import ros_environment

_CHILD = """
import json, os, sys
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.qos import QoSProfile, ReliabilityPolicy
from servo_backlash.nodes.interface import EVENTS_QOS

def resident_mb():
    with open('/proc/self/statm') as handle:
        return int(handle.read().split()[1]) * os.sysconf('SC_PAGE_SIZE') / 1e6

rclpy.init()
node = rclpy.create_node('bench_event_history')
qos = EVENTS_QOS if sys.argv[1] == 'history' else QoSProfile(
    depth=100, reliability=ReliabilityPolicy.RELIABLE)
publisher = node.create_publisher(DiagnosticStatus, 'events', qos)
message = DiagnosticStatus(
    name='reversal', hardware_id='servo_plant',
    message='reversal at t = 1.234567890 s: motor 1.234567 rad, load 1.234567 rad',
    values=[KeyValue(key=key, value=repr(1.2345678901234567)) for key in (
        'time', 'stamp_ns', 'motor_angle', 'motor_velocity', 'load_angle', 'input_angle',
        'motor_mode', 'coupling')])
before = resident_mb()
for _ in range(int(sys.argv[2])):
    publisher.publish(message)
print(json.dumps({'writer': sys.argv[1], 'added_mb': resident_mb() - before}))
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--events', type=int, default=12_000)
    args = parser.parse_args()
    with lease_domain_id(from_this_process()) as lease:
        env = ros_environment(lease.domain_id)
        for writer in ('history', 'volatile'):
            out = subprocess.run([sys.executable, '-c', _CHILD, writer, str(args.events)],
                                 env=env, capture_output=True, text=True, check=True).stdout
            result = json.loads(out.strip().splitlines()[-1])
            print(f"{result['writer']:>9} writer: +{result['added_mb']:.1f} MB resident "
                  f'after {args.events} events')
    return 0


if __name__ == '__main__':
    sys.exit(main())
