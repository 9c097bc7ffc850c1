"""What ``gaitcal calibrate`` prints: fitted values with their uncertainties, and the
agreement table before and after."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .calibrate import Calibrated

__all__ = ["fit_table", "print_fit", "agreement_before_after", "print_holdout"]

_UNIT = {"threshold": "m/s^2", "fs": "Hz", "scale": "", "pivot_radius": "m"}


def fit_table(cal: Calibrated) -> pd.DataFrame:
    res = cal.result
    rows = []
    for i, p in enumerate(cal.params):
        se = res.se[i] if p.free else np.nan
        rows.append(
            {
                "value": p.kind,
                "owner": p.owner,
                "side": p.side,
                "start": p.init if not p.free else np.nan,
                "fitted": res.values[i],
                "se": se if np.isfinite(se) else np.nan,
                "unit": _UNIT[p.kind],
                "stride_pct_per_se": (
                    cal.stride_se_pct[i]
                    if i < len(cal.stride_se_pct) and cal.stride_se_pct[i] is not None
                    else np.nan
                ),
                "note": res.determined(i)[1] or "",
            }
        )
    return pd.DataFrame(rows)


def print_fit(cal: Calibrated) -> None:
    res = cal.result
    t = fit_table(cal)
    print(
        f"fit: {res.message} after {res.steps} solver steps in {cal.rounds} round(s); "
        f"cost {res.cost_before:.4g} -> {res.cost_after:.4g} ({res.n_residuals} residuals); "
        f"{res.solver}"
    )
    for _, r in t.iterrows():
        se = f" +- {r.se:.3g}" if np.isfinite(r.se) else ""
        note = f"   ({r.note})" if r.note else ""
        eff = (
            f" [1 SE = {r.stride_pct_per_se:.2g} % of stride]"
            if np.isfinite(r.stride_pct_per_se) and not r.note
            else ""
        )
        print(
            f"  {r.value:12s} {r.owner:>10s} {r.side:5s} {r.fitted:12.6g}{se} {r.unit}{eff}{note}"
        )
    for n in cal.notes:
        print(f"  note: {n}")
    print(
        f"  runtime at the fitted values reproduces the fit's stride lengths within "
        f"{cal.parity_max_mm:.3g} mm"
    )


def agreement_before_after(
    study, calibration, length: str = "horizontal", base=None, include_turns: bool = False
) -> tuple:
    """Table 1 before and after, printed; returns both tables. ``base``: the settings
    the fit ran with (:attr:`calib.calibrate.CalibrationSpec.base`; default each leg's
    mount defaults), so that "before" differs from "after" by the fitted values only;
    ``include_turns``: count strides flagged ``turn`` (as the fit did)."""
    from pipeline.agreement.evaluate import evaluate_study

    kw = {"base": base, "length": length, "include_turns": include_turns}
    before = evaluate_study(study, **kw).agreement
    after = evaluate_study(study, calibration=calibration, **kw).agreement
    cols = ["side", "group", "n", "eps_mean_mm", "eps_mean_pct", "eps_sd_mm", "eps_sd_pct"]
    both = before[cols].merge(after[cols], on=["side", "group"], suffixes=("_before", "_after"))
    with pd.option_context("display.width", 160):
        print(f"agreement with mocap ({length} stride length), before -> after:")
        print(both.to_string(index=False, float_format=lambda v: f"{v:.1f}"))
    return before, after


def print_holdout(check) -> None:
    """The held-out check (:class:`calib.calibrate.holdout.HoldoutCheck`): per wearer leg,
    the agreement on the held-out trials before and after, and the verdict."""
    if check.status == "not checked":
        print(f"held-out check: could not be checked: {check.reason}")
        return
    print(
        f"held-out check ({len(check.folds)} folds by trial, {check.wall_s:.0f} s): agreement"
        " with mocap on the held-out trials only, defaults -> the fold's calibration:"
    )
    t = check.table()
    with pd.option_context("display.width", 160):
        print(t.to_string(index=False, float_format=lambda v: f"{v:.2f}"))
    for n in check.notes:
        print(f"  note: {n}")
    print(f"held-out check: {check.status}" + (f": {check.reason}" if check.reason else ""))
