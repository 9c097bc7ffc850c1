"""A fit as the runtime's calibration file (:class:`pipeline.calibration.Calibration`):
device values by device id, wearer values by wearer and leg, per-side defaults, and the
provenance."""

from __future__ import annotations

import datetime as _dt

import numpy as np

from pipeline._version import __version__
from pipeline.calibration import SETTING_KEYS, Calibration, FittedValue

from .params import settings_for
from .spec import Calibrated

__all__ = ["to_calibration"]


def to_calibration(cal: Calibrated, data_description: dict) -> Calibration:
    """The runtime's calibration file for a fit.

    Parameters
    ----------
    cal:
        From :func:`~calib.calibrate.calibrate`.
    data_description:
        Recorded in the file's provenance as the data it was fitted on (JSON-able, e.g.
        ``{"study": "study/manifest.csv", "trials": ["T01", "T02"]}``).

    Returns
    -------
    pipeline.calibration.Calibration
        Write it with :func:`pipeline.calibration.write_calibration`.
    """
    res = cal.result
    fitted = {}
    for i, _ in enumerate(cal.params):
        se, reason = res.determined(i)
        value = float(res.values[i])
        fitted[i] = (
            FittedValue(value, se)
            if se is not None
            else FittedValue(value, None, reason or "not determined")
        )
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
        # only values the data determined: an undetermined wearer's value (kept at its
        # prior) is no evidence for other wearers
        vals = [
            fitted[i]
            for i, p in enumerate(cal.params)
            if p.kind == "threshold" and p.side in (side, "both") and fitted[i].se is not None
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
            "stride_effect_of_one_se_pct": {
                p.name: e for p, e in zip(cal.params, cal.stride_se_pct, strict=False)
            },
        },
        "notes": list(cal.notes),
        "mounts": sorted({leg.recording.mount for leg in cal.legs}),
        "settings": {
            k: (list(v) if isinstance(v, tuple) else v)
            for k, v in settings_for(
                cal.spec, (leg.recording.mount for leg in cal.legs)
            ).__dict__.items()
            if k in SETTING_KEYS
        },
    }
    return Calibration(devices, wearers, defaults, prov)


def check_applies(
    trials, calibration: Calibration, base, out, *, include_turns: bool = False
) -> list[str]:
    """Refuse (:class:`~pipeline.errors.FitError`, nothing written to ``out``) a
    calibration that the runtime would apply with a rate far from a leg's nominal one
    (:func:`pipeline.study.check_calibrated_rate`), or under which a leg it was fitted
    on has no stride whose length the runtime trusts where it had some before (a
    single-trial fit once left a leg whose six strides merged into one of 7 m).

    Parameters
    ----------
    include_turns:
        Strides flagged ``turn`` count as trusted (as the fit compared them,
        :attr:`~calib.calibrate.CalibrationSpec.include_turns`).

    Returns
    -------
    list of str
        One note per leg that has no trusted stride under the calibration nor under
        ``base`` without it (every stride of a loop in a small room turns): the
        calibration did not cause it, so it is no reason to refuse the file.
    """
    from pipeline.errors import CalibrationError, FitError, InputError
    from pipeline.study import process_study

    def empty_legs(runs) -> list[tuple]:
        return [
            (run_.trial, side)
            for run_ in runs
            for side, leg in run_.legs.items()
            if not trusted_strides(leg.result.strides.flags, include_turns).any()
        ]

    try:
        empty = empty_legs(process_study(trials, calibration=calibration, base=base))
    except CalibrationError as exc:
        raise FitError(f"'{out}': not written: {str(exc).split('; recalibrate')[0]}") from None
    except InputError as exc:  # a leg the runtime cannot process with the fitted values
        raise FitError(f"'{out}': not written: with the fitted values, {exc}") from None
    if not empty:
        return []
    # the legs without a trusted stride under the calibration: had they any before it?
    before = {
        (t.subject, t.trial, side)
        for t, side in empty_legs(
            process_study(tuple({id(t): t for t, _ in empty}.values()), base=base)
        )
    }
    caused = [
        f"{t.subject}/{t.trial} {side}"
        for t, side in empty
        if (t.subject, t.trial, side) not in before
    ]
    if caused:
        raise FitError(
            f"'{out}': not written: with the fitted values, {', '.join(caused)} has no stride"
            " whose length the runtime trusts (it had some before); fit on more trials (or"
            " another objective), or check that leg's recording"
        )
    turns = "" if include_turns else " (strides flagged turn left out; --include-turns counts them)"
    return [
        f"{t.subject}/{t.trial} {side}: no stride whose length the runtime trusts, with or"
        f" without the calibration{turns}"
        for t, side in empty
    ]


def trusted_strides(flags, include_turns: bool):
    """``(n,)`` bool: the strides whose length the runtime trusts (``turn`` too where
    ``include_turns``)."""
    from pipeline.agreement.match import trusted_with_turns
    from pipeline.strides import length_trusted

    return trusted_with_turns(flags) if include_turns else length_trusted(flags)
