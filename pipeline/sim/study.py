"""Whole simulated studies: presets, seeds, and the study-level truth."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.errors import InputError
from pipeline.types import Study, Trial

from .params import FLOORS, MOUNTS, DeviceParams, SubjectParams, TrialConfig
from .presets import PRESETS, cohort_devices, cohort_subject, paper_devices, paper_subjects
from .trial import SimTrial, TrialTruth, simulate_trial

__all__ = ["SimStudy", "StudyTruth", "simulate_study", "STREAM_DEFECTS"]

#: Per-sample probabilities of a lost and of a duplicated row with ``stream_defects``;
#: assumed, of the order seen in the real NGIMU file (a few duplicated rows and gaps in
#: some 10^4 rows).
STREAM_DEFECTS = {"drop_probability": 2e-4, "duplicate_probability": 5e-4}
#: The lab in every preset (with noise on): the manifest's mocap offset is off by a draw
#: of this SD (s; assumed: a lab synchronises to about a frame; the real PyShoe Vicon
#: track lags its IMU by 5-15 ms), and single markers drop out this often per second
#: (assumed), each for 20-250 ms.
MOCAP_SYNC_SD_S = 0.005
MARKER_GAP_RATE_HZ = 0.1
#: Host time stamps with ``timestamps``: latency (s) and uniform jitter width (s), assumed
#: (a wireless link delivering to a laptop).
HOST_TIMESTAMPS = {"timestamp_latency_s": 0.004, "timestamp_jitter_s": 0.002}


@dataclass(frozen=True)
class StudyTruth:
    """Everything the simulator knows about a study.

    Attributes
    ----------
    preset, seed:
        How it was made; the same preset, seed and options give identical arrays.
    options:
        The options of :func:`simulate_study`.
    subjects:
        ``{subject: SubjectParams}``.
    devices:
        ``{device_id: DeviceParams}`` as configured (what each trial applied, after the
        error and noise switches, is in its legs' ``device``).
    trials:
        One :class:`TrialTruth` per trial, in study order.
    """

    preset: str
    seed: int
    options: Mapping[str, object]
    subjects: Mapping[str, SubjectParams]
    devices: Mapping[str, DeviceParams]
    trials: tuple[TrialTruth, ...]

    def trial(self, subject: str, trial: str) -> TrialTruth:
        for t in self.trials:
            if t.subject == subject and t.trial == trial:
                return t
        raise KeyError((subject, trial))

    def strides_in_capture(self, subject: str | None = None, side: str | None = None) -> int:
        """Strides whose four plate markers are seen throughout, summed over trials."""
        n = 0
        for t in self.trials:
            if subject is not None and t.subject != subject:
                continue
            for s, leg in t.legs.items():
                if side is None or s == side:
                    n += int(np.count_nonzero(leg.stride_in_capture))
        return n


@dataclass(frozen=True)
class SimStudy:
    """A simulated study: the in-memory ``study`` (as its files read back), the truth,
    and the simulated trials (with the raw rows the IMU files hold)."""

    study: Study
    truth: StudyTruth
    trials: tuple[SimTrial, ...] = field(repr=False)


def _trial_configs(rng: np.random.Generator, n_trials: int, base: TrialConfig) -> list[TrialConfig]:
    out = []
    for i in range(n_trials):
        out.append(
            replace(
                base,
                trial=f"T{i + 1:02d}",
                leading_side="right" if i % 2 == 0 else "left",
                stand_start_s=float(rng.uniform(1.5, 3.0)),
                stand_end_s=float(rng.uniform(1.5, 3.0)),
                mocap_offset_s=float(rng.uniform(0.3, 1.2)),
            )
        )
    return out


def _subject_trials(job) -> list[SimTrial]:
    """All trials of one subject (its own random stream: independent of the others)."""
    subject, pair, trial_seq, n_trials, base = job
    r_cfg, *r_trials = (np.random.default_rng(s) for s in trial_seq.spawn(n_trials + 1))
    return [
        simulate_trial(subject, pair, cfg, r)
        for cfg, r in zip(_trial_configs(r_cfg, n_trials, base), r_trials, strict=True)
    ]


def _subject_trials_packed(job) -> list:
    """:func:`_subject_trials` in a picklable form (a Trial's mapping proxy is not)."""
    out = []
    for st in _subject_trials(job):
        fields = {f.name: getattr(st.trial, f.name) for f in dataclasses.fields(st.trial)}
        fields["mocap_links"] = dict(fields["mocap_links"])
        out.append((fields, st.truth, dict(st.raw)))
    return out


def _unpack(packed) -> SimTrial:
    fields, truth, raw = packed
    return SimTrial(trial=Trial(**fields), truth=truth, raw=raw)


def _workers(workers: int | None, n_jobs: int) -> int:
    if workers is not None:
        return max(1, min(int(workers), n_jobs))
    import os

    # processes pay off only for large cohorts (start-up costs about a second)
    return max(1, min(os.cpu_count() or 1, n_jobs)) if n_jobs >= 16 else 1


#: Physical ranges of the options (inclusive): a shank sensor between the ankle and the
#: knee; the cadences of walking (slow hemiparetic gait to brisk walking, Oberg et al.
#: 1993, Patterson et al. 2008, widened); a heel strike from none to four times the
#: preset's.
SENSOR_HEIGHT_RANGE_M = (0.08, 0.42)
CADENCE_RANGE_STEPS_MIN = (40.0, 160.0)
HEEL_STRIKE_SCALE_RANGE = (0.0, 4.0)


def _option_in_range(name: str, value: float, bounds: tuple[float, float], unit: str) -> None:
    lo, hi = bounds
    v = float(value)
    if not (np.isfinite(v) and lo <= v <= hi):
        raise InputError(
            f"{name} = {v:g}{' ' + unit if unit else ''} is outside its physical range"
            f" {lo:g} to {hi:g}{' ' + unit if unit else ''}"
        )


def simulate_study(
    preset: str = "paper",
    *,
    seed: int,
    n_subjects: int | None = None,
    mount: str = "shank",
    device_errors: bool = True,
    noise: bool = True,
    n_trials: int = 6,
    walk_length_m: float = 8.0,
    floor: str = "hard",
    heel_strike_scale: float = 1.0,
    capture_length_m: float = 5.0,
    timestamps: bool = False,
    stream_defects: bool = False,
    workers: int | None = None,
    sensor_height_m: float | None = None,
    cadence_steps_min: float | None = None,
) -> SimStudy:
    """Simulate a whole study.

    Parameters
    ----------
    preset:
        ``"paper"`` (the seed's two subjects and one bracelet pair) or ``"cohort"``
        (``n_subjects`` drawn wearers, each with their own pair); see
        :mod:`pipeline.sim.presets`.
    seed:
        Seeds everything. Each subject draws from its own stream
        (``SeedSequence(seed).spawn``), so subject ``k`` of a cohort is the same whatever
        the cohort's size.
    n_subjects:
        Cohort size (default 10); must be ``None`` for ``paper``.
    mount, floor:
        ``"shank"``/``"foot"`` and ``"hard"``/``"soft"`` for every trial.
    device_errors, noise:
        Switch the device errors and the sensor and marker noise (see
        :meth:`DeviceParams.applied`).
    n_trials, walk_length_m:
        Trials per subject and the straight walk's length.
    heel_strike_scale:
        Multiplies every heel-contact speed (light or heavy heel strikes).
    capture_length_m:
        Length of the mocap capture volume, centred on the walkway.
    timestamps:
        Write host time stamps (latency and jitter of :data:`HOST_TIMESTAMPS`).
    stream_defects:
        Lose and duplicate rare samples (:data:`STREAM_DEFECTS`).
    sensor_height_m:
        Every wearer's shank sensor this high above the ankle (default: the preset's);
        :data:`SENSOR_HEIGHT_RANGE_M`.
    cadence_steps_min:
        Every wearer walks at this cadence (their stride time ``120 / cadence``; default:
        the preset's); :data:`CADENCE_RANGE_STEPS_MIN`.
    workers:
        Processes simulating subjects in parallel (default: the CPU count for cohorts of
        16 subjects or more, else 1). The result does not depend on it: every subject
        draws from its own stream.

    Returns
    -------
    SimStudy
    """
    if preset not in PRESETS:
        raise InputError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    if mount not in MOUNTS:
        raise InputError(f"mount must be one of {', '.join(MOUNTS)}, got {mount!r}")
    if floor not in FLOORS:
        raise InputError(f"floor must be one of {', '.join(FLOORS)}, got {floor!r}")
    if preset == "paper" and n_subjects is not None:
        raise InputError(
            "the paper preset has its two subjects; --subjects applies to the cohort preset only"
        )
    if n_trials < 1:
        raise InputError(f"need at least one trial per subject, got {n_trials}")
    if preset == "cohort":
        n_subjects = 10 if n_subjects is None else int(n_subjects)
        if n_subjects < 1:
            raise InputError(f"need at least one subject, got {n_subjects}")
    if not (2.0 <= walk_length_m <= 100.0):
        raise InputError(f"walk length must be between 2 and 100 m, got {walk_length_m}")
    if capture_length_m <= 0:
        raise InputError(f"capture length must be positive, got {capture_length_m}")
    _option_in_range("heel_strike_scale", heel_strike_scale, HEEL_STRIKE_SCALE_RANGE, "")
    if sensor_height_m is not None:
        _option_in_range("sensor_height_m", sensor_height_m, SENSOR_HEIGHT_RANGE_M, "m")
    if cadence_steps_min is not None:
        _option_in_range(
            "cadence_steps_min", cadence_steps_min, CADENCE_RANGE_STEPS_MIN, "steps/min"
        )
    base = TrialConfig(
        mocap_sync_sd_s=MOCAP_SYNC_SD_S,
        marker_gap_rate_hz=MARKER_GAP_RATE_HZ,
        walk_length_m=walk_length_m,
        mount=mount,
        floor=floor,
        heel_strike_scale=heel_strike_scale,
        capture_length_m=capture_length_m,
        noise=noise,
        device_errors=device_errors,
    )
    extra: dict = {}
    if timestamps:
        extra.update(host_timestamps=True, **HOST_TIMESTAMPS)
    if stream_defects:
        extra.update(STREAM_DEFECTS)

    # per subject: one stream each for its gait parameters, its devices and its trials
    root = np.random.SeedSequence(int(seed))
    n = 2 if preset == "paper" else n_subjects
    streams = [ss.spawn(3) for ss in root.spawn(n)]
    if preset == "paper":
        subjects = list(paper_subjects())
        pairs = [paper_devices()] * 2
    else:
        subjects = [cohort_subject(i, np.random.default_rng(st[0])) for i, st in enumerate(streams)]
        pairs = [cohort_devices(i, np.random.default_rng(st[1])) for i, st in enumerate(streams)]
    if sensor_height_m is not None:
        subjects = [
            replace(s, geometry=replace(s.geometry, shank_sensor_height_m=float(sensor_height_m)))
            for s in subjects
        ]
    if cadence_steps_min is not None:
        t_new = 120.0 / float(cadence_steps_min)
        subjects = [
            replace(
                s,
                stride_time_s=t_new,
                stride_time_sd_s=s.stride_time_sd_s * t_new / s.stride_time_s,
            )
            for s in subjects
        ]
    sims: list[SimTrial] = []
    devices: dict[str, DeviceParams] = {}
    jobs = []
    for subject, pair, st in zip(subjects, pairs, streams, strict=True):
        pair = {side: replace(dev, **extra) if extra else dev for side, dev in pair.items()}
        for dev in pair.values():
            devices[dev.device_id] = dev
        jobs.append((subject, pair, st[2], n_trials, base))
    n_workers = _workers(workers, len(jobs))
    if n_workers > 1:
        import concurrent.futures as cf
        import multiprocessing as mp

        with cf.ProcessPoolExecutor(n_workers, mp_context=mp.get_context("spawn")) as pool:
            for res in pool.map(
                _subject_trials_packed, jobs, chunksize=max(1, len(jobs) // (4 * n_workers))
            ):
                sims.extend(_unpack(x) for x in res)
    else:
        for job in jobs:
            sims.extend(_subject_trials(job))
    options = dict(
        n_subjects=len(subjects),
        mount=mount,
        device_errors=device_errors,
        noise=noise,
        n_trials=n_trials,
        walk_length_m=walk_length_m,
        floor=floor,
        heel_strike_scale=heel_strike_scale,
        capture_length_m=capture_length_m,
        timestamps=timestamps,
        stream_defects=stream_defects,
        sensor_height_m=sensor_height_m,
        cadence_steps_min=cadence_steps_min,
    )
    truth = StudyTruth(
        preset=preset,
        seed=int(seed),
        options=options,
        subjects={s.subject: s for s in subjects},
        devices=devices,
        trials=tuple(s.truth for s in sims),
    )
    return SimStudy(
        study=Study(trials=tuple(s.trial for s in sims)), truth=truth, trials=tuple(sims)
    )
