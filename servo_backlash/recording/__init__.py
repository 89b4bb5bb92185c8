"""MCAP recording and reading of ROS 2 messages (profile ros2, CDR), without rclpy.

Writer: ``McapRecorder`` (writer.py). Reader: ``read_series`` (reader.py), one pass
(mcap_scan.py) with vectorised CDR decoding (cdr.py); ``recover_file`` (recover.py) completes a
recording cut by a kill. The analysis of a recording as a library, ``load_recording`` (load.py)
and ``analyze_recording`` (analyze.py): docs/cli.md#from-python.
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
