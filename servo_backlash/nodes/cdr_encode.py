"""CDR encoding of the few messages the plant publishes at a high rate (no rclpy import).

rclpy builds a message object and converts it field by field before it serialises: for a
DiagnosticStatus with eight key/values, more than a 10 kHz burst of commands (one exact
``input_change`` event each) can afford. ``publish`` also takes bytes: these encoders give what
rclpy's serialiser gives (little-endian plain CDR, XCDR1; the tests hold them to its length and
decode them with rclpy and rosbags), much faster.
"""

from __future__ import annotations

from collections.abc import Sequence
import struct

__all__ = ['encode_diagnostic_status', 'JointStateEncoder']

_HEADER = b'\x00\x01\x00\x00'  # CDR_LE, no options
_U32 = struct.Struct('<I')
_PAD = (b'', b'\x00\x00\x00', b'\x00\x00', b'\x00')


def encode_diagnostic_status(
        level: int, name: str, message: str, hardware_id: str,
        values: Sequence[tuple[str, str]]) -> bytes:
    """Serialise a ``diagnostic_msgs/msg/DiagnosticStatus`` (level: 0..255; values: key,
    value pairs) to the bytes ``rclpy.serialization.serialize_message`` gives (up to the
    padding bytes, which Fast-CDR leaves uninitialised and readers ignore).

    CDR aligns each string's uint32 length to 4 bytes counted from the end of the 4-byte
    header, so ``len(out) & 3`` is the offset to pad away."""
    pads, pack, fixed = _PAD, _U32.pack, _fixed_string
    out = bytearray(_HEADER)
    out.append(level)
    for text, repeats in ((name, True), (message, False), (hardware_id, True)):
        out += pads[len(out) & 3]
        out += fixed(text) if repeats else _string(text)
    out += pads[len(out) & 3]
    out += pack(len(values))
    for key, value in values:
        out += pads[len(out) & 3]
        out += fixed(key)
        data = value.encode()
        out += pads[len(out) & 3]
        out += pack(len(data) + 1)
        out += data
        out += b'\x00'
    return bytes(out)


class JointStateEncoder:
    """Serialise ``sensor_msgs/msg/JointState`` messages with fixed joint names and frame_id,
    and arrays as long as the names, to the bytes rclpy's serialiser gives (up to padding).

    The layout is then the same for every message: one ``struct.Struct`` packs the stamp and
    the three arrays (far faster than filling a message object and serialising it).
    ``positions_only``: velocity and effort are empty (a position-only encoder); ``encode``
    then takes empty velocity and effort."""

    def __init__(self, names: Sequence[str], frame_id: str = '',
                 positions_only: bool = False) -> None:
        count = len(names)
        layout = ['<iI']  # header.stamp: int32 sec, uint32 nanosec (offset 0)
        size = 8
        prefix = bytearray()

        def text(value: str) -> None:
            nonlocal size
            encoded = _PAD[size & 3] + _string(value)
            prefix.extend(encoded)
            size += len(encoded)

        text(frame_id)
        pad = _PAD[size & 3]
        prefix.extend(pad + _U32.pack(count))
        size += len(pad) + 4
        for name in names:
            text(name)
        layout.append(f'{len(prefix)}s')
        # position, velocity, effort: uint32 count, then 8-aligned doubles (none: no padding)
        counts = (count, 0, 0) if positions_only else (count, count, count)
        for length in counts:
            pad4 = (-size) % 4
            size += pad4 + 4
            pad8 = (-size) % 8 if length else 0
            layout.append(f'{pad4}xI{pad8}x{length}d' if length else f'{pad4}xI')
            size += pad8 + 8 * length
        self._struct = struct.Struct(''.join(layout))
        self._prefix = bytes(prefix)
        self._counts = counts

    def encode(self, sec: int, nanosec: int, position: Sequence[float],
               velocity: Sequence[float], effort: Sequence[float]) -> bytes:
        n, n_velocity, n_effort = self._counts
        if not (len(position) == n and len(velocity) == n_velocity
                and len(effort) == n_effort):
            raise ValueError(f'JointState arrays must have {n}, {n_velocity} and {n_effort} '
                             'values')
        return _HEADER + self._struct.pack(
            sec, nanosec, self._prefix, n, *position, n_velocity, *velocity, n_effort,
            *effort)


def _string(text: str) -> bytes:
    """A CDR string without its alignment: uint32 length with the NUL, bytes, NUL."""
    data = text.encode()
    return _U32.pack(len(data) + 1) + data + b'\x00'


_FIXED: dict[str, bytes] = {}
_FIXED_LIMIT = 512


def _fixed_string(text: str) -> bytes:
    """A CDR string without its alignment (uint32 length with the NUL, bytes, NUL), cached:
    names and keys repeat in every message."""
    encoded = _FIXED.get(text)
    if encoded is None:
        encoded = _string(text)
        if len(_FIXED) < _FIXED_LIMIT:
            _FIXED[text] = encoded
    return encoded
