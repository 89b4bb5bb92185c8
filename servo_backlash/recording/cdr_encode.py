"""CDR encoding of the few messages the plant publishes at a high rate (no rclpy).

rclpy builds a Python message object and converts it field by field before it serialises; for a
``diagnostic_msgs/DiagnosticStatus`` with eight key/values that costs ~50 us, which a burst of
commands (one exact ``input_change`` event each, at 10 kHz) cannot afford. ``publish`` also
takes the serialised bytes: these encoders produce exactly what rclpy's serialiser produces
(little-endian plain CDR, XCDR1), ~10x faster. A test holds them byte-equal to
``rclpy.serialization.serialize_message`` and decodes them with rosbags.
"""

from __future__ import annotations

from collections.abc import Sequence
import struct

__all__ = ['encode_diagnostic_status']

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
    for text in (name, message, hardware_id):
        out += pads[len(out) & 3]
        out += fixed(text)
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


_FIXED: dict[str, bytes] = {}
_FIXED_LIMIT = 512


def _fixed_string(text: str) -> bytes:
    """A CDR string without its alignment (uint32 length with the NUL, bytes, NUL), cached:
    names and keys repeat in every message."""
    encoded = _FIXED.get(text)
    if encoded is None:
        data = text.encode()
        encoded = _U32.pack(len(data) + 1) + data + b'\x00'
        if len(_FIXED) < _FIXED_LIMIT:
            _FIXED[text] = encoded
    return encoded
