"""MCAP recording and reading of ROS 2 messages (profile ros2, CDR), without rclpy.

Writer: ``McapRecorder`` (writer.py) stores raw CDR bytes with full ``ros2msg`` schemas
(schemas.py), QoS metadata (qos.py), periodic fsync, rotation and never-overwrite
(files.py). Reader: ``read_series`` (reader.py) for the replay analysis, on a sequential
scan (mcap_scan.py) and vectorised CDR decoding (cdr.py). ``recover_file`` (recover.py)
completes a recording cut by a kill.
"""

from __future__ import annotations

from servo_backlash.recording.errors import RecordingError
from servo_backlash.recording.files import unique_path
from servo_backlash.recording.qos import qos_profile_yaml, qos_yaml_from_rclpy
from servo_backlash.recording.reader import read_series, ReplaySeries
from servo_backlash.recording.recover import recover_file, RecoveryReport
from servo_backlash.recording.schemas import message_definition, MessageDefinition
from servo_backlash.recording.writer import McapRecorder

__all__ = [
    'McapRecorder', 'RecordingError', 'ReplaySeries', 'RecoveryReport', 'MessageDefinition',
    'message_definition', 'qos_profile_yaml', 'qos_yaml_from_rclpy', 'read_series',
    'recover_file', 'unique_path',
]
