"""One sequential pass over an MCAP file, needing neither its summary nor its footer.

Reads the data section record by record; decompresses each Chunk; finds its Message
records from the Message Index records that follow it (numpy, no per-message Python) or,
without a usable index, by walking the chunk; and hands each channel's messages to a sink
as (buffer, record offsets). Schemas, Channels and Metadata are collected on the way. It
stops at DataEnd, at the end of the file, or at the first record that cannot be read (a cut
or garbled tail); a chunk whose CRC or decompression fails is skipped. What went wrong is
listed in ``problems``; ``complete`` means DataEnd and a valid Footer were reached cleanly.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import importlib
import os
import struct
from typing import Any, BinaryIO
import zlib

import numpy as np
from numpy.typing import NDArray

from servo_backlash.recording.errors import RecordingError

__all__ = ['ChannelInfo', 'ScanResult', 'MessageSink', 'Progress', 'scan', 'MAGIC']

MAGIC = b'\x89MCAP0\r\n'
_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _MESSAGE_INDEX = 1, 2, 3, 4, 5, 6, 7
_METADATA, _DATA_END = 0x0C, 0x0F
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
_LOOSE_BATCH = 4 << 20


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


def _string(view: memoryview, position: int) -> tuple[str, int]:
    (length,) = _U32.unpack_from(view, position)
    end = position + 4 + length
    if end > len(view):
        raise ValueError('string overruns its record')
    return bytes(view[position + 4:end]).decode(), end


def _string_map(view: memoryview, position: int) -> tuple[dict[str, str], int]:
    (size,) = _U32.unpack_from(view, position)
    position += 4
    end = position + size
    result: dict[str, str] = {}
    while position < end:
        key, position = _string(view, position)
        result[key], position = _string(view, position)
    return result, position


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'lz4':
        import lz4.frame
        return bytes(lz4.frame.decompress(data))
    if compression == 'zstd':
        for name in ('zstandard', 'compression.zstd', 'backports.zstd'):
            try:
                module: Any = importlib.import_module(name)
            except ImportError:
                continue
            if name == 'zstandard':
                return bytes(module.decompress(data, max_output_size=size))
            return bytes(module.decompress(data))
        raise ValueError('zstd chunk but no zstd module (zstandard, backports.zstd)')
    raise ValueError(f'unsupported compression {compression!r}')


class _Scanner:
    def __init__(self, sink: MessageSink, batch_end: Callable[[], None] | None) -> None:
        self.sink = sink
        self.batch_end = batch_end
        self.result = ScanResult()
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.loose = bytearray()

    def problem(self, text: str) -> None:
        self.result.problems.append(text)

    # -- records ---------------------------------------------------------------------
    def schema(self, view: memoryview) -> None:
        (schema_id,) = _U16.unpack_from(view, 0)
        name, position = _string(view, 2)
        encoding, position = _string(view, position)
        (size,) = _U32.unpack_from(view, position)
        if position + 4 + size > len(view):
            raise ValueError('schema data overruns its record')
        self.schemas[schema_id] = (name, encoding, bytes(view[position + 4:position + 4 + size]))

    def channel(self, view: memoryview) -> None:
        channel_id, schema_id = struct.unpack_from('<HH', view, 0)
        topic, position = _string(view, 4)
        encoding, position = _string(view, position)
        metadata, _ = _string_map(view, position)
        name, schema_encoding, data = self.schemas.get(schema_id, ('', '', b''))
        self.result.channels[channel_id] = ChannelInfo(
            channel_id, topic, encoding, name, schema_encoding, metadata, data)

    def metadata(self, view: memoryview) -> None:
        name, position = _string(view, 0)
        values, _ = _string_map(view, position)
        self.result.metadata.setdefault(name, {}).update(values)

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
                self.problem(f'{len(offsets)} messages on unknown channel {channel_id}')
                continue
            self.sink(info, buffer, offsets)
        if self.batch_end is not None:
            self.batch_end()

    def walk(self, raw: bytes, start: int, end: int,
             collect: dict[int, list[int]] | None) -> bool:
        """Parse the records in raw[start:end]; Message offsets go to ``collect``.

        Returns False if a record is cut or (with ``collect`` None) a Message is met.
        """
        view = memoryview(raw)
        unpack_u64, unpack_u16 = _U64.unpack_from, _U16.unpack_from
        position = start
        while position < end:
            if position + 9 > end:
                return False
            opcode = raw[position]
            body = position + 9
            following = body + unpack_u64(raw, position + 1)[0]
            if following > end:
                return False
            if opcode == _MESSAGE:
                if collect is None:
                    return False
                channel_id = unpack_u16(raw, body)[0]
                offsets = collect.get(channel_id)
                if offsets is None:
                    offsets = collect[channel_id] = []
                offsets.append(position)
            elif opcode == _CHANNEL:
                self.channel(view[body:following])
            elif opcode == _SCHEMA:
                self.schema(view[body:following])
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
        if not offsets.size or offsets[-1] > len(buffer) - 31 or offsets[0] < 0:
            return None
        if np.any(buffer[offsets] != _MESSAGE):
            return None
        index = offsets[:, None] + np.arange(1, 9, dtype=np.int64)[None, :]
        ends = offsets + 9 + buffer[index].view('<u8').reshape(-1).astype(np.int64)
        gap_starts = np.concatenate(([0], ends))
        gap_ends = np.concatenate((offsets, [len(buffer)]))
        if np.any(gap_starts > gap_ends):
            return None
        for gap in np.flatnonzero(gap_starts < gap_ends):
            if not self.walk(raw, int(gap_starts[gap]), int(gap_ends[gap]), None):
                return None
        for channel_id, channel_offsets in by_channel.items():
            ids = buffer[channel_offsets[:, None] + np.arange(9, 11)[None, :]]
            if np.any(ids.view('<u2').reshape(-1) != channel_id):
                return None
        return by_channel

    def chunk(self, body: bytes, indexes: list[bytes] | None, offset: int) -> None:
        try:
            start, _, size, crc = struct.unpack_from('<QQQI', body, 0)
            compression, position = _string(memoryview(body), 28)
            (compressed_size,) = _U64.unpack_from(body, position)
            payload = body[position + 8:position + 8 + compressed_size]
            if len(payload) != compressed_size:
                raise ValueError('compressed data overruns the record')
            raw = _decompress(payload, compression, size)
            if len(raw) != size:
                raise ValueError(f'{len(raw)} bytes decompressed, {size} expected')
            if crc and zlib.crc32(raw) != crc:
                raise ValueError('CRC mismatch')
        except Exception as error:  # noqa: BLE001 - any damage: skip this chunk
            self.problem(f'chunk at byte {offset} unreadable ({error}); skipped')
            return
        buffer = np.frombuffer(raw, dtype=np.uint8)
        by_channel = self.indexed(raw, buffer, indexes) if indexes else None
        if by_channel is None:
            collect: dict[int, list[int]] = {}
            if not self.walk(raw, 0, len(raw), collect):
                self.problem(f'chunk at byte {offset} has a cut record; read up to it')
            by_channel = {k: np.asarray(v, dtype=np.int64) for k, v in collect.items()}
        self.deliver(buffer, by_channel, start)

    def flush_loose(self) -> None:
        if not self.loose:
            return
        raw, self.loose = bytes(self.loose), bytearray()
        collect: dict[int, list[int]] = {}
        self.walk(raw, 0, len(raw), collect)
        buffer = np.frombuffer(raw, dtype=np.uint8)
        by_channel = {k: np.asarray(v, dtype=np.int64) for k, v in collect.items()}
        starts = np.concatenate(list(by_channel.values()))
        index = starts[:, None] + np.arange(15, 23, dtype=np.int64)[None, :]
        first = int(buffer[index].view('<u8').min())
        self.deliver(buffer, by_channel, first)


def _footer(stream: BinaryIO, size: int) -> bool:
    if size < 8 + 37:
        return False
    stream.seek(size - 37)
    tail = stream.read(37)
    return tail[-8:] == MAGIC and tail[0] == _FOOTER and _U64.unpack_from(tail, 1)[0] == 20


def scan(path: str | os.PathLike[str], sink: MessageSink, progress: Progress | None = None,
         batch_end: Callable[[], None] | None = None) -> ScanResult:
    """Read ``path`` once; RecordingError if it does not start like an MCAP file.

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
        head = stream.read(8)
        if head != MAGIC[:len(head)]:
            raise RecordingError(f'{path} is not an MCAP file (bad magic)')
        if len(head) < 8:
            scanner.problem(f'file is {size} bytes: no MCAP data')
            return result
        footer_ok = _footer(stream, size)
        stream.seek(8)
        data_end = _read_data_section(scanner, stream, size, progress)
        result.complete = data_end and footer_ok and not result.problems
        if not footer_ok and not result.problems:
            scanner.problem('no footer: the recording was not finished (killed or cut)')
    return result


def _read_data_section(scanner: _Scanner, stream: BinaryIO, size: int,
                       progress: Progress | None) -> bool:
    """Returns True if DataEnd was reached."""
    pending: tuple[bytes, int] | None = None
    indexes: list[bytes] = []
    reached_end = False
    position = 8
    first = True
    while True:
        header = stream.read(9)
        if len(header) < 9:
            if header or position < size:
                scanner.problem(f'file cut inside a record header at byte {position}')
            break
        opcode, length = header[0], _U64.unpack_from(header, 1)[0]
        if position + 9 + length > size or opcode == 0:
            scanner.problem(f'record at byte {position} is cut or garbled (opcode '
                            f'{opcode}, {length} bytes); read up to it')
            break
        if first and opcode != _HEADER:
            scanner.problem('no Header record after the magic')
            break
        if pending is not None and opcode != _MESSAGE_INDEX:
            scanner.chunk(pending[0], indexes, pending[1])
            pending, indexes = None, []
            if progress is not None:
                progress(position, size)
        if opcode in (_HEADER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _MESSAGE_INDEX,
                      _METADATA):
            body = stream.read(length)
            if not _record(scanner, opcode, body, position):
                break
            if opcode == _CHUNK:
                pending = (body, position)
            elif opcode == _MESSAGE_INDEX and pending is not None:
                indexes.append(body)
        elif opcode in (_DATA_END, _FOOTER):
            reached_end = opcode == _DATA_END
            break
        else:
            stream.seek(length, 1)
        first = False
        position += 9 + length
    if pending is not None:
        scanner.chunk(pending[0], indexes if reached_end else None, pending[1])
    scanner.flush_loose()
    if progress is not None:
        progress(size, size)
    return reached_end


def _record(scanner: _Scanner, opcode: int, body: bytes, position: int) -> bool:
    view = memoryview(body)
    try:
        if opcode == _HEADER:
            scanner.result.profile, rest = _string(view, 0)
            scanner.result.library, _ = _string(view, rest)
        elif opcode == _SCHEMA:
            scanner.schema(view)
        elif opcode == _CHANNEL:
            scanner.channel(view)
        elif opcode == _METADATA:
            scanner.metadata(view)
        elif opcode == _MESSAGE:
            scanner.loose += bytes([_MESSAGE]) + _U64.pack(len(body)) + body
            if len(scanner.loose) > _LOOSE_BATCH:
                scanner.flush_loose()
    except (struct.error, ValueError, UnicodeDecodeError) as error:
        scanner.problem(f'record at byte {position} is garbled ({error}); read up to it')
        return False
    return True
