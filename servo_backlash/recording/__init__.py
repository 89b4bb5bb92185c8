"""MCAP recording and reading of ROS 2 messages (profile ros2, CDR), without rclpy.

Writer: ``McapRecorder`` (writer.py) stores raw CDR bytes with full ``ros2msg`` schemas
(schemas.py), QoS metadata (qos.py), periodic fsync, rotation and never-overwrite
(files.py). Reader: ``read_series`` (reader.py), on one pass (mcap_scan.py: mcap's
StreamReader, Message Index entries read by numpy) and vectorised CDR decoding (cdr.py).
``recover_file`` (recover.py) completes a recording cut by a kill.

The analysis of a recording as a library (what ``servo-backlash analyze``, the demo and
``identify`` call): ``load_recording(path, RecordingOptions(...)) -> Recording`` (load.py: the
samples at their header stamps, the input schedule the plant accepted, its exact events) and
``analyze_recording(path, AnalyzeOptions(...)) -> RecordingAnalysis`` (analyze.py: the half
cycles beside eq. 28 and how the run ended).
"""

from __future__ import annotations

from servo_backlash.recording.analyze import analyze_recording, AnalyzeOptions, RecordingAnalysis
from servo_backlash.recording.errors import RecordingError
from servo_backlash.recording.files import unique_path
from servo_backlash.recording.load import load_recording, Recording, RecordingOptions
from servo_backlash.recording.qos import qos_profile_yaml, qos_yaml_from_rclpy
from servo_backlash.recording.reader import read_series, RecordedSeries
from servo_backlash.recording.recover import recover_file, RecoveryReport
from servo_backlash.recording.schemas import message_definition, MessageDefinition
from servo_backlash.recording.writer import McapRecorder

__all__ = [
    'AnalyzeOptions', 'McapRecorder', 'Recording', 'RecordingAnalysis', 'RecordingError',
    'RecordingOptions', 'RecordedSeries', 'RecoveryReport', 'MessageDefinition',
    'analyze_recording', 'load_recording', 'message_definition', 'qos_profile_yaml',
    'qos_yaml_from_rclpy', 'read_series', 'recover_file', 'unique_path',
]
