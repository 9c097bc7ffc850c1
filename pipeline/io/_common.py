"""Private: what every IMU format reader shares once its table is parsed.

A format module turns its file into a :class:`RawImu` (arrays in the file's own units,
the units it states, its time stamps or counter, the line of each row); :func:`finish`
settles the units, applies the repairs of :mod:`pipeline.io.repair`, converts to SI and
builds the :class:`~pipeline.types.LegRecording` with its :class:`~pipeline.types.ReadReport`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.ndimage import uniform_filter1d

from ..constants import DEFAULT_MOUNT, DEG2RAD, STANDARD_GRAVITY_M_S2
from ..errors import InputError
from ..types import LegRecording, ReadReport
from . import repair

ACC_UNITS = ("g", "m_s2")
GYR_UNITS = ("deg_s", "rad_s")
ACC_TO_SI = {"g": STANDARD_GRAVITY_M_S2, "m_s2": 1.0}
GYR_TO_SI = {"deg_s": DEG2RAD, "rad_s": 1.0}


def check_unit_option(name: str, value: str | None) -> str | None:
    """Validate an ``acc_unit`` / ``gyr_unit`` option."""
    if value is None:
        return None
    allowed = ACC_UNITS if name == "acc_unit" else GYR_UNITS
    if value not in allowed:
        flag = "--" + name.replace("_", "-")
        raise InputError(
            f"option {name} ({flag}) must be one of {', '.join(allowed)}, got {value!r}"
        )
    return value


class GravityCheck(NamedTuple):
    """Gravity magnitude where the sensor is quietest, to check accelerometer units.

    Attributes
    ----------
    rest_norm_m_s2:
        Median ``|acc|`` (m/s^2, as read) over the quietest tenth of the recording (the
        samples whose moving standard deviation of ``|acc|`` over ``window`` samples is
        lowest: stance phases and standing). NaN when the recording is too short.
    window:
        The moving window (samples), about 0.25 s.
    verdict:
        ``"ok"`` (within 10 % of 9.81 m/s^2), ``"as_if_g"`` (about 1: the values are in g
        but were read as m/s^2), ``"as_if_m_s2"`` (about 96: m/s^2 read as g) or
        ``"inconclusive"``.
    """

    rest_norm_m_s2: float
    window: int
    verdict: str

    def describe(self) -> str:
        if not np.isfinite(self.rest_norm_m_s2):
            return "gravity check: recording too short"
        text = {
            "ok": "ok",
            "as_if_g": "FAILED: about 1, as if the values were in g",
            "as_if_m_s2": "FAILED: about 96, as if the values were in m/s^2",
            "inconclusive": "inconclusive: neither about 9.81 nor about 1",
        }[self.verdict]
        return f"gravity check: |acc| at rest {self.rest_norm_m_s2:.3f} m/s^2 ({text})"


_CHECK_MAX_SAMPLES = 1 << 18  # about 17 minutes at 256 Hz
_CHECK_BLOCKS = 64


def _check_blocks(n: int, window: int) -> list[slice]:
    """The whole recording, or for a long one 64 blocks spread evenly over it that
    hold ``_CHECK_MAX_SAMPLES`` in all (an hour at 256 Hz: every fourth stretch of 16 s):
    a units check needs the quiet samples of many stances, not of every one."""
    if n <= _CHECK_MAX_SAMPLES:
        return [slice(0, n)]
    size = max(_CHECK_MAX_SAMPLES // _CHECK_BLOCKS, 4 * window)
    starts = np.linspace(0, n - size, _CHECK_BLOCKS).astype(np.int64)
    return [slice(int(s), int(s) + size) for s in starts]


def gravity_check(acc_m_s2: np.ndarray, fs_hz: float | None = None) -> GravityCheck:
    """Check accelerometer units by the gravity magnitude at rest.

    The median ``|acc|`` over a whole walk is not gravity (the ``gaitmap-ms`` recording,
    walking throughout, has 19 m/s^2), but in stance the foot or shank is nearly still, so
    the quietest samples measure ``|g|``: 10.0 and 10.3 m/s^2 on that recording's feet.

    Parameters
    ----------
    acc_m_s2:
        ``(n, 3)`` acceleration as read, in m/s^2 if the units assumed are right.
    fs_hz:
        Sampling rate, for a window of 0.25 s; 25 samples when unknown.
    """
    acc = np.asarray(acc_m_s2, dtype=np.float64)
    window = 25 if not fs_hz else int(round(0.25 * fs_hz))
    window = max(window, 3)
    if acc.shape[0] < max(2 * window, 10):
        return GravityCheck(float("nan"), window, "inconclusive")
    sd, m = [], []
    for block in _check_blocks(acc.shape[0], window):
        a = acc[block]
        mb = np.sqrt(np.einsum("ij,ij->i", a, a))
        mu = uniform_filter1d(mb, window, mode="nearest")
        var = uniform_filter1d(mb * mb, window, mode="nearest") - mu * mu
        sd.append(np.sqrt(np.maximum(var, 0.0)))
        m.append(mb)
    sd, m = np.concatenate(sd), np.concatenate(m)
    quiet = sd <= np.quantile(sd, 0.1)
    norm = float(np.median(m[quiet]))
    g = STANDARD_GRAVITY_M_S2
    if abs(norm / g - 1.0) <= 0.10:
        verdict = "ok"
    elif abs(norm - 1.0) <= 0.10:
        verdict = "as_if_g"
    elif abs(norm / (g * g) - 1.0) <= 0.10:
        verdict = "as_if_m_s2"
    else:
        verdict = "inconclusive"
    return GravityCheck(norm, window, verdict)


@dataclass
class RawImu:
    """A parsed IMU table in its file's units, before repair.

    Attributes
    ----------
    acc, gyr:
        ``(n, 3)`` in the file's units.
    acc_unit, gyr_unit:
        Units the file states (``None`` where it does not); ``unit_source`` says how.
    lines:
        ``(n,)`` 1-based file line of each row.
    time_s:
        ``(n,)`` time stamps or None; ``time_name`` is its column.
    counter:
        ``(n,)`` counter or None; ``counter_name`` its column; ``counter_kind`` is
        ``"sample"`` (one per sample) or ``"packet"`` (x-IMU: shared by packet types).
    extra:
        ``(n, k)`` further values compared when deciding that a row is an exact repeat.
    packet_gaps:
        For ``counter_kind == "packet"``: a function of the (deduplicated) counter that
        returns ``(positions, n_missing, notes)``.
    fs_stated_hz, fs_stated_name:
        The rate the file itself states (Xsens ``// Update Rate:``), and where: it is the
        nominal rate when none is given, and a different one given is refused.
    gyr_unit_measured:
        The angular-rate unit that the file's own orientation quaternions imply (or
        None): a stated or assumed unit that disagrees is refused unless ``gyr_unit`` is
        given.
    """

    path: Path
    fmt: str
    acc: np.ndarray
    gyr: np.ndarray
    acc_unit: str | None
    gyr_unit: str | None
    unit_source: str
    lines: np.ndarray
    time_s: np.ndarray | None = None
    time_name: str = "time_s"
    counter: np.ndarray | None = None
    counter_name: str = "sample"
    counter_kind: str | None = None
    extra: np.ndarray | None = None
    packet_gaps: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, list[str]]] | None = None
    notes: list[str] = field(default_factory=list)
    require_gravity_check: bool = False
    fs_stated_hz: float | None = None
    fs_stated_name: str = ""
    gyr_unit_measured: str | None = None


def _settle_units(
    raw: RawImu, acc_unit: str | None, gyr_unit: str | None, fs_hz: float | None
) -> tuple[str, str, list[str]]:
    notes: list[str] = []
    acc_unit = check_unit_option("acc_unit", acc_unit)
    gyr_unit = check_unit_option("gyr_unit", gyr_unit)
    for kind, option, stated in (("acc", acc_unit, raw.acc_unit), ("gyr", gyr_unit, raw.gyr_unit)):
        if option is not None and stated is not None and option != stated:
            notes.append(
                f"{kind}_unit={option!r} given: it overrides the {raw.unit_source} ({stated})"
            )
    acc_u = acc_unit or raw.acc_unit
    gyr_u = gyr_unit or raw.gyr_unit
    if gyr_u is None:
        raise InputError(
            f"'{raw.path}': the {raw.fmt} file does not state its angular-rate unit;"
            " pass gyr_unit='deg_s' or 'rad_s' (--gyr-unit)"
        )
    measured = raw.gyr_unit_measured
    if gyr_unit is None and measured is not None and measured != gyr_u:
        raise InputError(
            f"'{raw.path}': the angular rates of this {raw.fmt} file, read as {gyr_u} ({raw.unit_source}),"
            f" disagree with its own orientation quaternions, which turn as if they were in {measured};"
            f" pass gyr_unit={measured!r} (--gyr-unit {measured}) if they are"
        )
    check = None
    if acc_u is None or (raw.require_gravity_check and acc_unit is None):
        candidate = acc_u or "m_s2"
        check = gravity_check(raw.acc * ACC_TO_SI[candidate], fs_hz)
        if check.verdict != "ok":
            found = (
                f"|acc| at rest is {check.rest_norm_m_s2:.3f}"
                if np.isfinite(check.rest_norm_m_s2)
                else "the recording is too short to check"
            )
            hint = " (it looks like g)" if check.verdict == "as_if_g" else ""
            raise InputError(
                f"'{raw.path}': cannot be sure of the accelerometer unit of this {raw.fmt} file:"
                f" read as {candidate}, {found}{hint} where gravity should read 9.81;"
                " pass acc_unit='g' or 'm_s2' (--acc-unit g|m_s2)"
            )
        acc_u = candidate
    return acc_u, gyr_u, notes


def _to_si(values: np.ndarray, factor: float) -> np.ndarray:
    """``values * factor`` as a new contiguous array (one pass; none when already so)."""
    if factor == 1.0:
        return np.ascontiguousarray(values, dtype=np.float64)
    return np.multiply(values, factor, dtype=np.float64)


def finish(
    raw: RawImu,
    *,
    side: str,
    fs_nominal_hz: float | None,
    subject: str | None,
    trial: str,
    device: str,
    acc_unit: str | None,
    gyr_unit: str | None,
    mount: str = DEFAULT_MOUNT,
) -> LegRecording:
    """Settle units, repair, convert to SI and build the recording."""
    src = raw.path
    notes = list(raw.notes)
    n_rows = raw.acc.shape[0]
    if raw.fs_stated_hz is not None:
        stated = raw.fs_stated_hz
        if fs_nominal_hz is None:
            fs_nominal_hz = stated
            notes.append(f"nominal rate {stated:g} Hz from the file's {raw.fs_stated_name}")
        elif abs(fs_nominal_hz - stated) > 1e-6 * max(fs_nominal_hz, stated):
            raise InputError(
                f"'{src}': the file's {raw.fs_stated_name} says {stated:g} Hz but the nominal rate"
                f" given (fs_nominal_hz, the manifest's fs_nominal_hz) is {fs_nominal_hz:g} Hz;"
                " correct it or leave it out (an effective rate belongs in --fs or a calibration)"
            )
    # 1. exact repeats, keyed on the time stamp, else on the counter.
    if raw.time_s is not None:
        key, key_name = raw.time_s, f"time stamp ('{raw.time_name}')"
    elif raw.counter is not None:
        key, key_name = raw.counter, f"counter ('{raw.counter_name}')"
    else:
        key, key_name = None, ""
    keep = np.ones(n_rows, dtype=bool)
    if key is not None:
        parts = [raw.acc, raw.gyr]
        if raw.time_s is not None and raw.counter is not None:
            parts.append(raw.counter[:, None])
        if raw.extra is not None:
            parts.append(raw.extra)
        keep = repair.drop_exact_duplicates(
            key, np.hstack(parts), source=src, lines=raw.lines, key_name=key_name
        )
    n_dup = int((~keep).sum())
    if n_dup:
        notes.append(
            f"{n_dup} exact duplicate rows dropped (same {key_name} and values as the row before)"
        )
    if n_dup:
        lines = raw.lines[keep]
        rows = np.flatnonzero(keep).astype(np.int64)
        acc, gyr = raw.acc[keep], raw.gyr[keep]
        time_s = None if raw.time_s is None else raw.time_s[keep]
        counter = None if raw.counter is None else raw.counter[keep]
    else:  # nothing dropped: no copies of a long recording
        lines, rows = raw.lines, np.arange(n_rows, dtype=np.int64)
        acc, gyr, time_s, counter = raw.acc, raw.gyr, raw.time_s, raw.counter
    # 2. order.
    if time_s is not None:
        repair.check_increasing(
            time_s, source=src, lines=lines, key_name=f"time stamp ('{raw.time_name}')"
        )
    if counter is not None:
        repair.check_increasing(
            counter, source=src, lines=lines, key_name=f"counter ('{raw.counter_name}')"
        )
    # 3. gaps.
    if raw.counter_kind == "sample" and counter is not None:
        pos, miss = repair.find_gaps(counter, unit_step=1.0)
        gap_basis = f"steps of the sample counter '{raw.counter_name}'"
    elif raw.counter_kind == "packet" and counter is not None and raw.packet_gaps is not None:
        pos, miss, pnotes = raw.packet_gaps(counter)
        notes.extend(pnotes)
        gap_basis = f"the packet counter '{raw.counter_name}'"
    elif time_s is not None:
        pos, miss = repair.find_gaps(time_s)
        gap_basis = (
            "time stamps (a lasting shift by whole periods of the median step of"
            f" {np.median(np.diff(time_s)) * 1e3:.4g} ms; a late stamp that the next makes up"
            " for is jitter)"
            if time_s.size > 1
            else ""
        )
    else:
        pos, miss = np.zeros(0, np.int64), np.zeros(0, np.int64)
        gap_basis = ""
        notes.append("no time stamps and no sample counter: gaps cannot be detected")
    # 4. units and SI.
    fs_for_check = fs_nominal_hz
    if fs_for_check is None and time_s is not None and time_s.size > 1:
        fs_for_check = 1.0 / float(np.median(np.diff(time_s)))
    acc_u, gyr_u, unit_notes = _settle_units(raw, acc_unit, gyr_unit, fs_for_check)
    notes.extend(unit_notes)
    acc_si = _to_si(acc, ACC_TO_SI[acc_u])
    gyr_si = _to_si(gyr, GYR_TO_SI[gyr_u])
    # 5. fill.
    gaps: tuple[tuple[int, int], ...] = ()
    row_index = rows
    if pos.size:
        filled = repair.fill_gaps(np.hstack([acc_si, gyr_si]), pos, miss, time_s=time_s)
        acc_si, gyr_si = filled.values[:, :3], filled.values[:, 3:]
        time_s = filled.time_s
        row_index = np.where(filled.origin >= 0, rows[np.maximum(filled.origin, 0)], -1)
        gaps = tuple((int(rows[p]), int(m)) for p, m in zip(pos, miss, strict=True))
        notes.append(
            f"{len(gaps)} gaps found from {gap_basis}: {int(miss.sum())} samples filled by linear"
            f" interpolation (longest gap {int(miss.max())} samples)"
        )
    check = gravity_check(acc_si, fs_for_check)
    notes.append(check.describe())
    if check.verdict in ("as_if_g", "as_if_m_s2"):
        other = "g" if check.verdict == "as_if_g" else "m_s2"
        notes.append(
            f"the {raw.unit_source} says acc in {acc_u}; if that is wrong, pass acc_unit={other!r} (--acc-unit {other})"
        )
    report = ReadReport(
        n_rows=n_rows,
        n_duplicates_removed=n_dup,
        gaps=gaps,
        units={"acc": acc_u, "gyr": gyr_u, "source": raw.unit_source},
        notes=tuple(notes),
    )
    return LegRecording(
        acc_m_s2=acc_si,
        gyr_rad_s=gyr_si,
        fs_nominal_hz=fs_nominal_hz,
        side=side,
        time_s=time_s,
        row_index=row_index,
        subject=Path(src).stem if subject is None else subject,
        trial=trial,
        device=device,
        source=str(src),
        report=report,
        mount=mount,
    )
