"""``McapRecorder``: raw CDR messages into ROS 2 MCAP files that rosbag2 tools can read.

Each file (rotated ones too) has the profile ``ros2``, ``ros2msg`` schemas (schemas.py), ``cdr``
channels with ``offered_qos_profiles`` and ``topic_type_hash``, lz4 chunks (which mcap-python
and rosbags always decompress), message indexes, Metadata and, on ``finish()``, the summary
(docs/ros-interface.md#recording). Every ``flush_interval`` s the open chunk is written and
fsynced (``flush_if_due()``, or a thread with ``background_flush=True``): a SIGKILL leaves a
valid footer-less prefix that ``read_series`` and ``recover.recover_file`` read. The first
OSError (ENOSPC, EIO, ...) fails the recorder with ``RecordingError``: the file is cut back to
its last whole record and closed with DataEnd + a Footer if the device takes 50 more bytes; a
file that holds less than its Header is deleted; later calls raise RecordingError.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager, suppress
import os
from pathlib import Path
import threading
import time
from types import TracebackType
from typing import BinaryIO, cast, IO

from mcap.writer import __version__ as _mcap_version
from mcap.writer import CompressionType, IndexType, Writer

from servo_backlash import __version__
from servo_backlash.recording.errors import RecordingError
from servo_backlash.recording.files import (
    check_no_rotated_siblings,
    open_new_file,
    rotated_path,
    salvage,
    TrackedFile,
)
from servo_backlash.recording.mcap_scan import MESSAGE_HEADER
from servo_backlash.recording.qos import parse_qos_yaml
from servo_backlash.recording.schemas import (
    canonical_type,
    message_definition,
    MessageDefinition,
    type_hash,
)

__all__ = ['McapRecorder', 'LIBRARY', 'Opener']

LIBRARY = f'servo_backlash {__version__} (mcap-python {_mcap_version})'
Opener = Callable[[Path], BinaryIO]


class _Channel:
    __slots__ = ('topic', 'definition', 'qos_yaml', 'channel_id', 'sequence')

    def __init__(self, topic: str, definition: MessageDefinition, qos_yaml: str) -> None:
        self.topic, self.definition, self.qos_yaml = topic, definition, qos_yaml
        self.channel_id, self.sequence = 0, 0

    @property
    def msgtype(self) -> str:
        return self.definition.name


class McapRecorder:
    """Context manager writing raw CDR messages to ``path`` (and rotated siblings).

    Args:
        path: the first file; must not exist (FileExistsError). Its directory is created.
        flush_interval: s; data older than this is closed into a chunk and fsynced.
        max_bytes: rotate before a message that would grow the data section past this
            (the summary, about 100 B per channel and chunk, comes on top); None: no limit.
        max_seconds: rotate when a message's log time is this many seconds or more after
            the first message of the file; None: no limit.
        chunk_size: bytes of uncompressed records after which a chunk is closed anyway.
        fsync: call os.fsync after each flush (off only for throwaway files, e.g. benches).
        background_flush: also flush from a daemon thread, so idle periods are covered.
        opener: opens a new file for binary writing, raising FileExistsError if it exists
            (tests pass fakes here); default ``open(path, 'xb', buffering=0)``.
        clock: monotonic seconds, for the flush interval.

    Rotated files are ``<stem>_0001<suffix>``, ``<stem>_0002<suffix>``, ... each complete
    with its own schemas, channels, metadata and summary; ``files`` lists them in order.
    Sequence numbers count each channel's messages from 0 across all files.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        flush_interval: float = 1.0,
        max_bytes: int | None = None,
        max_seconds: float | None = None,
        chunk_size: int = 1 << 20,
        fsync: bool = True,
        background_flush: bool = False,
        opener: Opener | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not flush_interval > 0.0:
            raise ValueError(f'flush_interval must be > 0 s, got {flush_interval!r}')
        if max_bytes is not None and max_bytes < 1024:
            raise ValueError(f'max_bytes must be >= 1024, got {max_bytes!r}')
        if max_seconds is not None and not max_seconds > 0.0:
            raise ValueError(f'max_seconds must be > 0 s, got {max_seconds!r}')
        self._base = Path(path)
        self._flush_interval = float(flush_interval)
        self._max_bytes = max_bytes
        self._max_ns = None if max_seconds is None else int(max_seconds * 1e9)
        self._chunk_size = int(chunk_size)
        self._fsync = fsync
        self._opener = opener
        self._clock = clock
        self._channels: dict[str, _Channel] = {}
        self._metadata: list[tuple[str, dict[str, str]]] = []
        self._files: list[Path] = []
        self._lock = threading.RLock()
        self._failure: RecordingError | None = None
        self._finished = False
        self._written = 0
        self._durable = 0
        if max_bytes is not None or max_seconds is not None:
            check_no_rotated_siblings(self._base)
        self._open_file(self._base)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if background_flush:
            self._thread = threading.Thread(
                target=self._flush_loop, name='mcap-flush', daemon=True)
            self._thread.start()

    # -- files -------------------------------------------------------------------------
    def _open_file(self, path: Path) -> None:
        self._stream = TrackedFile(open_new_file(path, self._opener), path)
        self._files.append(path)
        self._writer = Writer(
            cast(IO[bytes], self._stream), chunk_size=self._chunk_size,
            compression=CompressionType.LZ4, index_types=IndexType.ALL, enable_crcs=True)
        self._file_first_ns: int | None = None
        self._pending = 0
        self._last_flush = self._clock()
        self._schema_ids: dict[str, int] = {}
        with self._guard():
            self._writer.start(profile='ros2', library=LIBRARY)
            self._stream.header_end = self._stream.committed
            for channel in self._channels.values():
                self._register(channel)
            for name, data in self._metadata:
                self._writer.add_metadata(name, data)
            self._sync()

    def _register(self, channel: _Channel) -> int:
        if channel.msgtype not in self._schema_ids:
            definition = channel.definition
            self._schema_ids[channel.msgtype] = self._writer.register_schema(
                definition.name, definition.encoding, definition.text.encode())
        metadata = {'offered_qos_profiles': channel.qos_yaml}
        digest = type_hash(channel.msgtype)
        if digest is not None:
            metadata['topic_type_hash'] = digest
        return int(self._writer.register_channel(
            channel.topic, 'cdr', self._schema_ids[channel.msgtype], metadata))

    def _rotate(self) -> None:
        self._close_file()
        path = rotated_path(self._base, len(self._files))
        try:
            self._open_file(path)
        except FileExistsError as error:
            self._failure = RecordingError(f'cannot rotate to {path}: it already exists')
            raise self._failure from error
        except RecordingError as error:
            self._failure = self._failure or error
            raise

    def _close_file(self) -> None:
        with self._guard():
            self._writer.flush()
            self._stream.summary_start = self._stream.committed
            self._writer.finish()
            self._sync()
        self._stream.close()

    # -- error handling ------------------------------------------------------------------
    @contextmanager
    def _guard(self) -> Iterator[None]:
        """An OSError inside the block becomes the recorder's salvage + RecordingError."""
        try:
            yield
        except FileExistsError:
            raise
        except OSError as error:
            raise self._fail(error) from error

    def _fail(self, error: OSError) -> RecordingError:
        outcome, deleted = salvage(self._stream)
        if deleted and self._stream.path in self._files:
            self._files.remove(self._stream.path)
        self._failure = RecordingError(
            f'recording to {self._stream.path} failed: {error.strerror or error}; {outcome}')
        return self._failure

    def _check_usable(self) -> None:
        if self._failure is not None:
            raise RecordingError(f'recorder failed earlier: {self._failure}')
        if self._finished:
            raise RecordingError(f'recorder of {self._base} is finished')

    def _sync(self) -> None:
        self._stream.flush_to_disk(self._fsync)
        self._pending = 0
        self._last_flush = self._clock()
        self._durable = self._written

    # -- public API ----------------------------------------------------------------------
    @property
    def files(self) -> list[Path]:
        """The files written so far, in order (the last one is open until ``finish()``)."""
        return list(self._files)

    @property
    def messages_written(self) -> int:
        """Messages accepted by ``write()`` so far (all files)."""
        return self._written

    @property
    def messages_on_disk(self) -> int:
        """Messages flushed and fsynced (those survive a SIGKILL or power loss)."""
        return self._durable

    def add_channel(self, topic: str, msgtype: str, qos_yaml: str | None = None, *,
                    definition: MessageDefinition | None = None) -> int:
        """Register ``topic`` of ``msgtype`` (``pkg/msg/Name``); returns its channel id.

        ``qos_yaml``: the publisher's ``offered_qos_profiles`` (see qos.py); None stores ''
        (rosbag2 then uses its default QoS on playback). ``definition``: the schema to
        store instead of the installed one (when copying a recording). Registering a topic
        again with the same type returns the same id; another type is a RecordingError.
        """
        if not topic or not isinstance(topic, str):
            raise ValueError(f'topic must be a non-empty string, got {topic!r}')
        name = canonical_type(msgtype)
        qos_text = '' if qos_yaml is None else qos_yaml
        parse_qos_yaml(qos_text)
        with self._lock:
            self._check_usable()
            known = self._channels.get(topic)
            if known is not None:
                if known.msgtype != name:
                    raise RecordingError(
                        f'topic {topic} is already recorded as {known.msgtype}, not {name}')
                return known.channel_id
            if definition is None:
                definition = message_definition(name)  # fails before touching the file
            elif definition.name != name:
                raise RecordingError(f'definition of {definition.name} given for {name}')
            channel = _Channel(topic, definition, qos_text)
            with self._guard():
                channel.channel_id = self._register(channel)
            self._channels[topic] = channel
            return channel.channel_id

    def write(self, topic: str, cdr_bytes: bytes | bytearray | memoryview, log_time_ns: int,
              publish_time_ns: int | None = None, *, sequence: int | None = None) -> None:
        """Append one message: ``cdr_bytes`` exactly as received (CDR with its 4-byte header).

        ``log_time_ns``: receive time, ns since the epoch (rosbag2's timestamp);
        ``publish_time_ns`` defaults to it; ``sequence`` to the channel's message count.
        """
        if not isinstance(cdr_bytes, (bytes, bytearray, memoryview)):
            raise TypeError(f'cdr_bytes must be bytes, got {type(cdr_bytes).__name__}')
        if len(cdr_bytes) < 4 or cdr_bytes[0] != 0 or cdr_bytes[1] > 0x0B:
            raise RecordingError(f'{topic}: not CDR data (no encapsulation header)')
        log_time = int(log_time_ns)
        publish_time = log_time if publish_time_ns is None else int(publish_time_ns)
        if not (0 <= log_time < 1 << 64 and 0 <= publish_time < 1 << 64):
            raise ValueError(f'times must be uint64 ns, got {log_time_ns}, {publish_time_ns}')
        record_size = MESSAGE_HEADER + len(cdr_bytes)
        with self._lock:
            self._check_usable()
            channel = self._channels.get(topic)
            if channel is None:
                raise RecordingError(f'unknown topic {topic}: call add_channel() first')
            if self._file_first_ns is not None and self._needs_rotation(log_time, record_size):
                self._rotate()
            number = (channel.sequence if sequence is None else int(sequence)) & 0xFFFFFFFF
            data = cdr_bytes if isinstance(cdr_bytes, bytes) else bytes(cdr_bytes)
            try:  # the hot path: a plain try instead of the _guard() context manager
                self._writer.add_message(channel.channel_id, log_time, data, publish_time,
                                         number)
                channel.sequence += 1
                self._written += 1
                self._pending += record_size
                if self._file_first_ns is None:
                    self._file_first_ns = log_time
                if self._clock() - self._last_flush >= self._flush_interval:
                    self._writer.flush()
                    self._sync()
            except FileExistsError:
                raise
            except OSError as error:
                raise self._fail(error) from error

    def _needs_rotation(self, log_time: int, record_size: int) -> bool:
        assert self._file_first_ns is not None
        if self._max_ns is not None and log_time - self._file_first_ns >= self._max_ns:
            return True
        if self._max_bytes is not None:
            return self._stream.committed + self._pending + record_size > self._max_bytes
        return False

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write an MCAP Metadata record (repeated in every rotated file)."""
        items = dict(data)
        if not name or not all(isinstance(k, str) and isinstance(v, str)
                               for k, v in items.items()):
            raise TypeError('metadata needs a non-empty name and str keys and values')
        with self._lock:
            self._check_usable()
            with self._guard():
                self._writer.add_metadata(name, items)
                self._metadata.append((name, items))

    def flush(self) -> None:
        """Close the open chunk, write it and fsync now."""
        with self._lock:
            self._check_usable()
            with self._guard():
                self._writer.flush()
                self._sync()

    def flush_if_due(self) -> bool:
        """Flush if the flush interval has passed and messages wait; True if it flushed.

        Call it from a timer when messages may stop arriving (or use background_flush).
        """
        with self._lock:
            if self._finished or self._failure is not None or not self._pending:
                return False
            if self._clock() - self._last_flush < self._flush_interval:
                return False
            self.flush()
            return True

    def _flush_loop(self) -> None:
        while not self._stop.wait(self._flush_interval / 4.0):
            try:
                self.flush_if_due()
            except RecordingError:
                return  # kept in self._failure, raised by the next call

    def finish(self) -> list[Path]:
        """Write the summary and close the file (idempotent); returns the files written.

        After a failure it only returns the files (the failing one was salvaged).
        """
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        with self._lock:
            done = self._finished or self._failure is not None
            self._finished = True
            if not done:
                self._close_file()
            return self.files

    def close(self) -> list[Path]:
        """Same as ``finish()``."""
        return self.finish()

    def discard(self) -> None:
        """Stop and delete every file this recorder created (idempotent; later calls raise
        RecordingError). For a start-up that fails after the recorder was opened: nothing is
        left behind. Only this recorder's own files go: it never opened an existing one."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        with self._lock:
            self._finished = True
            with suppress(OSError):
                self._stream.close()
            for path in self._files:
                path.unlink(missing_ok=True)
            self._files.clear()

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.finish()
