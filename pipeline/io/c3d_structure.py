"""Private: a C3D file's header and parameter section, walked in Python with every offset
and size checked against the file (:func:`check_structure`).

ezc3d crashes the interpreter (segmentation fault) or loops forever on some damaged
files: a truncated parameter section, a parameter of group 0, a frame range that runs
past the end of the file. Only a file that passes this check reaches ezc3d
(:mod:`pipeline.io.mocap_c3d`).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError, where

__all__ = ["Layout", "check_structure"]

_BLOCK = 512
_PROCESSORS = {84: "Intel", 85: "DEC", 86: "MIPS"}
_TYPES = {-1: "char", 1: "byte", 2: "int16", 4: "float"}
#: Parameters that ezc3d reads as numbers, element 0, when present.
_SCALARS = {
    "POINT": ("USED", "SCALE", "RATE", "DATA_START", "FRAMES"),
    "ANALOG": ("USED", "RATE", "GEN_SCALE"),
    "ROTATION": ("USED", "DATA_START", "RATIO", "RATE"),
}


@dataclass(frozen=True)
class _Param:
    kind: int  # -1 char, 1 byte, 2 int16, 4 float
    dims: tuple[int, ...]
    raw: bytes


@dataclass(frozen=True)
class Layout:
    """What :func:`check_structure` found: header values and the parameters."""

    n_points: int
    n_frames: int
    first_frame: int  # 0-based, as ezc3d reports it
    header_rate_hz: float
    params: dict[str, dict[str, _Param]]
    endian: str
    dec: bool

    def ints(self, group: str, name: str) -> list[int] | None:
        p = self.params.get(group, {}).get(name)
        if p is None or p.kind not in (1, 2):
            return None
        fmt = {1: "b", 2: "h"}[p.kind]
        return list(struct.unpack(f"{self.endian}{len(p.raw) // p.kind}{fmt}", p.raw))

    def floats(self, group: str, name: str) -> list[float] | None:
        p = self.params.get(group, {}).get(name)
        if p is None or p.kind != 4:
            return None
        return [_float(p.raw[i : i + 4], self.endian, self.dec) for i in range(0, len(p.raw), 4)]

    def n_strings(self, group: str, name: str) -> int:
        p = self.params.get(group, {}).get(name)
        if p is None or p.kind != -1 or not p.dims:
            return 0
        return math.prod(p.dims[1:]) if len(p.dims) >= 2 else (1 if p.dims[0] > 0 else 0)


def _float(b: bytes, endian: str, dec: bool) -> float:
    if dec:
        # DEC F-float: IEEE single with its 16-bit words swapped and an exponent 2 higher.
        return struct.unpack("<f", bytes((b[2], b[3], b[0], b[1])))[0] / 4.0
    return struct.unpack(f"{endian}f", b)[0]


def check_structure(path: Path, data: bytes) -> Layout:
    """Walk a C3D file's header and parameter section with every bound checked.

    Raises :class:`InputError` for anything that is not a well-formed C3D file of 3D
    points, before ezc3d sees it.
    """
    bad = f"{where(path)}: not a readable C3D file"
    if len(data) < 2 * _BLOCK:
        raise InputError(
            f"{bad}: {len(data)} bytes, less than a header and a parameter block; is it a C3D file?"
        )
    if data[1] != 0x50:
        raise InputError(
            f"{bad}: byte 2 is 0x{data[1]:02x}, not the C3D key 0x50; is it a C3D file?"
        )
    param_block = data[0]
    if param_block < 2:
        raise InputError(
            f"{bad}: the header puts the parameters at block {param_block}; the file is damaged"
        )
    off = (param_block - 1) * _BLOCK
    if off + 4 > len(data):
        raise InputError(
            f"{bad}: the parameter section (block {param_block}) lies past the end of the file (truncated?)"
        )
    n_blocks, processor = data[off + 2], data[off + 3]
    if processor not in _PROCESSORS:
        raise InputError(
            f"{bad}: unknown processor type {processor} (expected 84, 85 or 86); the file is damaged"
        )
    end = off + n_blocks * _BLOCK
    if n_blocks < 1 or end > len(data):
        raise InputError(
            f"{bad}: the parameter section claims {n_blocks} blocks but the file ends after"
            f" {len(data) - off} bytes of it (truncated?)"
        )
    endian = ">" if processor == 86 else "<"
    dec = processor == 85

    def u16(at: int) -> int:
        return struct.unpack(f"{endian}H", data[at : at + 2])[0]

    n_points, n_analog_values, first, last = u16(2), u16(4), u16(6), u16(8)
    scale = _float(data[12:16], endian, dec)
    data_start, analog_per_frame = u16(16), u16(18)
    header_rate = _float(data[20:24], endian, dec)

    groups: dict[int, str] = {}
    raw_params: list[tuple[int, str, _Param]] = []
    pos = off + 4
    while True:
        if pos + 2 > end:
            raise InputError(
                f"{bad}: a parameter runs past the end of the parameter section (byte {pos})"
            )
        n_char = struct.unpack("b", data[pos : pos + 1])[0]
        if n_char == 0:
            break
        gid = struct.unpack("b", data[pos + 1 : pos + 2])[0]
        if gid == 0:
            raise InputError(
                f"{bad}: a parameter at byte {pos} belongs to group 0; the file is damaged"
            )
        name_end = pos + 2 + abs(n_char)
        if name_end + 2 > end:
            raise InputError(
                f"{bad}: a parameter name runs past the parameter section (byte {pos})"
            )
        try:
            name = data[pos + 2 : name_end].decode("ascii").upper()
        except UnicodeDecodeError:
            raise InputError(
                f"{bad}: a group or parameter name at byte {pos} is not ASCII; the file is damaged"
            ) from None
        step = u16(name_end)
        p = name_end + 2
        if gid < 0:
            if p + 1 > end:
                raise InputError(f"{bad}: group {name} runs past the parameter section")
            p += 1 + data[p]
            if name in groups.values() and groups.get(-gid) != name:
                raise InputError(f"{bad}: group {name} is defined twice; the file is damaged")
            groups[-gid] = name
        else:
            if p + 2 > end:
                raise InputError(f"{bad}: parameter {name} runs past the parameter section")
            kind = struct.unpack("b", data[p : p + 1])[0]
            n_dims = data[p + 1]
            if kind not in _TYPES or n_dims > 7:
                raise InputError(
                    f"{bad}: parameter {name} has type {kind} and {n_dims} dimensions (C3D allows types"
                    " -1, 1, 2, 4 and up to 7 dimensions); the file is damaged"
                )
            if kind == -1 and n_dims == 0:
                # a character scalar: the C3D format allows it, but ezc3d crashes the
                # interpreter on it (segmentation fault; found by the damaged-C3D fuzz test:
                # one byte, ANALOG:FORMAT's dimension count 2 -> 0)
                raise InputError(
                    f"{bad}: parameter {groups.get(gid, gid)}:{name} is text without dimensions"
                    " (no string length); the file is damaged"
                )
            p += 2
            dims = tuple(data[p : p + n_dims])
            p += n_dims
            size = math.prod(dims) * abs(kind)
            raw = data[p : p + size]
            p += size
            if p + 1 > end:
                raise InputError(f"{bad}: parameter {name} runs past the parameter section")
            p += 1 + data[p]
            raw_params.append((gid, name, _Param(kind, dims, raw)))
        if p > end:
            raise InputError(f"{bad}: {name} runs past the parameter section")
        if step == 0:
            break
        nxt = name_end + step
        if nxt < p:
            raise InputError(
                f"{bad}: {name} claims the next parameter at byte {nxt}, inside itself; the file is damaged"
            )
        pos = nxt
    params: dict[str, dict[str, _Param]] = {g: {} for g in groups.values()}
    for gid, name, param in raw_params:
        if gid in groups:
            params[groups[gid]][name] = param

    if first == 0:
        first0, last0 = 0, last
    else:
        first0, last0 = first - 1, last - 1 if last != 0 else 0
    if last0 < first0:
        raise InputError(f"{bad}: the header's last frame {last} is before its first frame {first}")
    n_frames = last0 - first0 + 1
    layout = Layout(n_points, n_frames, first0, header_rate, params, endian, dec)
    # ezc3d reads element [0] of these without checking that there is one.
    for group, names in _SCALARS.items():
        for name in names:
            p_ = params.get(group, {}).get(name)
            if p_ is not None and (p_.kind == -1 or len(p_.raw) < abs(p_.kind)):
                raise InputError(
                    f"{bad}: parameter {group}:{name} is empty or not a number; the file is damaged"
                )
    if "ROTATION" in params:
        rot = params["ROTATION"]
        if (
            "USED" not in rot
            or "DATA_START" not in rot
            or ("RATIO" not in rot and "RATE" not in rot)
        ):
            raise InputError(
                f"{bad}: the ROTATION group lacks USED, DATA_START or RATIO; the file is damaged"
            )
        rot_used = layout.ints("ROTATION", "USED")
        if rot_used is None or rot_used[0] != 0:
            raise InputError(
                f"{where(path)}: holds rotation data (ROTATION:USED {rot_used}), which gaitcal does not"
                " read; export markers only"
            )
    if n_points == 0:
        raise InputError(
            f"{where(path)}: holds no 3D points (the header's point count is 0); nothing to read"
        )
    if "POINT" not in params:
        raise InputError(f"{bad}: there is no POINT group in its parameters")
    used = layout.ints("POINT", "USED")
    if used is None or len(used) != 1 or used[0] & 0xFFFF != n_points:
        raise InputError(
            f"{bad}: POINT:USED ({used}) does not match the header's {n_points} points; the file is damaged"
        )
    n_labels = sum(
        layout.n_strings("POINT", key) for key in params["POINT"] if key.startswith("LABELS")
    )
    if n_labels < n_points:
        raise InputError(
            f"{where(path)}: POINT:LABELS names {n_labels} of its {n_points} points; every point needs a label"
        )
    if analog_per_frame == 0:
        n_analogs = 0
        if n_analog_values:
            raise InputError(
                f"{bad}: the header has {n_analog_values} analog values per frame but 0 samples per frame"
            )
    else:
        if n_analog_values % analog_per_frame:
            raise InputError(
                f"{bad}: the header's analog counts ({n_analog_values}, {analog_per_frame}) disagree"
            )
        n_analogs = n_analog_values // analog_per_frame
    if n_analogs:
        if "ANALOG" not in params:
            raise InputError(
                f"{bad}: the header has {n_analogs} analog channels but there is no ANALOG group"
            )
        a_used = layout.ints("ANALOG", "USED")
        if a_used is None or len(a_used) != 1 or a_used[0] & 0xFFFF != n_analogs:
            raise InputError(
                f"{bad}: ANALOG:USED ({a_used}) does not match the header's {n_analogs} analog channels"
            )
        for key, values in (
            ("LABELS", layout.n_strings("ANALOG", "LABELS")),
            ("SCALE", len(layout.floats("ANALOG", "SCALE") or [])),
            ("OFFSET", len(layout.ints("ANALOG", "OFFSET") or [])),
        ):
            if values < n_analogs:
                raise InputError(
                    f"{bad}: ANALOG:{key} has {values} values for {n_analogs} analog channels"
                )
        if not layout.floats("ANALOG", "GEN_SCALE"):
            raise InputError(f"{bad}: the ANALOG group has no GEN_SCALE")
    value_bytes = 4 if scale < 0 else 2
    frame_bytes = value_bytes * (4 * n_points + analog_per_frame * n_analogs)
    frames = [n_frames]
    for value in layout.ints("POINT", "FRAMES") or []:
        frames.append(value & 0xFFFF)
    starts = [data_start, param_block + n_blocks]
    for value in layout.ints("POINT", "DATA_START") or []:
        starts.append(value & 0xFFFF)
    for start in starts:
        begin = (start - 1) * _BLOCK
        need = begin + max(frames) * frame_bytes
        if start < 1 or begin < end or need > len(data):
            raise InputError(
                f"{where(path)}: the data section (block {start}, {max(frames)} frames of {frame_bytes}"
                f" bytes) does not fit in the file's {len(data)} bytes after the parameters; the file is"
                " truncated or damaged"
            )
    return layout
