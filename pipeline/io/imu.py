"""Read an IMU recording of any supported format into a :class:`~pipeline.types.LegRecording`.

Formats: ``canonical`` (:mod:`pipeline.io.canonical`), ``ngimu``
(:mod:`pipeline.io.ngimu`), ``ximu`` (:mod:`pipeline.io.ximu`), ``gaitmap``
(:mod:`pipeline.io.gaitmap`), ``xsens`` (:mod:`pipeline.io.xsens`) and ``gaittoolbox``
(:mod:`pipeline.io.gaittoolbox`); each module's docstring says what it assumes and why. All
share the repairs of :mod:`pipeline.io.repair` (exact duplicates dropped, gaps filled) and
record what they found in the recording's :class:`~pipeline.types.ReadReport`.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

from ..constants import DEFAULT_MOUNT, IMU_FORMATS, MOUNTS, SIDES
from ..errors import InputError
from ..types import LegRecording
from ._common import finish
from ._csv import excerpt, read_text
from .canonical import is_canonical_header, parse_canonical, parse_canonical_file
from .gaitmap import is_gaitmap_header, parse_gaitmap
from .gaittoolbox import is_gaittoolbox_text, parse_gaittoolbox
from .ngimu import parse_ngimu
from .ximu import parse_ximu
from .xsens import is_xsens_text, parse_xsens

__all__ = ["FORMATS", "detect_format", "read_imu"]

FORMATS = IMU_FORMATS


def _first_rows(text: str, n: int = 2) -> list[tuple[str, ...]]:
    out: list[tuple[str, ...]] = []
    try:
        for row in csv.reader(io.StringIO(text[:65536], newline="")):
            if any(c.strip() for c in row):
                out.append(tuple(c.strip() for c in row))
                if len(out) == n:
                    break
    except csv.Error:
        pass
    return out


def _refuse_mocap(p: Path) -> None:
    """A mocap file given where an IMU recording belongs: say so, and where it goes."""
    from .mocap import sniff_mocap

    kind = sniff_mocap(p)
    if kind is not None:
        raise InputError(
            f"'{p}': a motion-capture file ({kind.upper()} markers), not an IMU recording;"
            " name it in a manifest's mocap_path column (gaitcal inspect reads it as mocap)"
        )


def detect_format(path: str | os.PathLike, *, text: str | None = None) -> str:
    """Tell a file's format from its header.

    Returns
    -------
    One of :data:`FORMATS`.

    Raises
    ------
    InputError
        When the header matches none of them (the message names ``--format``).
    """
    p = Path(path)
    if text is None:
        _refuse_mocap(p)  # a C3D file is binary: before it is read as text
        text = read_text(p)
    if text.lstrip().startswith("//"):  # both formats open with '//' comment lines
        if is_xsens_text(text):
            return "xsens"
        if is_gaittoolbox_text(text):
            return "gaittoolbox"
    rows = _first_rows(text)
    first = rows[0] if rows else ()
    second = rows[1] if len(rows) > 1 else None
    if first[:1] == ("Time (s)",) and any(
        c.startswith(("Gyroscope", "Accelerometer")) for c in first
    ):
        return "ngimu"
    if first[:1] == ("Packet number",):
        return "ximu"
    if is_canonical_header(first):
        return "canonical"
    if is_gaitmap_header(first, second):
        return "gaitmap"
    _refuse_mocap(p)
    if len(first) == 1:
        for sep, name in ((";", "semicolons"), ("\t", "tabs")):
            if sep in first[0]:
                raise InputError(
                    f"'{p}', line 1: the header is separated by {name}, not commas;"
                    " save the table as comma-separated CSV"
                )
    shown = excerpt(",".join(first))
    raise InputError(
        f"'{p}', line 1: cannot tell the recording format from the header {shown};"
        f" pass fmt= (--format) one of {', '.join(FORMATS)}"
    )


def read_imu(
    path: str | os.PathLike,
    *,
    fmt: str | None = None,
    side: str = "left",
    fs_nominal_hz: float | None = None,
    subject: str | None = None,
    trial: str = "",
    device: str = "",
    acc_unit: str | None = None,
    gyr_unit: str | None = None,
    sensor: str | None = None,
    mount: str = DEFAULT_MOUNT,
) -> LegRecording:
    """Read one IMU recording.

    Parameters
    ----------
    path:
        The file.
    fmt:
        One of :data:`FORMATS`; detected from the header when None.
    side:
        ``left`` or ``right``: the leg it was worn on. In a gaitmap file with several
        sensors it also picks the sensor whose name holds that word (``left_sensor``)
        when ``sensor`` is not given.
    fs_nominal_hz:
        The device's nominal rate (Hz). Only ``xsens`` and ``gaittoolbox`` files state
        one; there it is taken from the file, and a different one given is refused.
    subject:
        Defaults to the file's stem.
    trial, device:
        Metadata (``device`` is the IMU's id).
    acc_unit, gyr_unit:
        ``g``/``m_s2`` and ``deg_s``/``rad_s``: settle units a format does not state
        (gaitmap) or override those it states (with a note in the report).
    sensor:
        The sensor to read from a gaitmap file that holds several.
    mount:
        Where it was worn: ``shank`` (default) or ``foot`` (``--mount``); the algorithm
        defaults follow from it (:mod:`pipeline.mounts`).

    Returns
    -------
    LegRecording
        Acceleration in m/s^2 and angular rate in rad/s, repaired (see
        :mod:`pipeline.io.repair`), with ``row_index`` mapping samples to file data rows
        and ``report`` saying what was found.

    Raises
    ------
    InputError
        For anything that keeps the file from being read with certainty; the message
        names the file, the line or column and the fix.
    """
    if side not in SIDES:
        raise InputError(f"side (--side) must be 'left' or 'right', got {side!r}")
    if fmt is not None and fmt not in FORMATS:
        raise InputError(f"format (--format) must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if mount not in MOUNTS:
        raise InputError(f"mount (--mount) must be one of {', '.join(MOUNTS)}, got {mount!r}")
    if fs_nominal_hz is not None:
        try:
            fs_nominal_hz = float(fs_nominal_hz)
        except (TypeError, ValueError):
            raise InputError(
                f"nominal rate (--fs) must be a number in Hz, got {fs_nominal_hz!r}"
            ) from None
        if not (fs_nominal_hz > 0 and fs_nominal_hz < float("inf")):
            raise InputError(
                f"nominal rate (--fs) must be a positive number of Hz, got {fs_nominal_hz!r}"
            )
    p = Path(path)
    raw = None
    if fmt in (None, "canonical") and sensor is None and p.is_file():
        raw = parse_canonical_file(p)  # fast path, see its docstring
        if raw is not None:
            fmt = "canonical"
    if raw is None:
        if fmt is None and p.is_file():
            _refuse_mocap(p)  # a C3D file is binary: before it is read as text
        text = read_text(p)
        if fmt is None:
            fmt = detect_format(p, text=text)
        if sensor is not None and fmt != "gaitmap":
            raise InputError(
                f"'{p}': sensor={sensor!r} (--sensor) applies to gaitmap files only, this one is {fmt}"
            )
        if fmt == "canonical":
            raw = parse_canonical(p, text)
        elif fmt == "ngimu":
            raw = parse_ngimu(p, text)
        elif fmt == "ximu":
            raw = parse_ximu(p, text)
        elif fmt == "xsens":
            raw = parse_xsens(p, text)
        elif fmt == "gaittoolbox":
            raw = parse_gaittoolbox(p, text)
        else:
            raw = parse_gaitmap(p, text, sensor=sensor, side=side)
    raw.notes.insert(0, f"format: {fmt}")
    return finish(
        raw,
        side=side,
        fs_nominal_hz=fs_nominal_hz,
        subject=subject,
        trial=trial,
        device=device,
        acc_unit=acc_unit,
        gyr_unit=gyr_unit,
        mount=mount,
    )
