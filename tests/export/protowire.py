"""Just enough of the protobuf wire format to read a foxglove.PoseInFrame back (the test
environment has no protobuf runtime; the field numbers are those of Foxglove's schemas)."""

from __future__ import annotations

import math
import struct


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    shift = value = 0
    while True:
        b = buf[i]
        i += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return value, i


def fields(buf: bytes) -> dict[int, list]:
    """Field number -> values (varint: int, 64-bit: double, length-delimited: bytes)."""
    out: dict[int, list] = {}
    i = 0
    while i < len(buf):
        key, i = _varint(buf, i)
        num, wire = key >> 3, key & 7
        if wire == 0:
            value, i = _varint(buf, i)
        elif wire == 1:
            value = struct.unpack_from("<d", buf, i)[0]
            i += 8
        elif wire == 2:
            n, i = _varint(buf, i)
            value = buf[i:i + n]
            i += n
        elif wire == 5:
            value = struct.unpack_from("<f", buf, i)[0]
            i += 4
        else:
            raise ValueError(f"wire type {wire}")
        out.setdefault(num, []).append(value)
    return out


def _get(f: dict[int, list], num: int, default):
    return f[num][-1] if num in f else default


def pose_in_frame(data: bytes) -> tuple[float, str, float, float, float]:
    """(time s, frame id, x m, y m, yaw rad) of a foxglove.PoseInFrame."""
    top = fields(data)
    stamp = fields(_get(top, 1, b""))
    t = _get(stamp, 1, 0) + _get(stamp, 2, 0) * 1e-9
    pose = fields(_get(top, 3, b""))
    pos = fields(_get(pose, 1, b""))
    rot = fields(_get(pose, 2, b""))
    yaw = 2 * math.atan2(_get(rot, 3, 0.0), _get(rot, 4, 0.0))
    return t, _get(top, 2, b"").decode(), _get(pos, 1, 0.0), _get(pos, 2, 0.0), yaw
