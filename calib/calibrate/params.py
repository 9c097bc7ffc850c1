"""The fit's parameters for a study: which values are fitted and which kept (with the
reason), who shares them (devices, wearers, one threshold per wearer or per leg, pivot
radii relative to an anchor wearer), and each leg's map into them."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace

import numpy as np

from pipeline.constants import DEFAULT_MOUNT
from pipeline.errors import InputError
from pipeline.mounts import describe_legs, leg_settings
from pipeline.params import LegParams
from pipeline.process import GAP_BOUT_S, GAP_SPLIT_S, stance_threshold
from pipeline.study import gap_samples, gaps_over, resolve_rate
from pipeline.types import Trial

from ..fit import Param
from .spec import CalibrationSpec, LegInput

__all__ = [
    "leg_inputs",
    "make_params",
    "radius_params",
    "leg_params",
    "settings_for",
    "resolve_settings",
]


def settings_for(spec: CalibrationSpec, mounts: Iterable[str]) -> LegParams:
    """The one set of runtime settings that legs worn on ``mounts`` are fitted with:
    ``spec.base`` at each leg's mount (:func:`pipeline.mounts.leg_settings`).

    Raises
    ------
    InputError
        Where the mounts give different settings: the twin fits a batch of legs that
        share their settings, and a calibration file records one set.
    """
    by_mount = {m: _plain_radius(leg_settings(spec.base, m)) for m in dict.fromkeys(mounts)}
    if not by_mount:
        return leg_settings(spec.base, DEFAULT_MOUNT)
    settings = set(by_mount.values())
    if len(settings) > 1:
        names = " and ".join(by_mount)
        raise InputError(
            f"the study has {names} legs, which run with different settings ("
            + "; ".join(describe_legs(by_mount.items()))
            + "); one calibration fits legs of one set of settings: calibrate the "
            f"{names} legs apart, or give --defaults seed (or --zupt, where only the "
            "stance update differs) so that every leg runs the same"
        )
    return settings.pop()


def _plain_radius(p: LegParams) -> LegParams:
    """The plain update does not use the pivot radius: one number for every mount (the
    shank's default is "estimate", ``None``), so that it does not split the settings."""
    if p.zupt == "pivot" or p.pivot_radius_m is not None:
        return p
    return p.replace(pivot_radius_m=LegParams.pivot_radius_m)


def resolve_settings(spec: CalibrationSpec, trials: Iterable[Trial]) -> CalibrationSpec:
    """``spec`` with ``base`` the settings every leg of ``trials`` runs with
    (:func:`settings_for` of their mounts)."""
    mounts = (rec.mount for t in trials for rec in t.legs)
    return replace(spec, base=settings_for(spec, mounts))


def leg_inputs(trials: tuple[Trial, ...]) -> list[LegInput]:
    """Every leg of ``trials`` with its starting rate; a leg without a device is refused."""
    out = []
    for trial in trials:
        for rec in trial.legs:
            if not rec.device:
                raise InputError(
                    f"{trial.subject}/{trial.trial} {rec.side}: the recording names no device;"
                    " add a device column to the manifest (device values belong to a device)"
                )
            fs, source = resolve_rate(rec, LegParams())
            _refuse_bout_gaps(trial, rec, fs)
            fs_ts = None
            if rec.time_s is not None:
                fs_ts = fs if source == "timestamps" else None
            out.append(LegInput(trial, rec, fs, source, fs_ts))
    return out


def _refuse_bout_gaps(trial: Trial, rec, fs_hz: float) -> None:
    """Refuse a leg with a gap that ends a walking bout in process: the twin integrates a
    recording as one bout (one scan, one initial attitude, one gyroscope bias), so it
    cannot leave a gap out as process does, and integrating through the filled samples
    spoils the strides after it (a 0.4 s gap: four strides of 0.05-0.16 m)."""
    gaps = gaps_over(rec, fs_hz, GAP_BOUT_S)
    if not gaps:
        return
    a, b = gaps[0]
    d = (b - a) / fs_hz
    what = "splits the recording" if d > GAP_SPLIT_S else "ends the walking bout"
    more = f" (and {len(gaps) - 1} more)" if len(gaps) > 1 else ""
    raise InputError(
        f"'{rec.source or rec.subject}' ({trial.subject}/{trial.trial} {rec.side}): samples"
        f" {a}-{b}: a gap of {d:.3g} s ({b - a} samples lost){more} {what} in process, and"
        " calibrate fits each recording as one walking bout, so it cannot leave the gap out;"
        " cut the recording at the gap into two (a manifest row each, the second with its own"
        " mocap_offset_s), or leave this trial out of the fit (--trials)"
    )


def leg_params(spec: CalibrationSpec, theta, mount: str = DEFAULT_MOUNT) -> LegParams:
    """The runtime's settings for one leg worn on ``mount`` at its values ``theta``
    (threshold m/s^2, rate Hz, scale, and the pivot radius m where it is fitted)."""
    p = leg_settings(spec.base, mount).replace(
        stationary_threshold_m_s2=float(theta[0]),
        threshold_raise=False,  # the fit's threshold is the one the twin uses
        fs_effective_hz=float(theta[1]),
        scale=float(theta[2]),
    )
    return p.replace(pivot_radius_m=float(theta[3])) if len(theta) > 3 else p


def _not_determined(obj: set, rest: str) -> str:
    return f"not determined by {', '.join(sorted(obj))}: {rest}"


def make_params(
    legs: list[LegInput], spec: CalibrationSpec
) -> tuple[list[Param], np.ndarray, list[str]]:
    """The parameters, the ``(L, 3)`` (``(L, 4)`` with pivot radii) index of each leg's
    threshold, rate, scale (and radius) into them, and notes on the choices made."""
    obj = set(spec.objectives)
    fit_thr = bool(obj & {"mocap", "loop", "distance"})
    fit_fs = bool(obj & {"mocap", "loop", "timestamps"})
    fit_scale = bool(obj & {"mocap", "endpoint", "distance"})
    absolute_scale = bool(obj & {"mocap", "distance"})
    notes = []
    base = settings_for(spec, (leg.recording.mount for leg in legs))
    devices: dict[str, tuple[str, float]] = {}
    for leg in legs:
        d = leg.recording.device
        if d in devices and devices[d][0] != leg.recording.side:
            notes.append(f"device {d} was worn on both sides in this study")
        devices.setdefault(d, (leg.recording.side, leg.fs_start_hz))
    anchor = None
    if fit_scale and not absolute_scale:
        anchor = _scale_anchor(spec.anchor, devices)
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
                else _not_determined(obj, "kept at the starting rate (time stamps, else nominal)"),
            )
        )
        pidx[("scale", d)] = len(params)
        free = fit_scale and d != anchor
        reason = None
        if not fit_scale:
            reason = _not_determined(obj, "absolute scale needs the mocap or distance objective")
        elif d == anchor:
            reason = (
                "anchored: reference device (the equal-endpoint constraint fixes only "
                "the left/right ratio)"
            )
        params.append(Param("scale", d, side, 1.0, free=free, reason=reason))

    def thr_key(leg: LegInput) -> tuple:
        return ("thr", leg.trial.subject, "both" if spec.shared_threshold else leg.recording.side)

    # each leg's threshold starts where the runtime would decide its stance: the mount's
    # default, raised where a recording's stances need it (pipeline.threshold), the
    # highest of the wearer leg's recordings
    start: dict[tuple, float] = {}
    for leg in legs:
        rec = leg.recording
        t = stance_threshold(
            rec.acc_m_s2,
            rec.gyr_rad_s,
            leg.fs_start_hz,
            base,
            inserted=gap_samples(rec, leg.fs_start_hz),
        )
        key = thr_key(leg)
        start[key] = max(start.get(key, t), t)
    for key, t in start.items():
        if t > base.stationary_threshold_m_s2:
            notes.append(
                f"threshold of {key[1]} ({key[2]}) starts at {t:.3g} m/s^2, the mount's"
                f" {base.stationary_threshold_m_s2:.3g} raised for its recordings' stances"
                " (pipeline.threshold); where not determined it is kept there"
            )
    for leg in legs:
        key = thr_key(leg)
        if key not in pidx:
            pidx[key] = len(params)
            params.append(
                Param(
                    "threshold",
                    key[1],
                    key[2],
                    start[key],
                    free=fit_thr,
                    reason=None if fit_thr else _not_determined(obj, "kept at the start"),
                )
            )
    radius = radius_params(legs, spec, obj, notes)
    for subject, param in radius.items():
        pidx[("radius", subject)] = len(params)
        params.append(param)
    index = np.array(
        [
            [pidx[thr_key(leg)], pidx[("fs", leg.recording.device)]]
            + [pidx[("scale", leg.recording.device)]]
            + ([pidx[("radius", leg.trial.subject)]] if radius else [])
            for leg in legs
        ]
    )
    return params, index, notes


def _scale_anchor(anchor: str | None, devices: dict[str, tuple[str, float]]) -> str:
    """The device that keeps scale 1: ``anchor`` (a device id, or the device worn on
    ``"left"``/``"right"``), by default the first device on the left leg."""
    if anchor is None:
        left = [d for d, (s, _) in devices.items() if s == "left"]
        return left[0] if left else next(iter(devices))
    if anchor in ("left", "right"):
        cands = [d for d, (s, _) in devices.items() if s == anchor]
        if not cands:
            raise InputError(f"--anchor {anchor}: no device was worn on the {anchor} leg")
        return cands[0]
    if anchor not in devices:
        raise InputError(f"--anchor {anchor!r}: not a device of this study ({', '.join(devices)})")
    return anchor


def _group_anchors(legs: list[LegInput]) -> dict[str, str]:
    """Each wearer's anchor: the first wearer (in the order of ``legs``) of the group of
    wearers linked by shared devices (a union-find over wearers and devices)."""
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
    return {subject: anchors[find(("w", subject))] for subject in order}


def radius_params(
    legs: list[LegInput], spec: CalibrationSpec, obj: set, notes: list
) -> dict[str, Param]:
    """The pivot radius per wearer (where the bracelets sit on the shanks), or none.

    A wearer's radius and its devices' scales move stride lengths almost alike (the
    radius only the part walked in stance), so they are told apart only across wearers
    who share devices: in every group of wearers linked by shared devices, the first
    wearer keeps the settings' radius (the anchor; the devices' scales absorb the
    group's common geometry) and the others' radii are fitted relative to it. Fitted
    with the mocap objective and the pivot-aware update only; a note is appended to
    ``notes`` where no device was shared.
    """
    base = settings_for(spec, (leg.recording.mount for leg in legs))
    if not (spec.fit_pivot_radius and base.zupt == "pivot" and "mocap" in obj):
        return {}
    if base.pivot_radius_m is None:
        notes.append(
            "pivot radius not fitted: it is estimated per leg from each recording"
            " (pivot_radius_m None, the shank default); set a number to fit it"
        )
        return {}
    anchors = _group_anchors(legs)
    if all(anchor == subject for subject, anchor in anchors.items()):
        notes.append(
            "pivot radius not fitted: no device was worn by two wearers, so a wearer's "
            f"radius cannot be told from its devices' scales (kept at "
            f"{base.pivot_radius_m:g} m)"
        )
        return {}
    r0 = base.pivot_radius_m
    out = {}
    for subject, anchor in anchors.items():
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
