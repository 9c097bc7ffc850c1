"""gaittoolbox IMU CSV (NeuRA / UNSW, github gait-tech/gaittoolbox): ``//`` lines, then columns.

Layout (``neura-sparse-sample/imu/*.csv``)::

    // fs=100 nSamples=955
    // frame=world
    // origFName=data/neura-sparse01/rawimu/S02-Trial-Walk-1
    // idx=1120,2074
    ori_1,ori_2,ori_3,ori_4,acc_1,acc_2,acc_3,gyr_1,gyr_2,gyr_3,mag_1,mag_2,mag_3

The comment lines hold ``key=value`` pairs: ``fs`` is the rate (Hz), ``nSamples`` the
number of data rows (a file with another number is refused: it was cut or appended to),
``idx`` the first and last (1-based) rows of the original recording the file was cut from
(reported). ``ori_1..4`` is the sensor's orientation in the world frame (scalar first),
``acc_*`` and ``gyr_*`` are in the sensor frame, ``mag_*`` is ignored.

Units: the toolbox's convention, acceleration in m/s^2 and angular rate in rad/s; the file
does not say so. The accelerometer unit is checked by gravity at rest and the gyroscope
unit by the orientation quaternions (:func:`pipeline.io.xsens.gyro_unit_by_orientation`),
as for Xsens exports. There are no time stamps and no sample counter, so lost samples
cannot be detected (the report says so).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import InputError, where
from ._common import RawImu
from ._csv import numeric_block, read_table
from .xsens import gyro_unit_by_orientation, split_comment_header

__all__ = ["parse_gaittoolbox", "is_gaittoolbox_text"]

_PAIR = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)=(\S+)")
_NEED = ("acc_1", "acc_2", "acc_3", "gyr_1", "gyr_2", "gyr_3")
_ORI = ("ori_1", "ori_2", "ori_3", "ori_4")


def _pairs(comments: list[tuple[int, str]]) -> dict[str, tuple[int, str]]:
    out: dict[str, tuple[int, str]] = {}
    for line, c in comments:
        for key, value in _PAIR.findall(c):
            out.setdefault(key, (line, value))
    return out


def is_gaittoolbox_text(text: str) -> bool:
    """True for a gaittoolbox CSV: ``//`` lines then a header with ``acc_1`` and ``gyr_1``."""
    comments, _, header, _ = split_comment_header(text[:65536])
    cells = {c.strip() for c in header.split(",")}
    return bool(comments) and {"acc_1", "gyr_1"} <= cells


def _positive(path: Path, line: int, key: str, value: str, *, integer: bool) -> float:
    try:
        v = float(value)
    except ValueError:
        v = float("nan")
    if not (np.isfinite(v) and v > 0) or (integer and v != int(v)):
        what = "a positive whole number" if integer else "a positive number"
        raise InputError(
            f"{where(path, line)}: {key}={value!r} is not {what}; correct that comment line"
        )
    return v


def parse_gaittoolbox(path: Path, text: str) -> RawImu:
    comments, blanked, header_line, header_no = split_comment_header(text)
    if not header_line:
        raise InputError(
            f"'{path}': holds only '//' comment lines; a gaittoolbox CSV needs a header row"
            " (ori_1..4, acc_1..3, gyr_1..3) and data rows"
        )
    table = read_table(path, 1, text=blanked)
    cells = list(table.header[0])
    col: dict[str, int] = {}
    for j, name in enumerate(cells):
        if name in col:
            raise InputError(f"{where(path, header_no, name)}: column appears twice; keep one")
        col[name] = j
    missing = [c for c in _NEED if c not in col]
    if missing:
        raise InputError(
            f"{where(path, header_no, missing[0])}: column missing; a gaittoolbox IMU file needs"
            f" {', '.join(_NEED)}; is this the right --format?"
        )
    block = numeric_block(table, [col[c] for c in _NEED], list(_NEED))
    pairs = _pairs(comments)
    notes: list[str] = []
    rate = None
    rate_line = None
    if "fs" in pairs:
        rate_line, value = pairs["fs"]
        rate = _positive(path, rate_line, "fs", value, integer=False)
    else:
        notes.append("no 'fs=' comment: give the nominal rate (--fs)")
    if "nSamples" in pairs:
        line, value = pairs["nSamples"]
        n = int(_positive(path, line, "nSamples", value, integer=True))
        if n != block.shape[0]:
            raise InputError(
                f"{where(path, line)}: nSamples={n} but the file holds {block.shape[0]} data rows;"
                " the file was cut or appended to: export it again"
            )
    if "idx" in pairs:
        notes.append(f"cut from rows {pairs['idx'][1]} (1-based) of the original recording")
    if "frame" in pairs:
        notes.append(f"orientation frame: {pairs['frame'][1]}")
    measured = None
    if all(c in col for c in _ORI):
        try:
            quat = numeric_block(table, [col[c] for c in _ORI], list(_ORI))
        except InputError:
            quat = None
            notes.append("gyroscope unit not checked: the ori_* columns are not all numbers")
        if quat is not None and rate is not None:
            measured, note = gyro_unit_by_orientation(quat, block[:, 3:6], rate)
            notes.append(note)
    else:
        notes.append("no ori_1..4 columns: the gyroscope unit (rad/s) cannot be checked")
    ignored = [c for c in cells if c not in _NEED]
    if ignored:
        notes.append(f"columns ignored: {', '.join(ignored)}")
    return RawImu(
        path=path,
        fmt="gaittoolbox",
        acc=block[:, 0:3],
        gyr=block[:, 3:6],
        acc_unit="m_s2",
        gyr_unit="rad_s",
        unit_source="gaittoolbox convention (acc m/s^2, gyr rad/s)",
        lines=table.lines,
        notes=notes,
        require_gravity_check=True,
        fs_stated_hz=rate,
        fs_stated_name=f"'fs=' comment (line {rate_line})" if rate_line else "",
        gyr_unit_measured=measured,
    )
