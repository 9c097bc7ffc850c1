"""Repairs shared by every IMU reader: exact duplicate rows, order checks, gap filling.

Loggers write the same row twice and lose rows (the real x-io NGIMU recording in
``../shared/data`` does both). A reader applies, in order:

1. :func:`drop_exact_duplicates`: a row whose key (time stamp or sample counter) and
   values equal the row before is a repeated write and is dropped. The same key with
   other values is an error: no rule can say which row is right.
2. :func:`check_increasing`: a key that goes back is an error naming the line.
3. :func:`find_gaps`: a counter step above one means lost samples; from time stamps, a
   lasting shift of the stamps by whole sample periods does
   (:func:`~pipeline.io.timing.find_lost_samples`): a late stamp followed by an early
   one, or stamps that bunch, are jitter, and nothing is inserted for them.
4. :func:`fill_gaps`: the lost samples are put back on the uniform grid by linear
   interpolation between their neighbours, with row index ``-1``, so that the sample
   index keeps counting sample periods (the integration and the rate fit need that).

Everything found goes into the reader's :class:`~pipeline.types.ReadReport`.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import InputError, where
from .timing import find_lost_samples

__all__ = ["drop_exact_duplicates", "check_increasing", "find_gaps", "fill_gaps", "Filled"]


def _line(lines: np.ndarray | None, i: int) -> int | None:
    return None if lines is None else int(lines[i])


def _loc(source: str | Path, lines: np.ndarray | None, i: int, column: str | None = None) -> str:
    if lines is None:
        return f"'{source}', sample {i}" + ("" if column is None else f", column '{column}'")
    return where(source, _line(lines, i), column)


def drop_exact_duplicates(
    key: np.ndarray,
    values: np.ndarray,
    *,
    source: str | Path = "recording",
    lines: np.ndarray | None = None,
    key_name: str = "time stamp",
) -> np.ndarray:
    """Mask that drops rows repeating the row before exactly.

    Parameters
    ----------
    key:
        ``(n,)`` time stamps (s) or sample/packet counter of each row.
    values:
        ``(n, k)`` the row's other values, in file units.
    source, lines, key_name:
        For messages: the file, the ``(n,)`` 1-based line of each row, the key's name.

    Returns
    -------
    ``(n,)`` bool, True for the rows to keep.

    Raises
    ------
    InputError
        A row with the key of the row before but other values.
    """
    key = np.asarray(key, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64).reshape(key.shape[0], -1)
    keep = np.ones(key.shape[0], dtype=bool)
    if key.shape[0] < 2:
        return keep
    same_key = key[1:] == key[:-1]
    same_vals = (values[1:] == values[:-1]).all(axis=1)
    conflict = same_key & ~same_vals
    if conflict.any():
        i = int(np.argmax(conflict)) + 1
        before = "" if lines is None else f" (line {int(lines[i - 1])})"
        raise InputError(
            f"{_loc(source, lines, i)}: {key_name} {float(key[i])!r} repeats the row before{before} with other values;"
            " remove the wrong row (no rule can tell which one is right)"
        )
    keep[1:] = ~same_key
    return keep


def check_increasing(
    key: np.ndarray,
    *,
    source: str | Path = "recording",
    lines: np.ndarray | None = None,
    key_name: str = "time stamp",
) -> None:
    """Refuse a key (time stamp or counter) that does not strictly increase.

    Run after :func:`drop_exact_duplicates`, so an equal key here is a repeat that is not
    adjacent or not exact.
    """
    key = np.asarray(key, dtype=np.float64)
    d = np.diff(key)
    bad = ~(d > 0)
    if bad.any():
        i = int(np.argmax(bad)) + 1
        before = "" if lines is None else f" at line {int(lines[i - 1])}"
        what = "repeats" if d[i - 1] == 0 else "goes back from"
        raise InputError(
            f"{_loc(source, lines, i)}: {key_name} {float(key[i])!r} {what} {float(key[i - 1])!r}{before};"
            " it must increase from row to row: sort the rows or remove the repeated ones"
        )


def find_gaps(key: np.ndarray, *, unit_step: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Where samples are missing, and how many.

    Parameters
    ----------
    key:
        ``(n,)`` strictly increasing time stamps (s) or sample counter.
    unit_step:
        The step of one sample period. ``None`` (time stamps): lost samples are where the
        stamps fall behind their row count by whole periods and stay behind
        (:func:`~pipeline.io.timing.find_lost_samples`); a late stamp that the next one
        makes up for is jitter. ``1`` (a counter): a step ``s > 1`` holds ``s - 1`` lost
        samples.

    Returns
    -------
    positions:
        ``(m,)`` int64, index of the sample that follows each gap.
    n_missing:
        ``(m,)`` int64, lost samples before it (each >= 1).
    """
    key = np.asarray(key, dtype=np.float64)
    if key.shape[0] < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if unit_step is None:
        return find_lost_samples(key)
    inc = np.maximum(np.rint(np.diff(key) / unit_step), 1).astype(np.int64)
    pos = np.flatnonzero(inc > 1)
    return (pos + 1).astype(np.int64), (inc[pos] - 1).astype(np.int64)


class Filled(NamedTuple):
    """Result of :func:`fill_gaps`: ``values`` ``(N, k)``, ``time_s`` ``(N,)`` or None, and
    ``origin`` ``(N,)`` int64 (the input index of each sample, ``-1`` where inserted)."""

    values: np.ndarray
    time_s: np.ndarray | None
    origin: np.ndarray


def fill_gaps(
    values: np.ndarray,
    positions: np.ndarray,
    n_missing: np.ndarray,
    *,
    time_s: np.ndarray | None = None,
) -> Filled:
    """Insert lost samples on the uniform grid by linear interpolation.

    Parameters
    ----------
    values:
        ``(n, k)`` samples (any units; interpolation is per column).
    positions, n_missing:
        From :func:`find_gaps`: before sample ``positions[j]``, ``n_missing[j]`` samples
        were lost.
    time_s:
        ``(n,)`` optional time stamps; inserted stamps split their gap evenly.

    Returns
    -------
    Filled
        With ``N = n + n_missing.sum()`` samples; the input samples are kept bit for bit.
    """
    values = np.asarray(values, dtype=np.float64)
    n = values.shape[0]
    positions = np.asarray(positions, dtype=np.int64)
    n_missing = np.asarray(n_missing, dtype=np.int64)
    shift = np.zeros(n, dtype=np.int64)
    if positions.size:
        np.add.at(shift, positions, n_missing)
    new_idx = np.arange(n, dtype=np.int64) + np.cumsum(shift)
    total = n + int(n_missing.sum())
    grid = np.arange(total, dtype=np.float64)
    out = np.empty((total, values.shape[1]), dtype=np.float64)
    for c in range(values.shape[1]):
        out[:, c] = np.interp(grid, new_idx.astype(np.float64), values[:, c])
    out[new_idx] = values
    t_out = None
    if time_s is not None:
        t = np.asarray(time_s, dtype=np.float64)
        t_out = np.interp(grid, new_idx.astype(np.float64), t)
        t_out[new_idx] = t
    origin = np.full(total, -1, dtype=np.int64)
    origin[new_idx] = np.arange(n, dtype=np.int64)
    return Filled(out, t_out, origin)
