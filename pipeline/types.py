"""In-memory types of gaitcal: a leg recording, mocap, a trial and a study.

All arrays are float64 in SI units (m/s^2, rad/s, m, s). Types validate themselves when
built (shapes, dtypes, finiteness, sides) so that the stages downstream can assume valid
input. They are frozen dataclasses: a stage returns new values, it never edits its input.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np

from .constants import DEFAULT_MOUNT, MOUNTS, SIDES
from .errors import InputError

__all__ = ["LegRecording", "MocapRecording", "MocapLink", "Trial", "Study", "ReadReport"]


def _as_vec3(name: str, value: object, source: str) -> np.ndarray:
    arr = np.ascontiguousarray(value, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(f"{source}: {name} must have shape (n, 3), got {arr.shape}")
    return arr


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class ReadReport:
    """What a reader found and repaired in a file.

    Attributes
    ----------
    n_rows:
        Data rows in the file.
    n_duplicates_removed:
        Exact duplicate rows (same time stamp and values) that were dropped.
    gaps:
        ``(row_index, n_missing)`` per gap: ``n_missing`` samples were missing before the
        file's row ``row_index`` (0-based data row).
    units:
        Units as read, e.g. ``{"acc": "g", "gyr": "deg_s"}``.
    notes:
        Free-text remarks (e.g. what a packet counter means).
    """

    n_rows: int
    n_duplicates_removed: int = 0
    gaps: tuple[tuple[int, int], ...] = ()
    units: Mapping[str, str] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    @property
    def n_missing(self) -> int:
        return int(sum(n for _, n in self.gaps))


@dataclass(frozen=True)
class LegRecording:
    """One IMU on one leg.

    Attributes
    ----------
    acc_m_s2, gyr_rad_s:
        ``(n, 3)`` float64 specific force (m/s^2) and angular rate (rad/s) in the sensor
        frame. Finite everywhere.
    fs_nominal_hz:
        Nominal sampling rate (the device's setting); ``None`` when unknown (then the
        rate must come from time stamps or an option).
    side:
        ``"left"`` or ``"right"``.
    time_s:
        Optional ``(n,)`` time stamps in seconds (device or host clock), strictly
        increasing after any repair.
    row_index:
        ``(n,)`` int64: the 0-based data row of the file each sample came from, ``-1`` for
        samples a reader inserted to fill a gap. ``None`` means ``arange(n)``.
    subject, trial, device:
        Metadata; ``device`` is the IMU's id (device parameters belong to it).
    mount:
        Where the IMU is worn, ``"shank"`` (default: the bracelets) or ``"foot"``; the
        algorithm defaults follow from it (:mod:`pipeline.mounts`).
    source:
        The file it was read from ("" when built in memory).
    report:
        What the reader found (duplicates, gaps, units).
    """

    acc_m_s2: np.ndarray
    gyr_rad_s: np.ndarray
    fs_nominal_hz: float | None
    side: str = "left"
    time_s: np.ndarray | None = None
    row_index: np.ndarray | None = None
    subject: str = ""
    trial: str = ""
    device: str = ""
    source: str = ""
    report: ReadReport | None = None
    mount: str = DEFAULT_MOUNT

    def __post_init__(self) -> None:
        src = self.source or "recording"
        acc = _as_vec3("acc_m_s2", self.acc_m_s2, src)
        gyr = _as_vec3("gyr_rad_s", self.gyr_rad_s, src)
        if acc.shape != gyr.shape:
            raise InputError(
                f"{src}: accelerometer has {acc.shape[0]} samples but gyroscope {gyr.shape[0]}"
            )
        for name, arr in (("acceleration", acc), ("angular rate", gyr)):
            if np.isfinite(arr).all():  # one flat pass; the rows only to name a bad one
                continue
            bad = ~np.isfinite(arr).all(axis=1)
            if bad.any():
                i = int(np.argmax(bad))
                raise InputError(
                    f"{src}: {name} is not finite at sample {i} ({int(bad.sum())} samples in all);"
                    " remove or repair those rows"
                )
        if self.side not in SIDES:
            raise InputError(f"{src}: side must be 'left' or 'right', got {self.side!r}")
        if self.mount not in MOUNTS:
            raise InputError(f"{src}: mount must be one of {', '.join(MOUNTS)}, got {self.mount!r}")
        if self.fs_nominal_hz is not None and not (
            np.isfinite(self.fs_nominal_hz) and self.fs_nominal_hz > 0
        ):
            raise InputError(
                f"{src}: nominal rate must be a positive number, got {self.fs_nominal_hz}"
            )
        object.__setattr__(self, "acc_m_s2", _readonly(acc))
        object.__setattr__(self, "gyr_rad_s", _readonly(gyr))
        n = acc.shape[0]
        if self.time_s is not None:
            t = np.ascontiguousarray(self.time_s, dtype=np.float64)
            if t.shape != (n,):
                raise InputError(f"{src}: time_s must have shape ({n},), got {t.shape}")
            if not np.isfinite(t).all():
                raise InputError(
                    f"{src}: time stamps are not finite at sample {int(np.argmax(~np.isfinite(t)))}"
                )
            if n > 1 and not (np.diff(t) > 0).all():
                i = int(np.argmax(~(np.diff(t) > 0))) + 1
                raise InputError(
                    f"{src}: time stamps do not increase at sample {i} ({t[i - 1]!r} then {t[i]!r})"
                )
            object.__setattr__(self, "time_s", _readonly(t))
        if self.row_index is not None:
            r = np.ascontiguousarray(self.row_index, dtype=np.int64)
            if r.shape != (n,):
                raise InputError(f"{src}: row_index must have shape ({n},), got {r.shape}")
            object.__setattr__(self, "row_index", _readonly(r))
        object.__setattr__(
            self, "fs_nominal_hz", None if self.fs_nominal_hz is None else float(self.fs_nominal_hz)
        )

    @property
    def n_samples(self) -> int:
        return int(self.acc_m_s2.shape[0])

    def rows(self) -> np.ndarray:
        """0-based file row of every sample (``-1`` for inserted samples)."""
        if self.row_index is None:
            return np.arange(self.n_samples, dtype=np.int64)
        return self.row_index


@dataclass(frozen=True)
class MocapRecording:
    """Marker trajectories from an optical motion-capture system.

    Attributes
    ----------
    positions_m:
        ``(n_frames, n_markers, 3)`` float64 in metres, lab frame; NaN marks an occlusion.
    marker_names:
        One name per marker, unique.
    fs_hz:
        Frame rate.
    time_s:
        Optional ``(n_frames,)`` time of each frame on the mocap clock.
    up:
        The lab axis that points up (``"x"``, ``"y"`` or ``"z"``).
    source:
        The file it was read from.
    notes:
        What the reader found and left out (e.g. a C3D file's joint angles and segment
        axes stored as points, which are not markers).
    """

    positions_m: np.ndarray
    marker_names: tuple[str, ...]
    fs_hz: float
    time_s: np.ndarray | None = None
    up: str = "z"
    source: str = ""
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        src = self.source or "mocap"
        pos = np.ascontiguousarray(self.positions_m, dtype=np.float64)
        names = tuple(str(m) for m in self.marker_names)
        if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[1] != len(names):
            raise InputError(
                f"{src}: positions must have shape (frames, {len(names)} markers, 3), got {pos.shape}"
            )
        if len(set(names)) != len(names):
            dup = sorted({m for m in names if names.count(m) > 1})
            raise InputError(f"{src}: marker names are not unique: {dup}")
        if np.isinf(pos).any():
            raise InputError(
                f"{src}: marker positions contain inf; use NaN or an empty cell for gaps"
            )
        if not (np.isfinite(self.fs_hz) and self.fs_hz > 0):
            raise InputError(f"{src}: mocap rate must be a positive number, got {self.fs_hz}")
        if self.up not in ("x", "y", "z"):
            raise InputError(f"{src}: up axis must be x, y or z, got {self.up!r}")
        if self.time_s is not None:
            t = np.ascontiguousarray(self.time_s, dtype=np.float64)
            if t.shape != (pos.shape[0],):
                raise InputError(f"{src}: time_s must have shape ({pos.shape[0]},), got {t.shape}")
            if t.size > 1 and not (np.diff(t) > 0).all():
                raise InputError(f"{src}: mocap time stamps do not increase")
            object.__setattr__(self, "time_s", _readonly(t))
        object.__setattr__(self, "positions_m", _readonly(pos))
        object.__setattr__(self, "marker_names", names)
        object.__setattr__(self, "fs_hz", float(self.fs_hz))

    @property
    def n_frames(self) -> int:
        return int(self.positions_m.shape[0])

    def marker(self, name: str) -> np.ndarray:
        """``(n_frames, 3)`` trajectory of one marker."""
        try:
            return self.positions_m[:, self.marker_names.index(name), :]
        except ValueError:
            raise InputError(
                f"{self.source or 'mocap'}: no marker {name!r}; markers are {list(self.marker_names)}"
            ) from None


@dataclass(frozen=True)
class MocapLink:
    """How one leg of a trial relates to its mocap: which markers, which offset.

    ``offset_s`` is the time on the mocap clock at the IMU's first sample;
    ``offset_given`` is False when the manifest left it empty (then 0 is only a default,
    and an evaluation may estimate it instead).
    """

    markers: tuple[str, ...]
    offset_s: float = 0.0
    offset_given: bool = True


@dataclass(frozen=True)
class Trial:
    """One walk: up to two legs, optional mocap and what the manifest says of it."""

    subject: str
    trial: str
    left: LegRecording | None = None
    right: LegRecording | None = None
    mocap: MocapRecording | None = None
    mocap_links: Mapping[str, MocapLink] = field(default_factory=dict)
    group: str = ""
    paretic_side: str = ""
    walkway_length_m: float | None = None
    loop: bool = False
    synchronised: bool = True
    """Whether the two legs share one clock (cadence over both legs needs it)."""

    def __post_init__(self) -> None:
        if self.left is None and self.right is None:
            raise InputError(f"trial {self.subject}/{self.trial}: has no leg recording")
        for side in SIDES:
            leg = getattr(self, side)
            if leg is not None and leg.side != side:
                raise InputError(
                    f"trial {self.subject}/{self.trial}: the {side} slot holds a {leg.side} recording"
                )
        if self.paretic_side not in ("", "left", "right", "none"):
            raise InputError(
                f"trial {self.subject}/{self.trial}: paretic_side must be left, right, none or empty,"
                f" got {self.paretic_side!r}"
            )
        for side, link in self.mocap_links.items():
            if side not in SIDES:
                raise InputError(
                    f"trial {self.subject}/{self.trial}: mocap link for unknown side {side!r}"
                )
            if self.mocap is not None:
                for m in link.markers:
                    self.mocap.marker(m)
        object.__setattr__(self, "mocap_links", MappingProxyType(dict(self.mocap_links)))

    @property
    def legs(self) -> tuple[LegRecording, ...]:
        return tuple(leg for leg in (self.left, self.right) if leg is not None)

    def leg(self, side: str) -> LegRecording | None:
        return getattr(self, side)


@dataclass(frozen=True)
class Study:
    """Trials read from a manifest."""

    trials: tuple[Trial, ...]
    manifest: Path | None = None

    def __post_init__(self) -> None:
        keys = [(t.subject, t.trial) for t in self.trials]
        if len(set(keys)) != len(keys):
            dup = sorted({k for k in keys if keys.count(k) > 1})
            raise InputError(f"{self.manifest or 'study'}: trials listed twice: {dup}")
        object.__setattr__(self, "trials", tuple(self.trials))

    @property
    def subjects(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(t.subject for t in self.trials))

    def by_subject(self, subject: str) -> tuple[Trial, ...]:
        return tuple(t for t in self.trials if t.subject == subject)
