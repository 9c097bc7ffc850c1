"""Calibrating a study: from trials and objectives to a fitted calibration file.

What is fitted
--------------
Device values (effective rate, scale) belong to a device id; stance thresholds to a
wearer's leg (``subject``, ``side``), or one per subject with ``shared_threshold``.
Which of them the chosen objectives can determine:

============ =========== ===================== ===================================
objective    thresholds  effective rates       scales
============ =========== ===================== ===================================
mocap        yes         yes (durations)       yes
endpoint     no          no                    left/right ratio only
loop         yes         yes (turning angle)   no (a closure is scale-free)
distance     yes         no                    yes
timestamps   no          yes (prior)           no
============ =========== ===================== ===================================

With the mocap objective and the pivot-aware stance update (shank), the pivot radius (how
high the bracelets sit above the ankles) is fitted per wearer too, relative to one anchor
wearer among those who share devices: a radius that is off biases stride lengths by the
wearer's stance rotation (1 cm: +0.4 % for a simulated healthy gait, +0.8 % for a
hemiparetic one), which one scale per device cannot absorb for both. Where no device was
worn by two wearers it is not fitted (``fit_pivot_radius=False`` turns it off).

A value no chosen objective can determine stays at its start (nominal rate, or the rate
from the time stamps; scale 1; the seed's threshold) and is written with ``se: null``
and the reason. When scales are fitted but no objective fixes absolute scale (endpoint
without mocap or distance), one device, the *anchor* (``anchor``; by default the device
on the left leg), keeps scale 1 and the file says so.

The fit runs in rounds: the twin's structure (contacts, first rest) is fixed at the
current values, the parameters are fitted, the structure is rebuilt at the result by the
runtime, and so on until the contacts no longer change (at most ``max_rounds``). A fit
whose last solve did not converge (:func:`calib.fit.convergence`: a Gauss-Newton step
from its result would still take more than :data:`calib.fit.CONVERGED_GAIN` of the cost)
is an error, and no file is written. (On the rebuilt structure the values are not
exactly stationary: its first rest, which the twin holds fixed, moves by whole samples
with the threshold; measured on a simulated pair, a Gauss-Newton step there would take
0.2-0.7 % of the cost, and further rounds do not settle it.) The reported stride lengths are the twin's at the hard limit on the final
structure, which the runtime reproduces (checked, and recorded as ``parity_max_mm``).

Each round anneals the stance temperature over :data:`calib.fit.DEFAULT_TEMPERATURES`.
When that ends with a threshold at its bound (the spurious basin of tiny thresholds that a
soft start can fall into), the fit is run once more over
:data:`calib.fit.FALLBACK_TEMPERATURES`, which starts harder; its result is kept if no
value ends at a bound (a note says so), else the first error stands.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline._version import __version__
from pipeline.calibration import SETTING_KEYS, Calibration, FittedValue
from pipeline.errors import FitError, InputError
from pipeline.params import LegParams
from pipeline.process import process_leg
from pipeline.study import resolve_rate
from pipeline.types import LegRecording, Study, Trial

from ._jax import enable_x64, jnp
from .batch import Batch, LegKey, batch_outputs, build_batch, round_up
from .fit import (
    DEFAULT_TEMPERATURES,
    FALLBACK_TEMPERATURES,
    Edge,
    FitProblem,
    FitResult,
    Param,
    logit_bounded,
    solve,
    with_init,
)
from .objectives import OBJECTIVES, Targets, empty_targets

__all__ = [
    "CalibrationSpec",
    "LegInput",
    "Calibrated",
    "calibrate",
    "initial_problem",
    "to_calibration",
    "parse_objectives",
]

HARD_T = 1e-6


class _AtBound(FitError):
    """A fitted value within 1 % of its range's edge."""


def parse_objectives(items: list[str]) -> dict[str, float]:
    """``["mocap", "endpoint:0.5"]`` -> ``{"mocap": 1.0, "endpoint": 0.5}``."""
    out: dict[str, float] = {}
    for item in items:
        name, _, w = item.partition(":")
        if name not in OBJECTIVES:
            raise InputError(
                f"--objective {item!r}: unknown objective {name!r}; choose from "
                f"{', '.join(OBJECTIVES)} (NAME or NAME:WEIGHT)"
            )
        try:
            weight = float(w) if w else 1.0
        except ValueError:
            raise InputError(f"--objective {item!r}: weight {w!r} is not a number") from None
        if not (np.isfinite(weight) and weight > 0):
            raise InputError(f"--objective {item!r}: the weight must be positive")
        if name in out:
            raise InputError(f"--objective {name!r} given twice; give it once with its weight")
        out[name] = weight
    if not out:
        raise InputError("no objective: pass --objective mocap|endpoint|loop|distance|timestamps")
    return out


@dataclass(frozen=True)
class CalibrationSpec:
    objectives: dict[str, float]
    shared_threshold: bool = False
    anchor: str | None = None
    length: str = "horizontal"
    base: LegParams = field(default_factory=LegParams)
    max_rounds: int = 3
    temperatures: tuple[float, ...] | None = None
    fit_pivot_radius: bool = True


@dataclass(frozen=True)
class LegInput:
    trial: Trial
    recording: LegRecording
    fs_start_hz: float
    fs_source: str
    fs_timestamps_hz: float | None


@dataclass(frozen=True)
class Calibrated:
    result: FitResult
    legs: tuple[LegInput, ...]
    params: tuple[Param, ...]
    lengths_m: list[np.ndarray]
    """Per leg, the fitted stride lengths (twin, hard limit, final structure)."""
    lengths_before_m: list[np.ndarray]
    rounds: int
    parity_max_mm: float
    notes: tuple[str, ...]
    spec: CalibrationSpec

    @property
    def edges(self) -> tuple[Edge, ...]:
        """The cost 2 standard errors either side of each determined threshold, at the last
        solve's result (:func:`calib.fit.one_sided_edges`; empty where a round kept other
        values); a note names those at an edge."""
        return self.result.edges


def _legs(trials: tuple[Trial, ...]) -> list[LegInput]:
    out = []
    for trial in trials:
        for rec in trial.legs:
            if not rec.device:
                raise InputError(
                    f"{trial.subject}/{trial.trial} {rec.side}: the recording names no device;"
                    " add a device column to the manifest (device values belong to a device)"
                )
            fs, source = resolve_rate(rec, LegParams())
            fs_ts = None
            if rec.time_s is not None:
                fs_ts = fs if source == "timestamps" else None
            out.append(LegInput(trial, rec, fs, source, fs_ts))
    return out


def _make_params(legs: list[LegInput], spec: CalibrationSpec):
    obj = set(spec.objectives)
    fit_thr = bool(obj & {"mocap", "loop", "distance"})
    fit_fs = bool(obj & {"mocap", "loop", "timestamps"})
    fit_scale = bool(obj & {"mocap", "endpoint", "distance"})
    absolute_scale = bool(obj & {"mocap", "distance"})
    notes = []
    devices: dict[str, tuple[str, float]] = {}
    for leg in legs:
        d = leg.recording.device
        if d in devices and devices[d][0] != leg.recording.side:
            notes.append(f"device {d} was worn on both sides in this study")
        devices.setdefault(d, (leg.recording.side, leg.fs_start_hz))
    anchor = None
    if fit_scale and not absolute_scale:
        if spec.anchor is not None:
            anchor = spec.anchor
            if anchor in ("left", "right"):
                cands = [d for d, (s, _) in devices.items() if s == anchor]
                if not cands:
                    raise InputError(f"--anchor {anchor}: no device was worn on the {anchor} leg")
                anchor = cands[0]
            elif anchor not in devices:
                raise InputError(
                    f"--anchor {anchor!r}: not a device of this study ({', '.join(devices)})"
                )
        else:
            left = [d for d, (s, _) in devices.items() if s == "left"]
            anchor = left[0] if left else next(iter(devices))
        notes.append(
            f"absolute scale is not determined by {', '.join(sorted(obj))}: device "
            f"{anchor} is the anchor (scale 1); the others are relative to it"
        )
    params: list[Param] = []
    pidx: dict[tuple, int] = {}
    for d, (side, fs0) in devices.items():
        nominal = next(
            leg.recording.fs_nominal_hz or leg.fs_start_hz
            for leg in legs
            if leg.recording.device == d
        )
        pidx[("fs", d)] = len(params)
        params.append(
            Param(
                "fs",
                d,
                side,
                fs0,
                free=fit_fs,
                nominal=nominal,
                reason=None
                if fit_fs
                else f"not determined by {', '.join(sorted(obj))}: kept at the "
                "starting rate (time stamps, else nominal)",
            )
        )
        pidx[("scale", d)] = len(params)
        free = fit_scale and d != anchor
        reason = None
        if not fit_scale:
            reason = (
                f"not determined by {', '.join(sorted(obj))}: absolute scale needs the "
                "mocap or distance objective"
            )
        elif d == anchor:
            reason = (
                "anchored: reference device (the equal-endpoint constraint fixes only "
                "the left/right ratio)"
            )
        params.append(Param("scale", d, side, 1.0, free=free, reason=reason))
    for leg in legs:
        key = (leg.trial.subject, "both" if spec.shared_threshold else leg.recording.side)
        if ("thr",) + key not in pidx:
            pidx[("thr",) + key] = len(params)
            params.append(
                Param(
                    "threshold",
                    key[0],
                    key[1],
                    spec.base.stationary_threshold_m_s2,
                    free=fit_thr,
                    reason=None
                    if fit_thr
                    else f"not determined by {', '.join(sorted(obj))}: kept at the start",
                )
            )
    radius = _radius_params(legs, spec, obj, notes)
    for subject, param in radius.items():
        pidx[("radius", subject)] = len(params)
        params.append(param)
    index = np.array(
        [
            [
                pidx[
                    (
                        "thr",
                        leg.trial.subject,
                        "both" if spec.shared_threshold else leg.recording.side,
                    )
                ],
                pidx[("fs", leg.recording.device)],
                pidx[("scale", leg.recording.device)],
            ]
            + ([pidx[("radius", leg.trial.subject)]] if radius else [])
            for leg in legs
        ]
    )
    return params, index, notes


def _radius_params(legs: list[LegInput], spec: CalibrationSpec, obj: set, notes: list):
    """The pivot radius per wearer (where the bracelets sit on the shanks), or none.

    A wearer's radius and its devices' scales move stride lengths almost alike (the
    radius only the part walked in stance), so they are told apart only across wearers
    who share devices: in every group of wearers linked by shared devices, the first
    wearer keeps the settings' radius (the anchor; the devices' scales absorb the
    group's common geometry) and the others' radii are fitted relative to it. Fitted
    with the mocap objective and the pivot-aware update only.
    """
    if not (spec.fit_pivot_radius and spec.base.zupt == "pivot" and "mocap" in obj):
        return {}
    parent: dict[tuple, tuple] = {}

    def find(x):
        while parent.setdefault(x, x) != x:
            x = parent[x]
        return x

    for leg in legs:
        parent[find(("w", leg.trial.subject))] = find(("d", leg.recording.device))
    order = list(dict.fromkeys(leg.trial.subject for leg in legs))
    anchors: dict[tuple, str] = {}
    for subject in order:
        anchors.setdefault(find(("w", subject)), subject)
    if all(anchors[find(("w", s))] == s for s in order):
        notes.append(
            "pivot radius not fitted: no device was worn by two wearers, so a wearer's "
            f"radius cannot be told from its devices' scales (kept at "
            f"{spec.base.pivot_radius_m:g} m)"
        )
        return {}
    r0 = spec.base.pivot_radius_m
    out = {}
    for subject in order:
        anchor = anchors[find(("w", subject))]
        out[subject] = Param(
            "pivot_radius",
            subject,
            "both",
            r0,
            free=subject != anchor,
            reason=None
            if subject != anchor
            else (
                f"anchored: reference wearer (kept at {r0:g} m); the radii of the wearers "
                "sharing its devices are relative to it"
            ),
        )
    return out


def _leg_params(spec: CalibrationSpec, theta) -> LegParams:
    p = spec.base.replace(
        stationary_threshold_m_s2=float(theta[0]),
        fs_effective_hz=float(theta[1]),
        scale=float(theta[2]),
    )
    return p.replace(pivot_radius_m=float(theta[3])) if len(theta) > 3 else p


def _targets(
    legs, values, index, batch: Batch, spec: CalibrationSpec, rate_index, check_offset: bool = True
) -> Targets:
    L = batch.n_legs
    S = int(batch.data.stride_mask.shape[1])
    t = empty_targets(L, S, n_pairs=max(1, L), n_rates=max(1, len(rate_index)))
    t = t._replace(horizontal=np.asarray(spec.length == "horizontal"))
    obj = spec.objectives
    if "mocap" in obj:
        t = _mocap_targets(t, legs, values, index, spec, rate_index, check_offset)
    if "endpoint" in obj:
        pl, pr, pm = np.zeros(L, int), np.zeros(L, int), np.zeros(L, bool)
        k = 0
        by_trial: dict[tuple, dict[str, int]] = {}
        for i, leg in enumerate(legs):
            by_trial.setdefault((leg.trial.subject, leg.trial.trial), {})[leg.recording.side] = i
        for sides in by_trial.values():
            trial = legs[next(iter(sides.values()))].trial
            if set(sides) == {"left", "right"} and not trial.loop:
                pl[k], pr[k], pm[k] = sides["left"], sides["right"], True
                k += 1
        if k == 0:
            raise FitError(
                "the endpoint objective needs straight trials with both legs; this study has none"
            )
        t = t._replace(pair_left=pl, pair_right=pr, pair_mask=pm)
    if "loop" in obj:
        lm = np.array([leg.trial.loop for leg in legs])
        if not lm.any():
            raise FitError("the loop objective needs trials marked loop=true in the manifest")
        t = t._replace(loop_mask=lm)
    if "distance" in obj:
        dm = np.array([leg.trial.walkway_length_m is not None for leg in legs])
        if not dm.any():
            raise FitError("the distance objective needs walkway_length_m in the manifest")
        t = t._replace(
            distance_m=np.array([leg.trial.walkway_length_m or 0.0 for leg in legs]),
            distance_mask=dm,
        )
    if "timestamps" in obj:
        fs_ts = np.ones(len(rate_index))
        mask = np.zeros(len(rate_index), bool)
        for j, p in enumerate(rate_index):
            got = [
                leg.fs_timestamps_hz
                for leg, row in zip(legs, index, strict=True)
                if row[1] == p and leg.fs_timestamps_hz is not None
            ]
            if got:
                fs_ts[j], mask[j] = float(np.mean(got)), True
        if not mask.any():
            raise FitError("the timestamps objective needs recordings with time stamps")
        t = t._replace(fs_ts_hz=fs_ts, fs_ts_mask=mask)
    return t


#: Trusted IMU strides whose duration disagrees with the mocap's by 0.1 s or more, counted
#: by the last call of :func:`_mocap_targets` (a contact the runtime misplaced).
_SEGMENTATION_ERRORS = [0]


def _mocap_targets(
    t: Targets, legs, values, index, spec: CalibrationSpec, rate_index, check_offset: bool = True
) -> Targets:
    """Reference lengths and mocap-event durations per IMU stride, and each device's rate
    on the mocap clock (:mod:`pipeline.agreement`).

    ``check_offset``: cross-check the manifest's offsets against a global
    cross-correlation (done on the first build; the data do not change after it).
    """
    from pipeline.agreement.evaluate import match_trial
    from pipeline.study import LegRun, TrialRun

    clock: dict[int, list[float]] = {}
    _SEGMENTATION_ERRORS[0] = 0

    L, S = t.ref_mask.shape
    ref, rmask = np.zeros((L, S)), np.zeros((L, S), bool)
    dur, dmask = np.zeros((L, S)), np.zeros((L, S), bool)
    by_trial: dict[tuple, list[int]] = {}
    for i, leg in enumerate(legs):
        by_trial.setdefault((leg.trial.subject, leg.trial.trial), []).append(i)
    n_ref = 0
    for idxs in by_trial.values():
        trial = legs[idxs[0]].trial
        if trial.mocap is None:
            continue
        runs = {}
        for i in idxs:
            leg = legs[i]
            p = _leg_params(spec, values[index[i]])
            res = process_leg(leg.recording.acc_m_s2, leg.recording.gyr_rad_s, p.fs_effective_hz, p)
            runs[leg.recording.side] = (
                i,
                LegRun(leg.recording, p, p.fs_effective_hz, "calibration", res),
            )
        # clock="xcorr": the reference must not depend on the rate being fitted
        matches = match_trial(
            TrialRun(trial, {s: r for s, (_, r) in runs.items()}),
            clock="xcorr",
            check_offset=check_offset,
        )
        for side, m in matches.items():
            link = trial.mocap_links[side]
            # the match's own clock: the rate fitted by cross-correlation at the manifest's
            # offset (kept only when the correlation is clear, r >= 0.7)
            if link.offset_given and m.clock.fs_source == "xcorr" and m.sync is not None:
                clock.setdefault(int(index[runs[side][0]][1]), []).append(m.clock.fs_hz)
        for side, m in matches.items():
            i = runs[side][0]
            k = min(m.n, S)
            _, r = m.lengths(spec.length)
            ok = m.included[:k] & np.isfinite(r[:k])
            ref[i, :k] = np.where(ok, r[:k], 0.0)
            rmask[i, :k] = ok
            # a duration far from the mocap's is a segmentation error, not clock information
            have = m.trusted[:k] & np.isfinite(m.mocap_duration_s[:k])
            good = np.abs(m.imu_duration_s[:k] - m.mocap_duration_s[:k]) < 0.1
            dok = have & good
            _SEGMENTATION_ERRORS[0] += int((have & ~good).sum())
            dur[i, :k] = np.where(dok, m.mocap_duration_s[:k], 0.0)
            dmask[i, :k] = dok
            n_ref += int(ok.sum())
    if n_ref == 0:
        raise FitError(
            "the mocap objective found no stride captured in full by the mocap; "
            "check the mocap files, markers and offsets in the manifest"
        )
    fs_m = np.ones(len(rate_index))
    fs_sc = np.full(len(rate_index), 1.0)
    fs_ok = np.zeros(len(rate_index), bool)
    for j, p in enumerate(rate_index):
        got = np.asarray(clock.get(int(p), []))
        if got.size:
            fs_m[j] = got.mean()
            # standard error of the mean, at least 1e-5 (and 1e-4 from a single trial)
            sd = got.std(ddof=1) / got.mean() if got.size > 1 else 1e-4 * np.sqrt(got.size)
            fs_sc[j] = max(sd / np.sqrt(got.size), 1e-5)
            fs_ok[j] = True
    return t._replace(
        ref_length_m=ref,
        ref_mask=rmask,
        ref_duration_s=dur,
        duration_mask=dmask,
        fs_mocap_hz=fs_m,
        fs_mocap_scale=fs_sc,
        fs_mocap_mask=fs_ok,
    )


def _build(legs, values, index, spec, n_buffer, n_contacts) -> Batch:
    entries = [
        (
            LegKey(leg.trial.subject, leg.trial.trial, leg.recording.side, leg.recording.device),
            leg.recording,
            float(values[index[i]][1]),
            _leg_params(spec, values[index[i]]),
        )
        for i, leg in enumerate(legs)
    ]
    try:
        return build_batch(entries, n_buffer=n_buffer, n_contacts=n_contacts)
    except InputError as exc:
        raise FitError(f"the runtime fails at the fitted values: {exc}") from None


def _hard_lengths(batch: Batch, values, index, length: str):
    out = batch_outputs(batch.data, jnp.asarray(values), jnp.asarray(index), HARD_T, batch.settings)
    arr = np.asarray(out.length_horizontal_m if length == "horizontal" else out.length_m)
    mask = np.asarray(batch.data.stride_mask)
    return [arr[i][mask[i]] for i in range(batch.n_legs)]


@dataclass(frozen=True)
class _Setup:
    legs: list[LegInput]
    params: list[Param]
    index: np.ndarray
    notes: list[str]
    values: np.ndarray
    n_buffer: int
    n_contacts: int
    rate_index: np.ndarray
    batch: Batch
    problem: FitProblem


def initial_problem(
    trials: tuple[Trial, ...],
    spec: CalibrationSpec,
    *,
    n_buffer: int | None = None,
    n_contacts: int | None = None,
) -> _Setup:
    """The first fit problem of :func:`calibrate`: parameters at their starts, the twin's
    structure built by the runtime there, and the objectives' targets. ``n_buffer`` and
    ``n_contacts`` default to the study's own (longest leg, most contacts); larger ones
    pad with masks (the numbers do not change)."""
    enable_x64()
    legs = _legs(trials)
    if not legs:
        raise FitError("the study has no leg recordings to fit")
    params, index, notes = _make_params(legs, spec)
    values = np.array([p.init for p in params])
    n_max = max(leg.recording.n_samples for leg in legs)
    counts = [
        process_leg(
            leg.recording.acc_m_s2,
            leg.recording.gyr_rad_s,
            leg.fs_start_hz,
            _leg_params(spec, values[index[i]]),
        ).contacts.size
        for i, leg in enumerate(legs)
    ]
    if sum(max(c - 1, 0) for c in counts) < 2:
        raise FitError(
            "too few strides to fit: the runtime finds fewer than two strides in the whole study"
        )
    n_buffer = max(round_up(n_max, 512), n_buffer or 0)
    n_contacts = max(round_up(max(counts) + 4, 8), n_contacts or 0)
    rate_index = np.unique(index[:, 1])
    batch = _build(legs, values, index, spec, n_buffer, n_contacts)
    problem = FitProblem(
        tuple(params),
        index,
        batch,
        _targets(legs, values, index, batch, spec, rate_index),
        dict(spec.objectives),
        rate_index,
    )
    return _Setup(
        legs, params, index, notes, values, n_buffer, n_contacts, rate_index, batch, problem
    )


def calibrate(study: Study | tuple[Trial, ...], spec: CalibrationSpec) -> Calibrated:
    """Fit the study; see the module docstring."""
    enable_x64()
    trials = study.trials if isinstance(study, Study) else tuple(study)
    if spec.temperatures is not None:
        return _calibrate(trials, spec, spec.temperatures)
    try:
        return _calibrate(trials, spec, DEFAULT_TEMPERATURES)
    except _AtBound as first:
        try:
            cal = _calibrate(trials, spec, FALLBACK_TEMPERATURES)
        except FitError:
            raise first from None
        soft = ", ".join(f"{t:g}" for t in DEFAULT_TEMPERATURES)
        hard = ", ".join(f"{t:g}" for t in FALLBACK_TEMPERATURES)
        note = (
            f"annealed over {soft} m/s^2 the fit ended at a bound ({first}); refitted over"
            f" {hard} m/s^2, which ended within the bounds"
        )
        return replace(cal, notes=(*cal.notes, note))


def _calibrate(trials: tuple[Trial, ...], spec: CalibrationSpec, temps) -> Calibrated:
    su = initial_problem(trials, spec)
    legs, params, index, notes, values = su.legs, su.params, su.index, su.notes, su.values
    n_buffer, n_contacts, rate_index, batch, problem = (
        su.n_buffer,
        su.n_contacts,
        su.rate_index,
        su.batch,
        su.problem,
    )
    before = _hard_lengths(batch, values, index, spec.length)
    result = None
    rounds = 0
    contacts_prev = np.asarray(batch.data.contacts)
    cost_prev = _cost(problem, temps[-1])
    seg_prev = _SEGMENTATION_ERRORS[0]
    for rounds in range(1, spec.max_rounds + 1):
        fitted = solve(problem, temperatures=temps)
        # The structure (contacts, first rest) was fixed at the start values; rebuild it at
        # the fit and accept the step only if the cost on the rebuilt structure is lower,
        # else halve the step (in the fitted parameterisation): a weakly determined
        # threshold must not wander to where the runtime's contacts break.
        start = np.array([p.init for p in problem.params])
        is_thr = np.array([p.kind == "threshold" for p in problem.params])
        keep_thr = np.where(is_thr, start, fitted.values)
        candidates = [(fitted.values, "full"), (keep_thr, "thresholds kept")]
        candidates += [
            (_between(problem, start, fitted.values, 0.5**h), f"{0.5**h:g}") for h in range(1, 4)
        ]
        accepted = None
        for trial_values, how in candidates:
            try:
                b_new = _build(legs, trial_values, index, spec, n_buffer, n_contacts)
                t_new = _targets(
                    legs, trial_values, index, b_new, spec, rate_index, check_offset=False
                )  # checked on the first build
            except FitError:
                continue
            seg_new = _SEGMENTATION_ERRORS[0]
            p_new = with_init(problem, trial_values, b_new, t_new)
            c_new = _cost(p_new, temps[-1])
            if c_new <= cost_prev * (1 + 1e-9) and seg_new <= seg_prev:
                accepted = (trial_values, b_new, p_new, c_new, how)
                seg_prev = seg_new
                break
        if accepted is None:
            notes.append(
                f"round {rounds}: no step lowered the cost on the rebuilt structure;"
                " kept the previous values"
            )
            if result is None:
                result = replace(fitted, values=start, edges=())
            break
        values, batch, problem, cost_prev, how = accepted
        # the edges are the solve's, at its result: at other values they mean nothing
        result = fitted if how == "full" else replace(fitted, values=values, edges=())
        if how == "thresholds kept":
            # the thresholds the fit wanted break the runtime's contacts: hold them
            problem = replace(
                problem,
                params=tuple(
                    replace(
                        p,
                        free=False,
                        reason="held: moving it further breaks the runtime's "
                        "contact detection (strides no longer match the mocap)",
                    )
                    if p.kind == "threshold"
                    else p
                    for p in problem.params
                ),
            )
            notes.append(
                f"round {rounds}: the fitted thresholds change the runtime's contacts"
                " so that strides no longer match the mocap; thresholds held"
            )
        elif how != "full":
            notes.append(
                f"round {rounds}: step shortened to {how} of the fit so that the "
                "runtime's contacts stay valid"
            )
        contacts = np.asarray(batch.data.contacts)
        if np.array_equal(contacts, contacts_prev):
            break
        contacts_prev = contacts
    assert result is not None
    result = replace(result, problem=problem)
    lengths = _hard_lengths(batch, values, index, spec.length)
    parity = 0.0
    for i, leg in enumerate(legs):
        p = _leg_params(spec, values[index[i]])
        r = process_leg(leg.recording.acc_m_s2, leg.recording.gyr_rad_s, p.fs_effective_hz, p)
        ref = r.strides.length_horizontal_m if spec.length == "horizontal" else r.strides.length_m
        if ref.size == lengths[i].size and ref.size:
            parity = max(parity, float(np.abs(ref - lengths[i]).max() * 1e3))
        elif ref.size != lengths[i].size:
            parity = float("inf")
    _check_bounds(result, params)
    result = _final_convergence(result)
    notes += [e.note() for e in result.edges if e.steep_side]
    return Calibrated(
        result,
        tuple(legs),
        tuple(problem.params),
        lengths,
        before,
        rounds,
        parity,
        tuple(notes),
        spec,
    )


def _final_convergence(result: FitResult) -> FitResult:
    """A fit whose last solve did not converge (:func:`calib.fit.convergence`) is an
    error: no file. The verdict is the solve's, at the point it found; where a round kept
    a shortened step instead, the notes say so."""
    if not result.converged:
        fewer = "--shared-threshold" + (
            ", --fixed-pivot-radius"
            if any(p.kind == "pivot_radius" and p.free for p in result.problem.params)
            else ""
        )
        raise FitError(
            f"the fit {result.message}; no calibration written: check the recordings and the "
            f"objectives, or fit fewer values ({fewer})"
        )
    return result


def _cost(problem: FitProblem, temperature: float) -> float:
    from .fit import residual_vector

    r = residual_vector(problem, np.zeros(int(problem.free.sum())), temperature)
    return float(0.5 * r @ r)


def _between(problem: FitProblem, start: np.ndarray, end: np.ndarray, frac: float):
    """Values a fraction ``frac`` of the way from ``start`` to ``end`` in the fit's
    bounded parameterisation."""
    out = start.copy()
    for i, p in enumerate(problem.params):
        if p.free:
            lo, hi = p.bounds
            z0, z1 = logit_bounded(start[i], lo, hi), logit_bounded(end[i], lo, hi)
            z = z0 + frac * (z1 - z0)
            out[i] = lo + (hi - lo) / (1 + np.exp(-z))
    return out


def _check_bounds(result: FitResult, params) -> None:
    for p, v in zip(params, result.values, strict=True):
        if not p.free:
            continue
        lo, hi = p.bounds
        if min(v - lo, hi - v) < 0.01 * (hi - lo):
            raise _AtBound(
                f"{p.kind} of {p.owner} ({p.side}) ran to its bound ({v:.6g}, range {lo:.6g} to "
                f"{hi:.6g}): the data cannot support a physical value; check the recordings "
                "and the objectives"
            )


def to_calibration(cal: Calibrated, data_description: dict) -> Calibration:
    """The runtime's calibration file for a fit."""
    res = cal.result
    fitted = {}
    for i, p in enumerate(cal.params):
        se = res.se[i]
        reason = res.reasons[i] if p.free else (p.reason or res.reasons[i])
        if np.isfinite(se) and p.free and reason is None:
            fitted[i] = FittedValue(float(res.values[i]), float(se))
        else:
            fitted[i] = FittedValue(float(res.values[i]), None, reason or "not determined")
    devices: dict[str, dict] = {}
    wearers: dict[str, dict] = {}
    for i, p in enumerate(cal.params):
        if p.kind in ("fs", "scale"):
            key = "fs_effective_hz" if p.kind == "fs" else "scale"
            devices.setdefault(p.owner, {"side": p.side})[key] = fitted[i]
        else:
            key = "pivot_radius_m" if p.kind == "pivot_radius" else "stationary_threshold_m_s2"
            sides = ("left", "right") if p.side == "both" else (p.side,)
            for s in sides:
                wearers.setdefault(p.owner, {}).setdefault(s, {})[key] = fitted[i]
    defaults = {}
    for side in ("left", "right"):
        vals = [
            fitted[i]
            for i, p in enumerate(cal.params)
            if p.kind == "threshold" and p.side in (side, "both")
        ]
        if vals:
            v = float(np.mean([f.value for f in vals]))
            defaults[side] = {
                "stationary_threshold_m_s2": FittedValue(
                    v,
                    None,
                    f"mean of the {len(vals)} fitted {side} thresholds, for wearers not "
                    "in this file",
                )
            }
    prov = {
        "objectives": [{"name": n, "weight": w} for n, w in cal.spec.objectives.items()],
        "software": f"gaitcal {__version__}",
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "data": data_description,
        "fit": {
            "solver": res.solver,
            "cost_before": res.cost_before,
            "cost_after": res.cost_after,
            "n_residuals": res.n_residuals,
            "converged": res.converged,
            "gauss_newton_gain": res.gain,
            "steps": res.steps,
            "rounds": cal.rounds,
            "final_temperature_m_s2": res.temperature,
            "threshold_starts": list(res.starts),
            "shared_threshold": cal.spec.shared_threshold,
            "length": cal.spec.length,
            "parity_max_mm": cal.parity_max_mm,
        },
        "notes": list(cal.notes),
        "settings": {
            k: (list(v) if isinstance(v, tuple) else v)
            for k, v in cal.spec.base.__dict__.items()
            if k in SETTING_KEYS
        },
    }
    return Calibration(devices, wearers, defaults, prov)
