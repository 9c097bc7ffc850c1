"""Private: C3D marker files, read and written with ezc3d.

ezc3d (PyPI, maintained by pyomeca) does the reading and writing. It is a C++ library,
and it crashes the interpreter (segmentation fault) or loops forever on some damaged
files: a truncated parameter section, a parameter of group 0, a frame range that runs
past the end of the file. So :func:`~pipeline.io.c3d_structure.check_structure` first
walks the header and the parameter section in Python, with every offset and size checked
against the file, and only a file that passes it reaches ezc3d; anything ezc3d still
raises becomes an :class:`~pipeline.errors.InputError`.

What the reader takes from a file: ``POINT:LABELS`` (and ``LABELS2``, ... beyond 255
markers), ``POINT:RATE`` (the header's frame rate when the parameter is missing; the two
must agree when both are set), ``POINT:UNITS`` (``mm``, ``cm`` or ``m``; when missing the
``length_unit`` option must say) and the points. A point is a gap when its residual is
negative (the C3D convention, which ezc3d turns into NaN), when it is not finite, or when
all three coordinates are exactly zero (how some writers mark a missing point). Time
stamps are ``(first frame + k) / rate`` from the header's first frame (the first frame
of a file is 0). Files that hold rotations (ezc3d's ``ROTATION`` extension with
``USED`` > 0) are refused: the structure check does not cover that section.

Points that are not markers
---------------------------
C3D stores model outputs as points too. Two kinds are left out of the recording, and the
recording's ``notes`` name them (:func:`classify_points` tells them apart):

- points listed under one of the C3D type groups (``POINT:ANGLES``, ``FORCES``,
  ``MOMENTS``, ``POWERS``, ``SCALARS``, ``REACTIONS``, and any group that
  ``POINT:TYPE_GROUPS`` names): joint angles in degrees and the like, not positions in
  ``POINT:UNITS`` (``PelvisAngles`` of the real gaittoolbox file read 179 "mm");
- segment axis triads: three points ``<stem>X``, ``<stem>Y``, ``<stem>Z`` whose pairwise
  distances are equal and constant, the tips of a segment's orthonormal axes drawn at a
  fixed length from its origin (how gaittoolbox's exporter stores the segment
  orientations ``qRPV``, ``qLSK``, ...: 46.2 mm axes, 65.4 mm apart, to 1e-3 mm).
  Markers on a body are never placed that way.

The writer stores float32 coordinates (C3D's float format) in ``length_unit`` (``mm``
by default) with ``POINT:UNITS`` set, gaps as residual -1 and zero coordinates, and the
first frame from the recording's time stamps. float32 keeps 24 significant bits: a
round trip changes a coordinate by at most ``2**-24`` of its value in the written unit
(about 1e-4 mm at 2 m from the origin, 6e-4 mm at 10 m).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import InputError, where
from ..types import MocapRecording
from .c3d_structure import check_structure
from .mocap_common import RATE_RTOL, check_declared_rate, check_marker_names, read_bytes

#: Metres per unit for the ``POINT:UNITS`` values the reader understands.
C3D_UNIT_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
#: Largest frame count the writer writes: ezc3d reads at most 65535 frames (the header's
#: 16-bit last frame), whatever the file holds.
MAX_FRAMES = 0xFFFF
#: C3D point type groups whose labels are not marker positions.
TYPE_GROUPS = ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS")
#: A triad is an axis triad when its pairwise distances agree within this (relative),
#: frame by frame and over the recording.
_TRIAD_RTOL = 1e-3


def _rate(path: Path, layout_rate: list[float] | None, header_rate: float) -> float | None:
    """``POINT:RATE`` (else the header's rate); both set and different is refused."""
    param = (
        layout_rate[0]
        if layout_rate and np.isfinite(layout_rate[0]) and layout_rate[0] > 0
        else None
    )
    header = header_rate if np.isfinite(header_rate) and header_rate > 0 else None
    if (
        param is not None
        and header is not None
        and abs(param - header) > RATE_RTOL * max(param, header)
    ):
        raise InputError(
            f"{where(path)}: POINT:RATE says {param!r} Hz but the header says {header!r} Hz; the file is inconsistent"
        )
    return param if param is not None else header


def c3d_file_rate(path: Path) -> float | None:
    """The rate a C3D file declares (``POINT:RATE``, else the header's), or ``None``."""
    layout = check_structure(path, read_bytes(path))
    return _rate(path, layout.floats("POINT", "RATE"), layout.header_rate_hz)


def read_c3d(
    path: Path, *, fs_hz: float | None, up: str, length_unit: str | None
) -> MocapRecording:
    """Read the 3D points of a C3D file (see the module docstring); positions in metres."""
    import ezc3d

    layout = check_structure(path, read_bytes(path))
    try:
        c3d = ezc3d.c3d(str(path))
        point = c3d["parameters"]["POINT"]
        labels = list(point["LABELS"]["value"])
        k = 2
        while f"LABELS{k}" in point:
            labels.extend(point[f"LABELS{k}"]["value"])
            k += 1
        units = list(point["UNITS"]["value"]) if "UNITS" in point else []
        rate_param = (
            [float(v) for v in np.ravel(point["RATE"]["value"])] if "RATE" in point else None
        )
        header_rate = float(c3d["header"]["points"]["frame_rate"])
        first_frame = int(c3d["header"]["points"]["first_frame"])
        points = np.asarray(c3d["data"]["points"], dtype=np.float64)
        residuals = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=np.float64)
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - ezc3d raises many types for damaged files
        raise InputError(
            f"{where(path)}: ezc3d could not read it ({type(exc).__name__}: {exc}); the file is damaged"
        ) from None
    n = layout.n_points
    if points.ndim != 3 or points.shape[:2] != (4, n) or residuals.shape != (1, n, points.shape[2]):
        raise InputError(
            f"{where(path)}: ezc3d read points of shape {points.shape} for {n} labelled points; the file is damaged"
        )
    if points.shape[2] == 0:
        raise InputError(f"{where(path)}: holds no frames; nothing to read")
    names = tuple(str(s).strip() for s in labels[:n])
    if "" in names:
        raise InputError(
            f"{where(path)}: POINT:LABELS has an empty label (point {names.index('') + 1}); label every point"
        )
    if len(set(names)) != len(names):
        dup = sorted({m for m in names if names.count(m) > 1})
        raise InputError(f"{where(path)}: POINT:LABELS names {dup} more than once; rename them")

    unit_text = next((str(u).strip() for u in units if str(u).strip()), None)
    if unit_text is None:
        if length_unit is None:
            raise InputError(
                f"{where(path)}: POINT:UNITS is missing, so the length unit is unknown; pass"
                " length_unit='mm' or 'm'"
            )
        unit = length_unit
    else:
        unit = unit_text.lower()
        if unit not in C3D_UNIT_M:
            raise InputError(
                f"{where(path)}: POINT:UNITS is {unit_text!r}, not mm, cm or m; convert the file"
            )
        if length_unit is not None and length_unit != unit:
            raise InputError(
                f"{where(path)}: POINT:UNITS says {unit_text!r} but length_unit={length_unit!r} was asked"
                " for; drop the option (the file states its unit)"
            )
    declared = _rate(path, rate_param, header_rate)
    if declared is None:
        if fs_hz is None:
            raise InputError(
                f"{where(path)}: neither POINT:RATE nor the header gives a frame rate; give mocap_fs_hz"
                " in the manifest (fs_hz=)"
            )
        fs = fs_hz
    else:
        fs = check_declared_rate(path, "POINT:RATE", declared, fs_hz)

    xyz = points[:3].transpose(2, 1, 0)  # (frames, points, 3)
    inf = np.isinf(xyz).any(axis=-1)
    if inf.any():
        f, m = np.argwhere(inf)[0]
        raise InputError(
            f"{where(path)}: point {names[m]!r} is infinite at frame {f} ({int(inf.sum())} in all); the file is damaged"
        )
    gap = (residuals[0].T < 0) | np.isnan(xyz).any(axis=-1) | (xyz == 0).all(axis=-1)
    positions_m = np.where(gap[..., None], np.nan, xyz * C3D_UNIT_M[unit])
    time_s = (first_frame + np.arange(xyz.shape[0], dtype=np.float64)) / fs
    kinds = classify_points(names, positions_m, point)
    keep = [i for i, m in enumerate(names) if kinds[m] == "marker"]
    notes = []
    for kind, what in (
        ("type_group", "listed under a C3D type group ({}: not positions)"),
        ("axis_triad", "segment axis triads (orientations drawn as points, not markers)"),
    ):
        left = [m for m in names if kinds[m].startswith(kind)]
        if left:
            groups = sorted({kinds[m].split(":", 1)[1] for m in left if ":" in kinds[m]})
            notes.append(
                f"{len(left)} points left out, {what.format(', '.join(groups))}: {', '.join(left)}"
            )
    if not keep:
        raise InputError(
            f"{where(path)}: none of its {len(names)} points is a marker ({'; '.join(notes)})"
        )
    if len(keep) < len(names):
        positions_m = positions_m[:, keep, :]
        names = tuple(names[i] for i in keep)
    return MocapRecording(
        positions_m, names, fs, time_s=time_s, up=up, source=str(path), notes=tuple(notes)
    )


def classify_points(
    names: tuple[str, ...], positions_m: np.ndarray, point_params: dict | None = None
) -> dict[str, str]:
    """Tell markers from the other things a C3D file stores as points.

    Parameters
    ----------
    names:
        The point labels.
    positions_m:
        ``(frames, points, 3)`` coordinates (NaN for gaps).
    point_params:
        ezc3d's ``POINT`` parameter group (for the type groups), or None.

    Returns
    -------
    ``{name: kind}`` with kind ``"marker"``, ``"type_group:<GROUP>"`` (a point listed
    under ``POINT:<GROUP>``, see :data:`TYPE_GROUPS`) or ``"axis_triad"`` (see the module
    docstring).
    """
    kinds = {m: "marker" for m in names}
    params = point_params or {}
    groups = list(TYPE_GROUPS)
    if "TYPE_GROUPS" in params:
        groups += [str(g).strip().upper() for g in params["TYPE_GROUPS"]["value"]]
    for group in dict.fromkeys(groups):
        if group not in params:
            continue
        try:
            listed = [str(v).strip() for v in np.ravel(params[group]["value"])]
        except (KeyError, TypeError):
            continue
        for m in listed:
            if m in kinds and kinds[m] == "marker":
                kinds[m] = f"type_group:{group}"
    index = {m: i for i, m in enumerate(names)}
    for m in names:
        if not m.endswith("X"):
            continue
        stem = m[:-1]
        trio = [stem + a for a in "XYZ"]
        if not all(t in index and kinds[t] == "marker" for t in trio):
            continue
        p = positions_m[:, [index[t] for t in trio], :]
        d = np.stack(
            [np.linalg.norm(p[:, a] - p[:, b], axis=-1) for a, b in ((0, 1), (1, 2), (0, 2))],
            axis=-1,
        )
        d = d[np.isfinite(d).all(axis=1)]
        if d.shape[0] < 2:
            continue
        ref = float(np.median(d))
        if ref > 0 and float(np.max(np.abs(d - ref))) <= _TRIAD_RTOL * ref:
            for t in trio:
                kinds[t] = "axis_triad"
    return kinds


def write_c3d(mocap: MocapRecording, path: Path, tmp: Path, length_unit: str) -> None:
    """Write ``mocap`` as a float C3D file with ezc3d to ``tmp`` (``path`` in messages)."""
    import ezc3d

    names = mocap.marker_names
    check_marker_names(names, path, "c3d")
    if length_unit not in ("mm", "m"):
        raise InputError(
            f"{where(path)}: length_unit for C3D must be 'mm' or 'm', got {length_unit!r}"
        )
    long = [m for m in names if len(m) > 255]
    if long:
        raise InputError(
            f"{where(path)}: marker name {long[0][:20]!r}... is longer than C3D's 255 characters"
        )
    n_frames = mocap.n_frames
    first = _first_frame(mocap, path)
    if first + n_frames > MAX_FRAMES:
        raise InputError(
            f"{where(path)}: frames {first} to {first + n_frames - 1} do not fit C3D's 16-bit frame numbers"
            f" (ezc3d reads at most {MAX_FRAMES} frames); split the recording or write CSV/TSV"
        )
    values = mocap.positions_m / C3D_UNIT_M[length_unit]
    gap = np.isnan(values).any(axis=-1)
    stored = values.astype(np.float32)
    if np.isinf(stored).any():
        raise InputError(
            f"{where(path)}: a coordinate exceeds float32's range in {length_unit}; it cannot be written to C3D"
        )
    origin = ~gap & (stored == 0).all(axis=-1)
    if origin.any():
        f, m = np.argwhere(origin)[0]
        raise InputError(
            f"{where(path)}: cannot write marker {names[m]!r} at frame {f}: it is at the lab origin in"
            " float32, which the C3D reader takes for a gap; move the lab origin"
        )
    points = np.ones((4, len(names), n_frames), dtype=np.float64)
    points[:3] = np.where(gap[..., None], 0.0, stored).transpose(2, 1, 0)
    residuals = np.where(gap.T, -1.0, 0.0)[None, :, :]
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [mocap.fs_hz]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = list(names)
    c3d.add_parameter("POINT", "UNITS", [length_unit])
    c3d["header"]["points"]["first_frame"] = first
    c3d["data"]["points"] = points
    c3d["data"]["meta_points"] = {
        "residuals": residuals,
        "camera_masks": np.zeros((7, len(names), n_frames), dtype=bool),
    }
    # ezc3d appends ".c3d" to a path without it: write beside tmp, then move onto tmp.
    target = tmp.parent / (tmp.name + ".c3d")
    try:
        c3d.write(str(target))
        os.replace(target, tmp)
    except OSError as exc:
        raise InputError(
            f"{where(path)}: cannot be written ({exc}); check the folder and its permissions"
        ) from None
    finally:
        if target.exists():
            target.unlink()


def _first_frame(mocap: MocapRecording, path: Path) -> int:
    """The 0-based first frame that puts the recording's time stamps on ``k / fs``.

    C3D keeps no time stamps, only the first frame's number: the recording's times must
    be ``(k + arange(n)) / fs`` for a whole ``k >= 0`` (within 1e-3 of a frame period).
    """
    if mocap.time_s is None:
        return 0
    fs = mocap.fs_hz
    k = int(round(float(mocap.time_s[0]) * fs))
    expected = (k + np.arange(mocap.n_frames)) / fs
    if k < 0 or np.max(np.abs(mocap.time_s - expected)) > 1e-3 / fs:
        raise InputError(
            f"{where(path)}: C3D keeps no time stamps, only a first frame number, and the recording's"
            f" times (from {float(mocap.time_s[0])!r} s) are not whole frames of 1/{fs!r} s from 0;"
            " shift its clock or write CSV/TSV"
        )
    return k
