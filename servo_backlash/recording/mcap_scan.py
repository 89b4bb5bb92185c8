"""One sequential pass over an MCAP file, needing neither its summary nor its footer.

mcap's ``StreamReader`` frames the records; each Chunk is decompressed here and its messages
found from the Message Index records after it (read by numpy: no per-message Python), else by
walking the chunk, and passed per channel to a sink as (buffer, record offsets). The pass stops
at DataEnd, the end of the file or the first unreadable record; a chunk whose CRC or
decompression fails is skipped; a valid summary stands in for damaged Schema and Channel
records and lets the pass go on at the next chunk (docs/cli.md#from-python). ``problems``
lists what went wrong (a ``Truncation`` for a file cut short, else damage:
``errors.condition``); ``complete``: DataEnd and a valid Footer reached cleanly.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import io
import os
import struct
from typing import Any, BinaryIO
import zlib

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
import numpy as np
from numpy.typing import NDArray

from servo_backlash.recording.errors import condition, empty_file, RecordingError, Truncation

__all__ = ['ChannelInfo', 'ScanResult', 'MessageSink', 'Progress', 'scan', 'MAGIC',
           'RECORD_PREFIX', 'MESSAGE_HEADER', 'SEQUENCE_AT', 'LOG_TIME_AT', 'PUBLISH_TIME_AT']

MAGIC = b'\x89MCAP0\r\n'
RECORD_PREFIX = 9  # every record: opcode (1) and body length (8), then the body
# A Message record's body: channel id (2) at 9, sequence (4) at 11, log time (8) at 15,
# publish time (8) at 23, then the message data at MESSAGE_HEADER.
MESSAGE_HEADER = 31
CHANNEL_AT, SEQUENCE_AT, LOG_TIME_AT, PUBLISH_TIME_AT = 9, 11, 15, 23
_U64 = struct.Struct('<Q')
_FOOTER_BODY = 20  # summary start, summary offset start (uint64 each), summary CRC (uint32)
_FOOTER_TAIL = RECORD_PREFIX + _FOOTER_BODY + len(MAGIC)
_LOOSE_BATCH = 4 << 20
_NO_SCHEMA = Schema(id=0, data=b'', encoding='', name='')


@dataclass(frozen=True)
class ChannelInfo:
    """A Channel record joined with its Schema's name and encoding."""

    channel_id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    metadata: dict[str, str]
    schema_data: bytes = b''


MessageSink = Callable[[ChannelInfo, NDArray[np.uint8], NDArray[np.int64]], None]
Progress = Callable[[int, int], None]


@dataclass
class ScanResult:
    """What one pass found (message data itself went to the sink)."""

    profile: str | None = None
    library: str | None = None
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    message_counts: dict[int, int] = field(default_factory=dict)
    first_log_ns: int | None = None
    complete: bool = False
    problems: list[str] = field(default_factory=list)

    @property
    def condition(self) -> str:
        """'complete', else 'truncated' or 'damaged' (``errors.condition``)."""
        return 'complete' if self.complete else condition(self.problems)


@dataclass(frozen=True)
class _RawIndex:
    body: bytes  # a Message Index record's body: channel id, byte count, (time, offset)s


class _Records(StreamReader):
    """``StreamReader`` keeping Message Index records as bytes: mcap parses each entry in
    Python, which costs more than the whole pass (bench_reading, 'mcap framing + index').
    Overrides ``_read_record`` of mcap 1.6 (pinned in requirements.txt)."""

    def _read_record(self, opcode: int, length: int) -> Any:
        if opcode == Opcode.MESSAGE_INDEX:
            return _RawIndex(self._stream.read(length))
        return super()._read_record(opcode, length)


def _decompress(chunk: Chunk) -> bytes:
    """The chunk's records; ImportError if its compressor is not installed."""
    if chunk.compression == '':
        return chunk.data
    if chunk.compression == 'lz4':
        import lz4.frame
        return bytes(lz4.frame.decompress(chunk.data))
    if chunk.compression == 'zstd':
        import zstandard
        return bytes(zstandard.decompress(chunk.data, max_output_size=chunk.uncompressed_size))
    raise ValueError(f'unsupported compression {chunk.compression!r}')


class _Scanner:
    def __init__(self, sink: MessageSink, batch_end: Callable[[], None] | None) -> None:
        self.sink = sink
        self.batch_end = batch_end
        self.result = ScanResult()
        self.schemas: dict[int, Schema] = {}
        self.loose = bytearray()

    def problem(self, text: str) -> None:
        """Damage inside the file (a ``Truncation`` for a file cut short)."""
        self.result.problems.append(text)

    def record(self, record: Any) -> None:
        """A Header, Schema, Channel, Metadata or loose Message record."""
        if isinstance(record, Header):
            self.result.profile, self.result.library = record.profile, record.library
        elif isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            schema = self.schemas.get(record.schema_id, _NO_SCHEMA)
            self.result.channels[record.id] = ChannelInfo(
                record.id, record.topic, record.message_encoding, schema.name,
                schema.encoding, record.metadata, schema.data)
        elif isinstance(record, Metadata):
            self.result.metadata.setdefault(record.name, {}).update(record.metadata)
        elif isinstance(record, Message):
            self.loose += struct.pack('<BQHIQQ', Opcode.MESSAGE,
                                      MESSAGE_HEADER - RECORD_PREFIX + len(record.data),
                                      record.channel_id, record.sequence, record.log_time,
                                      record.publish_time) + record.data
            if len(self.loose) > _LOOSE_BATCH:
                self.flush_loose()

    # -- messages --------------------------------------------------------------------
    def deliver(self, buffer: NDArray[np.uint8], by_channel: dict[int, NDArray[np.int64]],
                first_log_ns: int) -> None:
        if not by_channel:
            return
        known = self.result.first_log_ns
        self.result.first_log_ns = first_log_ns if known is None else min(known, first_log_ns)
        for channel_id, offsets in by_channel.items():
            counts = self.result.message_counts
            counts[channel_id] = counts.get(channel_id, 0) + len(offsets)
            info = self.result.channels.get(channel_id)
            if info is None:
                self.problem(f'{len(offsets)} messages on channel {channel_id}, which no '
                             f'Channel record describes; left out')
                continue
            self.sink(info, buffer, offsets)
        if self.batch_end is not None:
            self.batch_end()

    def walk(self, raw: bytes, start: int, end: int,
             collect: dict[int, list[int]] | None) -> bool:
        """Parse the records in raw[start:end]; Message offsets go to ``collect``.

        Returns False if a record is cut or (with ``collect`` None) a Message is met.
        """
        unpack_u64 = _U64.unpack_from
        position = start
        while position < end:
            if position + RECORD_PREFIX > end:
                return False
            opcode = raw[position]
            body = position + RECORD_PREFIX
            following = body + unpack_u64(raw, position + 1)[0]
            if following > end:
                return False
            if opcode == Opcode.MESSAGE:
                if collect is None:
                    return False
                channel_id = int.from_bytes(raw[body:body + 2], 'little')
                collect.setdefault(channel_id, []).append(position)
            elif opcode in (Opcode.CHANNEL, Opcode.SCHEMA):
                stream = ReadDataStream(io.BytesIO(raw[body:following]))
                try:
                    self.record((Channel if opcode == Opcode.CHANNEL else Schema).read(stream))
                except (McapError, struct.error, UnicodeDecodeError):
                    return False
            position = following
        return True

    def indexed(self, raw: bytes, buffer: NDArray[np.uint8], indexes: list[bytes]
                ) -> dict[int, NDArray[np.int64]] | None:
        """Message offsets from the chunk's Message Index records; None if unusable."""
        by_channel: dict[int, NDArray[np.int64]] = {}
        for body in indexes:
            channel_id, size = struct.unpack_from('<HI', body, 0)
            if size % 16 or 6 + size > len(body):
                return None
            pairs = np.frombuffer(body, dtype='<u8', count=size // 8, offset=6)
            by_channel[channel_id] = pairs[1::2].astype(np.int64)
        offsets = np.sort(np.concatenate(list(by_channel.values())))
        if (not offsets.size or offsets[-1] > len(buffer) - MESSAGE_HEADER
                or offsets[0] < 0 or np.any(buffer[offsets] != Opcode.MESSAGE)):
            return None
        index = offsets[:, None] + np.arange(1, RECORD_PREFIX, dtype=np.int64)[None, :]
        ends = offsets + RECORD_PREFIX + buffer[index].view('<u8').reshape(-1).astype(np.int64)
        gap_starts = np.concatenate(([0], ends))
        gap_ends = np.concatenate((offsets, [len(buffer)]))
        if np.any(gap_starts > gap_ends):
            return None
        for gap in np.flatnonzero(gap_starts < gap_ends):
            if not self.walk(raw, int(gap_starts[gap]), int(gap_ends[gap]), None):
                return None
        for channel_id, channel_offsets in by_channel.items():
            ids = buffer[channel_offsets[:, None] + np.arange(CHANNEL_AT, SEQUENCE_AT)[None, :]]
            if np.any(ids.view('<u2').reshape(-1) != channel_id):
                return None
        return by_channel

    def chunk(self, chunk: Chunk, indexes: list[bytes] | None, offset: int) -> None:
        try:
            raw = _decompress(chunk)
            if len(raw) != chunk.uncompressed_size:
                raise ValueError(f'{len(raw)} bytes decompressed, '
                                 f'{chunk.uncompressed_size} expected')
            if chunk.uncompressed_crc and zlib.crc32(raw) != chunk.uncompressed_crc:
                raise ValueError('CRC mismatch')
        except Exception as error:  # noqa: BLE001 - any damage: skip this chunk
            lost = sum(struct.unpack_from('<HI', body, 0)[1] // 16 for body in indexes or ()
                       if len(body) >= 6)
            self.problem(f'chunk at byte {offset} unreadable ({error}); skipped'
                         + (f', its {lost} messages lost' if lost else ''))
            return
        buffer = np.frombuffer(raw, dtype=np.uint8)
        by_channel = self.indexed(raw, buffer, indexes) if indexes else None
        if by_channel is None:
            collect: dict[int, list[int]] = {}
            if not self.walk(raw, 0, len(raw), collect):
                self.problem(f'chunk at byte {offset} holds a garbled record; read up to it')
            by_channel = {k: np.asarray(v, dtype=np.int64) for k, v in collect.items()}
        self.deliver(buffer, by_channel, chunk.message_start_time)

    def flush_loose(self) -> None:
        if not self.loose:
            return
        raw, self.loose = bytes(self.loose), bytearray()
        collect: dict[int, list[int]] = {}
        self.walk(raw, 0, len(raw), collect)
        buffer = np.frombuffer(raw, dtype=np.uint8)
        by_channel = {k: np.asarray(v, dtype=np.int64) for k, v in collect.items()}
        starts = np.concatenate(list(by_channel.values()))
        index = starts[:, None] + np.arange(LOG_TIME_AT, PUBLISH_TIME_AT)[None, :]
        self.deliver(buffer, by_channel, int(buffer[index].view('<u8').min()))


@dataclass(frozen=True)
class _Summary:
    """What the summary section holds for a pass over a damaged data section."""

    schemas: list[Schema]
    channels: list[Channel]
    chunk_starts: list[int]  # offsets of the Chunk records, ascending


def _footer(stream: BinaryIO, size: int) -> tuple[int, int] | None:
    """(summary start, summary CRC) if the file ends with a Footer record and the magic."""
    if size < len(MAGIC) + _FOOTER_TAIL:
        return None
    stream.seek(size - _FOOTER_TAIL)
    data = stream.read(_FOOTER_TAIL)
    if not (data[-len(MAGIC):] == MAGIC and data[0] == Opcode.FOOTER
            and _U64.unpack_from(data, 1)[0] == _FOOTER_BODY):
        return None
    summary_start, = _U64.unpack_from(data, RECORD_PREFIX)
    summary_crc, = struct.unpack_from('<I', data, RECORD_PREFIX + 16)
    return summary_start, summary_crc


def _summary(scanner: _Scanner, stream: BinaryIO, size: int, footer: tuple[int, int]
             ) -> _Summary | None:
    """The summary's Schema, Channel and Chunk Index records; None if there is no summary
    or it cannot be trusted (a damage problem then says why)."""
    start, crc = footer
    end = size - _FOOTER_TAIL  # where the Footer record starts
    if start == 0:
        return None
    if not len(MAGIC) < start <= end:
        scanner.problem(f'the Footer gives the summary start {start}, outside the file; '
                        f'summary not used')
        return None
    stream.seek(start)
    data = stream.read(end - start)
    footer_head = stream.read(RECORD_PREFIX + 16)  # the Footer up to its CRC field
    if crc and zlib.crc32(footer_head, zlib.crc32(data)) != crc:
        scanner.problem(f'summary at byte {start} fails its CRC; summary not used')
        return None
    summary = _Summary([], [], [])
    position = 0
    try:
        while position < len(data):
            opcode = data[position]
            body = position + RECORD_PREFIX
            following = body + _U64.unpack_from(data, position + 1)[0]
            if following > len(data):
                raise ValueError('a record runs past the Footer')
            record = ReadDataStream(io.BytesIO(data[body:following]))
            if opcode == Opcode.SCHEMA:
                summary.schemas.append(Schema.read(record))
            elif opcode == Opcode.CHANNEL:
                summary.channels.append(Channel.read(record))
            elif opcode == Opcode.CHUNK_INDEX:
                summary.chunk_starts.append(_U64.unpack_from(data, body + 16)[0])
            position = following
    except (McapError, struct.error, UnicodeDecodeError, ValueError) as error:
        scanner.problem(f'summary record at byte {start + position} is garbled ({error}); '
                        f'summary not used')
        return None
    summary.chunk_starts.sort()
    return summary


def scan(path: str | os.PathLike[str], sink: MessageSink, progress: Progress | None = None,
         batch_end: Callable[[], None] | None = None) -> ScanResult:
    """Read ``path`` once; RecordingError if it is empty or does not start like an MCAP
    file.

    ``sink`` gets each chunk's messages channel by channel, then ``batch_end()`` is called.
    """
    scanner = _Scanner(sink, batch_end)
    result = scanner.result
    try:
        stream = open(path, 'rb')
    except OSError as error:
        raise RecordingError(f'cannot open {path}: {error.strerror or error}') from error
    with stream:
        size = os.fstat(stream.fileno()).st_size
        if size == 0:
            raise RecordingError(empty_file(path))
        head = stream.read(len(MAGIC))
        if head != MAGIC[:len(head)]:
            raise RecordingError(f'{path} is not an MCAP file (bad magic)')
        if len(head) < len(MAGIC):
            scanner.problem(Truncation(f'cut short at byte {size}, inside the magic: '
                                       f'no MCAP data'))
            return result
        footer = _footer(stream, size)
        summary = None if footer is None else _summary(scanner, stream, size, footer)
        if summary is not None:
            for record in (*summary.schemas, *summary.channels):
                scanner.record(record)
        stream.seek(len(MAGIC))
        data_end = _read_data_section(scanner, stream, size, progress, footer is not None,
                                      summary.chunk_starts if summary is not None else [])
        result.complete = data_end and footer is not None and not result.problems
        if data_end and footer is None:
            scanner.problem('no Footer and magic at the end of the file, after its data '
                            'section')
        elif footer is None and not any(isinstance(p, Truncation) for p in result.problems):
            scanner.problem(Truncation(
                'no footer: the recording was not finished (killed or cut)'))
    return result


def _cut_short(stream: BinaryIO, position: int, size: int) -> bool:
    """The record at ``position`` would run past the end of the file."""
    if size - position < RECORD_PREFIX:
        return True
    stream.seek(position + 1)
    length, = _U64.unpack(stream.read(8))
    return position + RECORD_PREFIX + length > size


def _read_data_section(scanner: _Scanner, stream: BinaryIO, size: int,
                       progress: Progress | None, footer: bool, chunk_starts: list[int]
                       ) -> bool:
    """Returns True if DataEnd was reached. After a record it cannot read, the pass goes on
    at the next of ``chunk_starts`` (the summary's chunks), if any."""
    position = len(MAGIC)
    while True:
        reached_end, failure = _read_records(scanner, stream, size, progress, position)
        if failure is None:
            break
        at, reason, end_of_file = failure
        if not footer and (end_of_file or _cut_short(stream, at, size)):
            scanner.problem(Truncation(
                f'cut short at byte {size}, inside the record at byte {at}; read up to it'))
            break
        following = [start for start in chunk_starts if start > at]
        if not following:
            scanner.problem(f'record at byte {at} is garbled ({reason}); read up to it')
            break
        position = following[0]
        scanner.problem(f'record at byte {at} is garbled ({reason}); read on from the next '
                        f'chunk, at byte {position}')
        stream.seek(position)
    scanner.flush_loose()
    if progress is not None:
        progress(size, size)
    return reached_end


def _read_records(scanner: _Scanner, stream: BinaryIO, size: int, progress: Progress | None,
                  position: int) -> tuple[bool, tuple[int, str, bool] | None]:
    """Read the records from ``position`` (the stream is there) to DataEnd or the first
    record that cannot be read: (DataEnd reached, None) or (False, (offset of that record,
    why, the file ended inside it))."""
    pending: tuple[Chunk, int] | None = None
    indexes: list[bytes] = []
    reached_end = False
    failure: tuple[int, str, bool] | None = None
    records = iter(_Records(stream, skip_magic=True, emit_chunks=True,
                            record_size_limit=size).records)
    while True:
        try:
            record = next(records)
        except StopIteration:
            break
        except EndOfFile:
            if position < size:
                failure = (position, 'the file ends inside it', True)
            break
        except Exception as error:  # noqa: BLE001 - a cut or garbled record ends the pass
            failure = (position, f'{type(error).__name__}: {error}'.rstrip(': '), False)
            break
        if position == len(MAGIC) and not isinstance(record, Header):
            scanner.problem(f'no Header record at byte {position}, after the magic')
            break
        if pending is not None and not isinstance(record, _RawIndex):
            scanner.chunk(pending[0], indexes, pending[1])
            pending, indexes = None, []
            if progress is not None:
                progress(position, size)
        if isinstance(record, (DataEnd, Footer)):
            reached_end = isinstance(record, DataEnd)
            break
        if isinstance(record, Chunk):
            pending = (record, position)
        elif isinstance(record, _RawIndex):
            if pending is not None:
                indexes.append(record.body)
        else:
            scanner.record(record)
        position = stream.tell()
    if pending is not None:
        scanner.chunk(pending[0], indexes if reached_end else None, pending[1])
    return reached_end, failure
