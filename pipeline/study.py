"""Running the pipeline over trials and studies, and the output tables.

Sampling rate used for a leg, first that applies (DESIGN.md): the calibration file's
``fs_effective_hz`` for the leg's device; an explicit ``--fs``; the rate estimated from
the recording's own time stamps; the nominal rate. Every output says which was used.

Settings used for a leg: its mount's defaults (:mod:`pipeline.mounts`) with the options
given explicitly, or one :class:`~pipeline.params.LegParams` for every leg; then the
calibration file's values and settings. The tables say the mount and stance update.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .calibration import Calibration, read_calibration
from .errors import CalibrationError, InputError
from .mounts import MountSettings, leg_settings
from .params import LegParams
from .process import LegResult, process_leg
from .strides import Plausibility, check_plausibility, in_means
from .types import LegRecording, Study, Trial

__all__ = [
    "LegRun",
    "TrialRun",
    "resolve_rate",
    "process_trial",
    "process_study",
    "gap_samples",
    "gaps_over",
    "strides_table",
    "trials_table",
    "read_strides",
    "STRIDE_COLUMNS",
    "TRIAL_COLUMNS",
]

STRIDE_COLUMNS = [
    "subject",
    "trial",
    "side",
    "mount",
    "stride",
    "i_start",
    "i_end",
    "t_start_s",
    "t_end_s",
    "i_length_start",
    "i_length_end",
    "length_m",
    "length_horizontal_m",
    "climb_m",
    "duration_s",
    "zero_velocity_s",
    "moving_s",
    "speed_m_s",
    "stride_flags",
]
TRIAL_COLUMNS = [
    "subject",
    "trial",
    "side",
    "mount",
    "device",
    "n_strides",
    "n_flagged",
    "n_in_means",
    "final_displacement_m",
    "start_to_end_horizontal_m",
    "climb_m",
    "mean_stride_length_m",
    "stride_length_cv",
    "stride_time_cv",
    "walking_speed_m_s",
    "fs_used_hz",
    "fs_source",
    "stationary_threshold_m_s2",
    "zupt",
    "scale",
    "cadence_steps_min",
    "left_right_ratio",
    "symmetry_index_pct",
    "implausible",
    "likely_cause",
]


@dataclass(frozen=True)
class LegRun:
    """The pipeline's result for one leg of one trial, with what it ran on."""

    recording: LegRecording
    params: LegParams
    fs_hz: float
    fs_source: str
    result: LegResult
    notes: tuple[str, ...] = ()
    plausibility: Plausibility = Plausibility((), ())
    """What no walking person produces in this leg's trial, and the likely causes."""


@dataclass(frozen=True)
class TrialRun:
    trial: Trial
    legs: dict[str, LegRun]


def resolve_rate(
    rec: LegRecording, params: LegParams, fs_option: float | None = None
) -> tuple[float, str]:
    """The rate to use for ``rec`` and where it came from."""
    if params.fs_effective_hz is not None:
        return float(params.fs_effective_hz), "calibration"
    if fs_option is not None:
        if not (np.isfinite(fs_option) and fs_option > 0):
            raise InputError(f"--fs must be a positive rate in Hz, got {fs_option!r}")
        return float(fs_option), "option"
    if rec.time_s is not None and rec.n_samples > 10:
        from .io.timing import estimate_rate

        return float(estimate_rate(rec.time_s).fs_hz), "timestamps"
    if rec.fs_nominal_hz is not None:
        return float(rec.fs_nominal_hz), "nominal"
    raise InputError(
        f"'{rec.source or rec.subject}': no sampling rate: the file has no time stamps and no"
        " nominal rate; pass --fs HZ or set fs_nominal_hz in the manifest"
    )


#: A calibration's rate further than this (fraction) from the recording's nominal rate is
#: refused unless allowed: a board's clock is off by up to 0.5 %, so such a rate belongs
#: to another device or another nominal rate (a rate 17 % off gave no strides at all).
RATE_TOLERANCE = 0.03


def check_calibrated_rate(rec: LegRecording, fs_hz: float, calibration: Calibration) -> None:
    """Refuse a calibration's rate more than :data:`RATE_TOLERANCE` from ``rec``'s
    nominal rate (or, without one, its time stamps' rate)."""
    ref, what = rec.fs_nominal_hz, "nominal rate"
    if ref is None and rec.time_s is not None and rec.n_samples > 10:
        from .io.timing import estimate_rate

        ref, what = float(estimate_rate(rec.time_s).fs_hz), "rate of its time stamps"
    if ref is None or abs(fs_hz / ref - 1.0) <= RATE_TOLERANCE:
        return
    raise CalibrationError(
        f"'{calibration.source or 'calibration'}': device {rec.device!r}'s fs_effective_hz"
        f" {fs_hz:.4g} Hz is {100 * (fs_hz / ref - 1):+.1f} % off the {what} ({ref:g} Hz) of"
        f" '{rec.source or rec.subject}', where a board's clock is off by 0.5 % at most: the"
        " file is for another device or nominal rate; recalibrate, or pass --allow-far-rate"
        " to apply it anyway"
    )


def process_trial(
    trial: Trial,
    *,
    calibration: Calibration | None = None,
    fs_option: float | None = None,
    base: LegParams | MountSettings = MountSettings(),
    allow_other_devices: bool = False,
    ic_feature: str = "jerkage",
    allow_far_rate: bool = False,
) -> TrialRun:
    """Run the pipeline on every leg of ``trial``.

    Parameters
    ----------
    trial:
        One trial (a leg or both), e.g. from :func:`pipeline.io.read_study`.
    calibration:
        A :class:`~pipeline.calibration.Calibration` or the path of a calibration file:
        its fitted values (rate, scale, thresholds, pivot radius) and the settings they
        were fitted with replace ``base``'s for the legs it knows. ``None``: no calibration.
    fs_option:
        A rate (Hz) for every leg, as ``--fs`` (see :func:`resolve_rate` for the order).
    base:
        The settings: per leg from its mount (:class:`~pipeline.mounts.MountSettings`,
        default: each mount's defaults), or one :class:`~pipeline.params.LegParams` for
        every leg.
    allow_other_devices:
        Apply the calibration's per-side values to a device it does not know (with a
        note) instead of refusing it.
    allow_far_rate:
        Apply a calibrated rate far from the nominal one (refused otherwise:
        :func:`check_calibrated_rate`).
    ic_feature:
        The signal initial contacts are found on: ``"jerkage"`` (the seed's).

    Returns
    -------
    TrialRun
        Per side, a :class:`LegRun`: the recording, the settings and rate used, the
        :class:`~pipeline.process.LegResult` (strides, positions, stance) and notes.

    Raises
    ------
    InputError
        A leg that cannot be processed (no rate, too short, ...), naming its file.
    CalibrationError
        A calibration without an entry for a leg's device (unless
        ``allow_other_devices``).
    """
    if calibration is not None and not isinstance(calibration, Calibration):
        calibration = read_calibration(calibration)
    legs = {}
    for rec in trial.legs:
        notes: list[str] = []
        params = leg_settings(base, rec.mount)
        if calibration is not None:
            params, notes = calibration.leg_params(
                subject=trial.subject,
                side=rec.side,
                device=rec.device,
                base=params,
                allow_other_devices=allow_other_devices,
            )
        fs, source = resolve_rate(rec, params, fs_option)
        if source == "calibration" and not allow_far_rate:
            check_calibrated_rate(rec, fs, calibration)
        inserted = gap_samples(rec, fs)
        try:
            result = process_leg(
                rec.acc_m_s2, rec.gyr_rad_s, fs, params, inserted=inserted, ic_feature=ic_feature
            )
        except InputError as exc:
            raise InputError(
                f"'{rec.source or trial.subject}' ({trial.subject}/{trial.trial} {rec.side}): {exc}"
            ) from None
        plaus = check_plausibility(
            result.strides,
            result.position_m,
            acc_m_s2=rec.acc_m_s2,
            gyr_rad_s=rec.gyr_rad_s,
            stance=result.stance,
            fs_hz=fs,
            loop=trial.loop,
            level=trial.walkway_length_m is not None,
        )
        notes += list(result.warnings)
        if not plaus.ok:
            notes.append(plaus.message())
        legs[rec.side] = LegRun(rec, params, fs, source, result, tuple(notes), plaus)
    return TrialRun(trial, legs)


#: Filled gaps up to this long are not flagged: a few samples of linear interpolation
#: (the NGIMU file has 165 gaps of 1 to 4 samples, 2.5 to 10 ms) cost well under a
#: millimetre of stride length; longer ones are flagged ``gap``.
GAP_FLAG_S = 0.025


def _long_gaps(inserted: np.ndarray, fs_hz: float) -> np.ndarray:
    from .stance import runs

    out = np.zeros_like(inserted)
    for s, e in runs(inserted):
        if (e - s) / fs_hz > GAP_FLAG_S:
            out[s:e] = True
    return out


def gap_samples(rec: LegRecording, fs_hz: float) -> np.ndarray | None:
    """``(n,)`` bool: the samples a reader filled in gaps longer than :data:`GAP_FLAG_S`
    (what :func:`process_trial` passes to :func:`pipeline.process.process_leg` as
    ``inserted``), or ``None`` where the recording has no row index."""
    return _long_gaps(rec.rows() < 0, fs_hz) if rec.row_index is not None else None


def gaps_over(rec: LegRecording, fs_hz: float, limit_s: float) -> list[tuple[int, int]]:
    """``[(start, end), ...]`` sample ranges of the filled gaps longer than ``limit_s``."""
    from .stance import runs

    if rec.row_index is None:
        return []
    return [(int(a), int(b)) for a, b in runs(rec.rows() < 0) if (b - a) / fs_hz > limit_s]


def process_study(study: Study | Iterable[Trial], **kwargs) -> Iterator[TrialRun]:
    """Process a study trial by trial.

    Parameters
    ----------
    study:
        A :class:`~pipeline.types.Study` (:func:`pipeline.io.read_study`) or trials.
    **kwargs:
        Those of :func:`process_trial` (``calibration``, ``base``, ``fs_option``, ...).

    Yields
    ------
    TrialRun
        One per trial, in the study's order (a generator, so a long study is not held in
        memory at once; ``list(...)`` it to keep the runs).
    """
    trials = study.trials if isinstance(study, Study) else study
    if kwargs.get("calibration") is not None and not isinstance(kwargs["calibration"], Calibration):
        kwargs["calibration"] = read_calibration(kwargs["calibration"])
    for t in trials:
        yield process_trial(t, **kwargs)


def strides_table(runs: Iterable[TrialRun]) -> pd.DataFrame:
    """The stride table (``gaitcal process --out``), one row per stride.

    Parameters
    ----------
    runs:
        From :func:`process_study` or :func:`process_trial`.

    Returns
    -------
    pandas.DataFrame
        The columns :data:`STRIDE_COLUMNS`, explained in ``docs/columns.md``;
        ``stride_flags`` is ``""`` for a stride the pipeline trusts.
    """
    frames = []
    for run in runs:
        for side, leg in run.legs.items():
            s = leg.result.strides
            rows = leg.recording.rows()
            frames.append(
                pd.DataFrame(
                    {
                        "subject": run.trial.subject,
                        "trial": run.trial.trial,
                        "side": side,
                        "mount": leg.recording.mount,
                        "stride": np.arange(s.n),
                        "i_start": rows[s.i_start],
                        "i_end": rows[s.i_end],
                        "t_start_s": s.i_start / leg.fs_hz,
                        "t_end_s": s.i_end / leg.fs_hz,
                        "i_length_start": rows[s.i_length_start],
                        "i_length_end": rows[s.i_length_end],
                        "length_m": s.length_m,
                        "length_horizontal_m": s.length_horizontal_m,
                        "climb_m": s.climb_m,
                        "duration_s": s.duration_s,
                        "zero_velocity_s": s.zero_velocity_s,
                        "moving_s": s.moving_s,
                        "speed_m_s": s.speed_m_s,
                        "stride_flags": list(s.flags),
                    }
                )
            )
    if not frames:
        return pd.DataFrame(columns=STRIDE_COLUMNS)
    return pd.concat(frames, ignore_index=True)[STRIDE_COLUMNS]


def _cv(x: np.ndarray) -> float:
    return float(np.std(x, ddof=1) / np.mean(x)) if x.size > 1 else float("nan")


def trials_table(
    runs: Iterable[TrialRun], include: frozenset[str] | set[str] = frozenset()
) -> pd.DataFrame:
    """The trial summary (``gaitcal process --summary``), one row per leg per trial.

    Trial-level values over both legs (cadence, left/right ratio, symmetry) repeat on both
    rows; the left/right values are empty unless both legs are recorded and synchronised,
    and cadence is then that of each leg's own strides. The columns are
    :data:`TRIAL_COLUMNS`, explained in ``docs/columns.md``.

    Parameters
    ----------
    runs:
        From :func:`process_study` or :func:`process_trial`.
    include:
        Flags whose strides also count in means (see below).

    Returns
    -------
    pandas.DataFrame
        One row per leg per trial.

    Notes
    -----
    Means, CVs, speed and cadence are over the strides that count in means
    (:func:`pipeline.strides.in_means`): without a flag, or with only flags of
    :data:`pipeline.strides.KEPT_IN_MEANS` or of ``include`` (``{"start", "end"}`` counts
    gait initiation and termination, left out by default). ``implausible`` lists what no
    walking person produces in the leg's trial, ``likely_cause`` why
    (:func:`pipeline.strides.check_plausibility`).
    """
    rows = []
    for run in runs:
        per_leg = {}
        for side, leg in run.legs.items():
            s = leg.result.strides
            ok = in_means(s.flags, include)
            p = leg.result.position_m
            per_leg[side] = {
                "subject": run.trial.subject,
                "trial": run.trial.trial,
                "side": side,
                "mount": leg.recording.mount,
                "device": leg.recording.device,
                "n_strides": int(s.n),
                "n_flagged": int(sum(f != "" for f in s.flags)),
                "n_in_means": int(ok.sum()),
                "final_displacement_m": float(np.linalg.norm(p[-1] - p[0])),
                "start_to_end_horizontal_m": float(np.linalg.norm((p[-1] - p[0])[:2])),
                "climb_m": float(p[-1, 2] - p[0, 2]),
                "mean_stride_length_m": float(np.mean(s.length_m[ok])) if ok.any() else np.nan,
                "stride_length_cv": _cv(s.length_m[ok]),
                "stride_time_cv": _cv(s.duration_s[ok]),
                "walking_speed_m_s": (
                    float(s.length_m[ok].sum() / s.duration_s[ok].sum()) if ok.any() else np.nan
                ),
                "fs_used_hz": leg.fs_hz,
                "fs_source": leg.fs_source,
                "stationary_threshold_m_s2": (
                    leg.params.stationary_threshold_m_s2
                    if leg.result.stationary_threshold_m_s2 is None
                    else leg.result.stationary_threshold_m_s2
                ),
                "zupt": leg.params.zupt,
                "scale": leg.params.scale,
                "implausible": "; ".join(leg.plausibility.findings),
                "likely_cause": "; ".join(leg.plausibility.causes),
                "_durations": s.duration_s[ok],
            }
        both = {
            "cadence_steps_min": np.nan,
            "left_right_ratio": np.nan,
            "symmetry_index_pct": np.nan,
        }
        if set(per_leg) == {"left", "right"} and run.trial.synchronised:
            d = np.concatenate([per_leg["left"]["_durations"], per_leg["right"]["_durations"]])
            if d.size:
                both["cadence_steps_min"] = float(120.0 / np.mean(d))
            left, right = (per_leg[k]["mean_stride_length_m"] for k in ("left", "right"))
            if np.isfinite(left) and np.isfinite(right):
                both["left_right_ratio"] = float(left / right)
                both["symmetry_index_pct"] = float(200.0 * (left - right) / (left + right))
        for row in per_leg.values():
            d = row.pop("_durations")
            row.update(both)
            if not np.isfinite(row["cadence_steps_min"]) and d.size:
                # one leg, or legs on separate clocks: this leg's own strides (each stride
                # is two steps, so its cadence is that of both legs in steady walking)
                row["cadence_steps_min"] = float(120.0 / np.mean(d))
            rows.append(row)
    if not rows:
        return pd.DataFrame(columns=TRIAL_COLUMNS)
    return pd.DataFrame(rows)[TRIAL_COLUMNS]


#: The name the stride flags column had before ``stride_flags`` (it shadowed
#: :attr:`pandas.DataFrame.flags`); :func:`read_strides` still reads it.
OLD_FLAGS_COLUMN = "flags"


def read_strides(path) -> pd.DataFrame:
    """Read a stride table written by ``gaitcal process --out`` or ``gaitcal evaluate``.

    Parameters
    ----------
    path:
        The CSV file.

    Returns
    -------
    pandas.DataFrame
        The table with ``stride_flags`` as text (``""`` where the stride has no flag); a
        file from before the column's rename (``flags``) is read under the new name.

    Raises
    ------
    InputError
        A file that is missing or is not a stride table.
    """
    from pathlib import Path

    p = Path(path)
    if not p.is_file():
        raise InputError(f"'{p}': no such file")
    try:
        df = pd.read_csv(p, dtype={"stride_flags": str, OLD_FLAGS_COLUMN: str})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(f"'{p}': not a stride table CSV ({exc})") from None
    if "stride_flags" not in df.columns and OLD_FLAGS_COLUMN in df.columns:
        df = df.rename(columns={OLD_FLAGS_COLUMN: "stride_flags"})
    missing = [c for c in ("subject", "trial", "side", "stride", "stride_flags") if c not in df]
    if missing:
        raise InputError(
            f"'{p}': not a stride table: no column {', '.join(missing)}; give the --out"
            " file of gaitcal process (or strides.csv of gaitcal evaluate)"
        )
    df["stride_flags"] = df["stride_flags"].fillna("")
    return df
