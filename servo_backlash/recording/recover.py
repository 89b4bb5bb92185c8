"""``recover_file``: rewrite a killed or damaged recording as a complete MCAP file.

A recorder killed by SIGKILL (or power loss) leaves every chunk flushed before the kill but no
summary or footer, which rosbags and ``ros2 bag`` refuse. ``recover_file(src, dst)`` copies
every readable message (raw CDR, log and publish times, sequence numbers), the schemas as
stored, every channel the source names with its QoS metadata and the Metadata records into a
new complete file, plus a Metadata record ``recovered_from`` saying what was lost; ``src`` is
not modified, and a copy without any message is refused (docs/cli.md#recover).
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from servo_backlash.recording.cdr import record_fields, rows
from servo_backlash.recording.errors import condition_note, RecordingError
from servo_backlash.recording.mcap_scan import (
    ChannelInfo,
    MESSAGE_HEADER,
    PUBLISH_TIME_AT,
    scan,
    SEQUENCE_AT,
)
from servo_backlash.recording.schemas import canonical_type, MessageDefinition
from servo_backlash.recording.writer import McapRecorder

__all__ = ['RecoveryReport', 'recover_file']


@dataclass(frozen=True)
class RecoveryReport:
    """What ``recover_file`` copied: messages, topics, and the source's problems."""

    destination: Path
    messages: int
    topics: tuple[str, ...]
    source_complete: bool
    problems: tuple[str, ...]
    source_condition: str = 'complete'  # or 'truncated', 'damaged' (errors.condition)


class _Copier:
    def __init__(self, recorder: McapRecorder) -> None:
        self.recorder = recorder
        self.batch: list[tuple[int, int, str, bytes, int, int]] = []
        self.known: set[int] = set()
        self.messages = 0

    def channel(self, info: ChannelInfo) -> None:
        """Add ``info``'s channel to the new file (once)."""
        if info.channel_id not in self.known:
            definition = MessageDefinition(canonical_type(info.schema_name),
                                           info.schema_encoding, info.schema_data.decode())
            self.recorder.add_channel(info.topic, info.schema_name,
                                      info.metadata.get('offered_qos_profiles'),
                                      definition=definition)
            self.known.add(info.channel_id)

    def sink(self, info: ChannelInfo, buffer: NDArray[np.uint8],
             offsets: NDArray[np.int64]) -> None:
        self.channel(info)
        log_ns, starts, sizes = record_fields(buffer, offsets)
        header = rows(buffer, offsets, MESSAGE_HEADER)
        sequence = np.ascontiguousarray(
            header[:, SEQUENCE_AT:SEQUENCE_AT + 4]).view('<u4').reshape(-1)
        publish = np.ascontiguousarray(
            header[:, PUBLISH_TIME_AT:MESSAGE_HEADER]).view('<u8').reshape(-1)
        for index in range(len(offsets)):
            start = int(starts[index])
            data = buffer[start:start + int(sizes[index])].tobytes()
            self.batch.append((int(log_ns[index]), int(offsets[index]), info.topic, data,
                               int(publish[index]), int(sequence[index])))

    def batch_end(self) -> None:
        self.batch.sort(key=lambda item: (item[0], item[1]))
        for log_ns, _, topic, data, publish_ns, sequence in self.batch:
            self.recorder.write(topic, data, log_ns, publish_ns, sequence=sequence)
        self.messages += len(self.batch)
        self.batch = []


def recover_file(source: str | os.PathLike[str],
                 destination: str | os.PathLike[str]) -> RecoveryReport:
    """Copy what is readable of ``source`` into the new complete file ``destination``.

    Raises RecordingError if ``source`` is empty, not MCAP, cannot be read or holds no
    readable message, FileExistsError if ``destination`` exists (left untouched). On any
    failure the new file is deleted.
    """
    target = Path(destination)
    recorder = McapRecorder(target, fsync=True)
    try:
        copier = _Copier(recorder)
        result = scan(source, copier.sink, batch_end=copier.batch_end)
        if not copier.messages:
            raise RecordingError(
                f'{source} holds no message; nothing written' if result.complete else
                f'{source}: no message could be read ({condition_note(result.problems)}); '
                f'nothing written')
        for info in result.channels.values():
            if info.schema_name:
                copier.channel(info)
        for name, values in result.metadata.items():
            recorder.add_metadata(name, values)
        recorder.add_metadata('recovered_from', {
            'path': str(source), 'library': result.library or '',
            'complete': str(result.complete).lower(), 'condition': result.condition,
            'problems': '; '.join(result.problems),
            'messages': str(copier.messages)})
        recorder.finish()
    except BaseException:
        recorder.discard()
        raise
    topics = tuple(sorted({result.channels[known].topic for known in copier.known}))
    return RecoveryReport(target, copier.messages, topics, result.complete,
                          tuple(result.problems), result.condition)
