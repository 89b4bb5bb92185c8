"""Plant and analysis node of servo_backlash with the installed config/servo.yaml.

    ros2 launch servo_backlash servo.launch.py namespace:=/servo record:=false

Launch arguments:
    namespace: ROS namespace of both nodes ('' for the root namespace).
    record: whether the analysis node records to MCAP (its ``record`` parameter; true or false).

The nodes are the ``plant_node`` and ``analysis_node`` executables that setup.py installs to
lib/servo_backlash; their parameters come from share/servo_backlash/config/servo.yaml, whose
``/**/`` keys match them in any namespace. ``record`` is given after the file, so it wins.
"""

from __future__ import annotations

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

PACKAGE = 'servo_backlash'


def generate_launch_description() -> LaunchDescription:
    namespace = LaunchConfiguration('namespace')
    record = LaunchConfiguration('record')
    parameters_file = PathJoinSubstitution([FindPackageShare(PACKAGE), 'config', 'servo.yaml'])
    return LaunchDescription([
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='ROS namespace of the plant and the analysis node, e.g. /servo'),
        DeclareLaunchArgument(
            'record', default_value='true', choices=['true', 'false'],
            description='the analysis node records to MCAP (its record parameter)'),
        Node(package=PACKAGE, executable='plant_node', name='servo_plant',
             namespace=namespace, parameters=[parameters_file], output='screen'),
        Node(package=PACKAGE, executable='analysis_node', name='servo_analysis',
             namespace=namespace, output='screen',
             parameters=[parameters_file, {'record': ParameterValue(record, value_type=bool)}]),
    ])
