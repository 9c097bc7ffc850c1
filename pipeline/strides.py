"""Strides between successive initial contacts of one leg, their flags, and summaries.

Stride length is the distance between the positions at successive initial contacts of
the same leg, in 3D and in the horizontal plane (earth x-y).

Flags
-----
A stride the pipeline trusts has no flag; otherwise ``flags`` lists, ``;``-separated:

``edge``
    The stride reaches into a final moving period that no stance closed, so its drift
    was not removed (or it touches a bout boundary).
``gap``
    It contains a gap in the file that a reader filled, longer than 25 ms
    (``pipeline.study.GAP_FLAG_S``; shorter ones are a few interpolated samples).
``saturated``
    A sample of it reached the sensor's range (clipping).
``turn``
    The heading changed by more than ``turn_deg`` over the stride (earth-frame yaw from
    the angular rate).
``no_stance``
    It lasts more than 1.6 times the leg's median stride: a stance period, and the
    contact that opens it, was missed inside it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["Strides", "extract_strides", "FLAG_VOCABULARY", "TURN_DEG"]

FLAG_VOCABULARY = ("edge", "gap", "saturated", "turn", "no_stance")

#: A stride whose heading changes by more than this (degrees) is flagged ``turn``.
TURN_DEG = 30.0


class Strides(NamedTuple):
    """One entry per stride of one leg; ``i_*`` index the leg's samples."""

    i_start: np.ndarray
    i_end: np.ndarray
    length_m: np.ndarray
    length_horizontal_m: np.ndarray
    duration_s: np.ndarray
    stance_s: np.ndarray
    swing_s: np.ndarray
    speed_m_s: np.ndarray
    flags: tuple[str, ...]

    @property
    def n(self) -> int:
        return int(self.i_start.shape[0])

    @property
    def trusted(self) -> np.ndarray:
        return np.array([f == "" for f in self.flags], dtype=bool)


def extract_strides(
    position_m: np.ndarray,
    contacts: np.ndarray,
    stance: np.ndarray,
    fs_hz: float,
    *,
    open_end: int | None = None,
    inserted: np.ndarray | None = None,
    saturated: np.ndarray | None = None,
    yaw_rad: np.ndarray | None = None,
    turn_deg: float = TURN_DEG,
) -> Strides:
    """Strides from contacts ``(k,)`` on positions ``(n, 3)``; see the module for flags."""
    ic = np.asarray(contacts, dtype=np.int64)
    n = position_m.shape[0]
    if ic.size < 2:
        e = np.zeros(0)
        ei = np.zeros(0, dtype=np.int64)
        return Strides(ei, ei, e, e, e, e, e, e, ())
    i0, i1 = ic[:-1], ic[1:]
    d = position_m[i1] - position_m[i0]
    length = np.linalg.norm(d, axis=1)
    horiz = np.linalg.norm(d[:, :2], axis=1)
    duration = (i1 - i0) / fs_hz
    cs = np.concatenate([[0], np.cumsum(stance, dtype=np.int64)])
    stance_s = (cs[i1] - cs[i0]) / fs_hz
    swing_s = duration - stance_s
    speed = length / duration
    med = np.median(duration)

    def any_in(mask: np.ndarray | None) -> np.ndarray:
        if mask is None:
            return np.zeros(i0.size, dtype=bool)
        c = np.concatenate([[0], np.cumsum(mask, dtype=np.int64)])
        return (c[i1 + 1] - c[i0]) > 0

    end = n if open_end is None else open_end
    edge = i1 >= end
    gap = any_in(inserted)
    sat = any_in(saturated)
    turn = (
        (np.abs(yaw_rad[i1] - yaw_rad[i0]) > np.deg2rad(turn_deg))
        if yaw_rad is not None
        else np.zeros(i0.size, dtype=bool)
    )
    long = duration > 1.6 * med
    marks = (("edge", edge), ("gap", gap), ("saturated", sat), ("turn", turn), ("no_stance", long))
    flags = [""] * i0.size
    for k in np.flatnonzero(edge | gap | sat | turn | long):
        flags[k] = ";".join(name for name, m in marks if m[k])
    return Strides(i0, i1, length, horiz, duration, stance_s, swing_s, speed, tuple(flags))
