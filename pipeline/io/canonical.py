"""The canonical IMU CSV of DESIGN.md: self-describing, units in the column names.

Columns: ``acc_x_<u>, acc_y_<u>, acc_z_<u>`` with ``<u>`` in {``g``, ``m_s2``};
``gyr_x_<v>, gyr_y_<v>, gyr_z_<v>`` with ``<v>`` in {``deg_s``, ``rad_s``}; optional
``time_s`` (device or host time stamps, seconds) and ``sample`` (a counter that advances
by one per sample, so a step of ``k`` means ``k - 1`` lost samples). Column order is free;
any other column, an unknown unit, a missing axis or mixed units are refused, naming the
column, so that a file cannot be misread.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .._atomic import atomic_path, check_writable
from ..errors import InputError, where
from ..types import LegRecording
from ._common import ACC_TO_SI, ACC_UNITS, GYR_TO_SI, GYR_UNITS, RawImu, check_unit_option
from ._csv import (
    Table,
    fast_columns,
    fast_file_columns,
    numeric_block,
    read_table,
    scan_input,
    stack_columns,
)

__all__ = ["parse_canonical", "write_canonical_imu", "is_canonical_header"]

_COL = re.compile(r"^(acc|gyr)_([xyz])_(.+)$")
_UNITS = {"acc": ACC_UNITS, "gyr": GYR_UNITS}


def is_canonical_header(cells: tuple[str, ...]) -> bool:
    """True when a header row names canonical sensor columns (``acc_x_g``, ``gyr_z_rad_s``...)."""
    return any(_COL.match(c) for c in cells)


def _header(path: Path, text: str) -> tuple[str, ...]:
    import csv
    import io

    end = text.find("\n")
    first = next(csv.reader(io.StringIO(text[: end if end >= 0 else len(text)])), [])
    return tuple(c.strip() for c in first)


def parse_canonical_file(path: Path) -> RawImu | None:
    """The fast path on the file itself, or None when the careful path must decide.

    Used before the text checks of :func:`pipeline.io._csv.read_text`: a file that
    pyarrow reads as a clean numeric table under a canonical header cannot be binary,
    empty or malformed; anything else returns None and goes the careful way (a header
    that is not valid too: the careful path names the first problem of the file). The
    file is scanned once in pieces and parsed straight into the acceleration and rate
    arrays (:func:`pipeline.io._csv.fast_file_columns`; a long file one batch at a time,
    never held whole in memory).

    Raises
    ------
    InputError
        What :func:`pipeline.io._csv.read_input_bytes` refuses (no such file, not a
        regular file, too large, unreadable), and a fractional sample counter.
    """
    scan = scan_input(path)
    if not scan.first_line:
        return None
    try:
        head = scan.first_line.decode("utf-8-sig")
    except UnicodeDecodeError:
        return None
    header = _header(path, head)
    if not is_canonical_header(header) or scan.first_line.count(b",") + 1 != len(header):
        return None
    try:
        lay = _layout(path, header)
    except InputError:
        return None
    groups = [lay.acc, lay.gyr] + [[c] for c in lay.extra]
    fast = fast_file_columns(path, scan, groups)
    if fast is None:
        return None
    extra = {c: a[:, 0] for c, a in zip(lay.extra, fast[2:], strict=True)}
    lines = np.arange(2, 2 + scan.n_rows, dtype=np.int64)
    return _raw(path, lay, fast[0], fast[1], extra.get(lay.time_s), extra.get(lay.sample), lines)


def parse_canonical(path: Path, text: str) -> RawImu:
    fast = fast_columns(text, 1)
    if fast is not None:
        header = _header(path, text)
        if len(fast) == len(header):
            lines = np.arange(2, 2 + fast[0].shape[0], dtype=np.int64)
            return _parse(path, header, None, fast, lines)
    table: Table = read_table(path, 1, text=text)
    return _parse(path, table.header[0], table, None, table.lines)


class _Layout(NamedTuple):
    """Where a canonical header puts each quantity (0-based columns) and its units."""

    acc: list[int]
    gyr: list[int]
    time_s: int | None
    sample: int | None
    acc_unit: str
    gyr_unit: str

    @property
    def extra(self) -> list[int]:
        return [c for c in (self.time_s, self.sample) if c is not None]


def _layout(path: Path, header) -> _Layout:
    """Validate a canonical header, naming the column at fault."""
    seen: dict[str, int] = {}
    for j, name in enumerate(header):
        if name in seen:
            raise InputError(
                f"{where(path, 1, name)}: column appears twice (columns {seen[name] + 1} and {j + 1}); keep one"
            )
        seen[name] = j
    positions: dict[tuple[str, str], int] = {}
    units: dict[str, tuple[str, str]] = {}
    for j, name in enumerate(header):
        if name in ("time_s", "sample"):
            continue
        m = _COL.match(name)
        if m is None:
            raise InputError(
                f"{where(path, 1, name)}: not a canonical IMU column; columns are time_s, sample,"
                " acc_<x|y|z>_<g|m_s2> and gyr_<x|y|z>_<deg_s|rad_s>; rename or remove it"
            )
        kind, axis, unit = m.groups()
        if unit not in _UNITS[kind]:
            raise InputError(
                f"{where(path, 1, name)}: unknown unit {unit!r} for {kind}; use one of"
                f" {', '.join(_UNITS[kind])} (e.g. {kind}_{axis}_{_UNITS[kind][0]})"
            )
        if kind in units and units[kind][0] != unit:
            raise InputError(
                f"{where(path, 1, name)}: mixed units: {units[kind][1]!r} is in {units[kind][0]} but this"
                f" column in {unit}; give all three {kind} axes in one unit"
            )
        units.setdefault(kind, (unit, name))
        positions[(kind, axis)] = j
    for kind in ("acc", "gyr"):
        for axis in "xyz":
            if (kind, axis) not in positions:
                unit = units.get(kind, (f"<{'|'.join(_UNITS[kind])}>", ""))[0]
                raise InputError(
                    f"{where(path, 1, f'{kind}_{axis}_{unit}')}: column missing; a canonical IMU file needs"
                    f" {kind}_x, {kind}_y and {kind}_z with a unit suffix"
                )
    return _Layout(
        acc=[positions[("acc", a)] for a in "xyz"],
        gyr=[positions[("gyr", a)] for a in "xyz"],
        time_s=seen.get("time_s"),
        sample=seen.get("sample"),
        acc_unit=units["acc"][0],
        gyr_unit=units["gyr"][0],
    )


def _parse(path: Path, header, table: Table | None, fast: list[np.ndarray] | None, lines) -> RawImu:
    lay = _layout(path, header)
    cols = lay.acc + lay.gyr + lay.extra
    if fast is not None:
        columns = [fast[c] for c in cols]
    else:
        block = numeric_block(table, cols, [header[c] for c in cols])
        columns = list(block.T)
    extra = dict(zip(lay.extra, columns[6:], strict=True))
    return _raw(
        path,
        lay,
        stack_columns(columns[0:3]),
        stack_columns(columns[3:6]),
        extra.get(lay.time_s),
        extra.get(lay.sample),
        lines,
    )


def _raw(path: Path, lay: _Layout, acc, gyr, time_s, counter, lines) -> RawImu:
    if counter is not None:
        frac = counter != np.rint(counter)
        if frac.any():
            i = int(np.argmax(frac))
            raise InputError(
                f"{where(path, int(lines[i]), 'sample')}: sample counter {float(counter[i])!r} is not an integer;"
                " the sample column counts samples (drop it if it is something else)"
            )
    return RawImu(
        path=path,
        fmt="canonical",
        acc=acc,
        gyr=gyr,
        acc_unit=lay.acc_unit,
        gyr_unit=lay.gyr_unit,
        unit_source="column names",
        lines=lines,
        time_s=time_s,
        counter=counter,
        counter_kind="sample" if counter is not None else None,
    )


def write_canonical_imu(
    rec: LegRecording,
    path: str | os.PathLike,
    *,
    force: bool = False,
    acc_unit: str = "m_s2",
    gyr_unit: str = "rad_s",
) -> None:
    """Write a recording as canonical CSV, atomically, at full float precision.

    Parameters
    ----------
    rec:
        The recording; ``time_s`` becomes the first column when present.
    path:
        Output file; an existing one is refused unless ``force``.
    acc_unit, gyr_unit:
        Units of the written columns (``g``/``m_s2``, ``deg_s``/``rad_s``). In SI (the
        default) a read gives back the same float64 values bit for bit; every value is
        written as the shortest decimal that round-trips (Python ``repr``).

    Notes
    -----
    No ``sample`` column is written: after the reader's repairs the samples are evenly
    spaced, and a counter would only restate the row number.
    """
    acc_unit = check_unit_option("acc_unit", acc_unit)
    gyr_unit = check_unit_option("gyr_unit", gyr_unit)
    p = check_writable(path, force)
    acc = np.asarray(rec.acc_m_s2, dtype=np.float64)
    gyr = np.asarray(rec.gyr_rad_s, dtype=np.float64)
    if acc_unit != "m_s2":
        acc = acc / ACC_TO_SI[acc_unit]
    if gyr_unit != "rad_s":
        gyr = gyr / GYR_TO_SI[gyr_unit]
    names = [f"acc_{a}_{acc_unit}" for a in "xyz"] + [f"gyr_{a}_{gyr_unit}" for a in "xyz"]
    cols = [acc, gyr]
    if rec.time_s is not None:
        names.insert(0, "time_s")
        cols.insert(0, np.asarray(rec.time_s, dtype=np.float64)[:, None])
    data = np.hstack(cols)
    body = "\n".join(",".join(map(repr, row)) for row in data.tolist())
    with atomic_path(p, force) as tmp:
        tmp.write_text(",".join(names) + "\n" + body + ("\n" if body else ""), encoding="utf-8")
