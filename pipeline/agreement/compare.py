"""Agreement before and after a calibration on the same strides.

A calibration changes the stance thresholds and the rate, so the runtime may cut a
stride differently (a contact moves by a sample or two, a stance is found or lost) and a
stride may enter or leave the included set. Comparing the two agreement tables as they
are would then compare different strides. :func:`common_strides` pairs the strides of
two evaluations of the same trials by their contacts on the mocap clock, and
:func:`before_after_table` gives the agreement of each on the strides that both include.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from .stats import agreement

__all__ = ["common_strides", "before_after_table", "PAIR_TOLERANCE_S", "BEFORE_AFTER_COLUMNS"]

#: Two strides of a leg are the same stride when both their contacts (mocap clock) lie
#: within this of each other: well under a stride time, above a rate's shift of them.
PAIR_TOLERANCE_S = 0.15

#: The columns of :func:`before_after_table`.
BEFORE_AFTER_COLUMNS = [
    "calibration",
    "side",
    "n",
    "eps_mean_mm",
    "eps_mean_pct",
    "eps_sd_mm",
    "eps_sd_pct",
    "loa_low_mm",
    "loa_high_mm",
    "n_included",
]


def common_strides(
    before: pd.DataFrame, after: pd.DataFrame, tolerance_s: float = PAIR_TOLERANCE_S
) -> pd.DataFrame:
    """Pair the included strides of two evaluations of the same trials.

    Parameters
    ----------
    before, after:
        ``Evaluation.strides`` tables (``gaitcal evaluate``'s ``strides.csv``).
    tolerance_s:
        Largest distance (s, mocap clock) of each contact from its partner's.

    Returns
    -------
    pandas.DataFrame
        One row per stride included in both: ``subject, trial, side, stride_before,
        stride_after, ref_length_m, imu_before_m, imu_after_m`` (the lengths compared,
        ``ref_length_m`` the before evaluation's reference).
    """
    cols = ["subject", "trial", "side", "stride", "t_start_mocap_s", "t_end_mocap_s"]
    b = before[before["included"].astype(bool)]
    a = after[after["included"].astype(bool)]
    rows = []
    for key, gb in b.groupby(["subject", "trial", "side"], sort=False):
        ga = a[(a["subject"] == key[0]) & (a["trial"] == key[1]) & (a["side"] == key[2])]
        if ga.empty:
            continue
        ta0, ta1 = ga["t_start_mocap_s"].to_numpy(), ga["t_end_mocap_s"].to_numpy()
        used: set[int] = set()
        for rb in gb[cols + ["ref_length_m", "eps_mm"]].itertuples(index=False):
            d = np.maximum(np.abs(ta0 - rb.t_start_mocap_s), np.abs(ta1 - rb.t_end_mocap_s))
            k = int(np.argmin(d))
            if d[k] > tolerance_s or k in used:
                continue
            used.add(k)
            ra = ga.iloc[k]
            rows.append(
                {
                    "subject": key[0],
                    "trial": key[1],
                    "side": key[2],
                    "stride_before": int(rb.stride),
                    "stride_after": int(ra["stride"]),
                    "ref_length_m": float(rb.ref_length_m),
                    "imu_before_m": float(rb.ref_length_m + rb.eps_mm / 1000.0),
                    "imu_after_m": float(ra["ref_length_m"] + ra["eps_mm"] / 1000.0),
                }
            )
    return pd.DataFrame(
        rows,
        columns=[
            "subject",
            "trial",
            "side",
            "stride_before",
            "stride_after",
            "ref_length_m",
            "imu_before_m",
            "imu_after_m",
        ],
    )


def before_after_table(
    uncalibrated: pd.DataFrame, calibrated: Mapping[str, pd.DataFrame]
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Agreement per leg before and after each calibration, on the same strides.

    Parameters
    ----------
    uncalibrated:
        ``Evaluation.strides`` without a calibration.
    calibrated:
        Per calibration name, ``Evaluation.strides`` of the same trials with it.

    Returns
    -------
    table : pandas.DataFrame
        :data:`BEFORE_AFTER_COLUMNS`: one row per calibration (``none`` first) and side
        (``left``, ``right``, ``both``), on the strides every evaluation includes;
        ``n_included`` is how many that evaluation includes in all.
    common : pandas.DataFrame
        Those strides: ``subject, trial, side, ref_length_m``, ``imu_none_m`` and
        ``imu_<name>_m`` per calibration.
    """
    keys = ["subject", "trial", "side", "stride_before"]
    common = None
    for name, after in calibrated.items():
        pairs = common_strides(uncalibrated, after)
        pairs = pairs.rename(columns={"imu_before_m": "imu_none_m", "imu_after_m": f"imu_{name}_m"})
        pairs = pairs.drop(columns="stride_after")
        common = (
            pairs
            if common is None
            else common.merge(pairs, on=[*keys, "ref_length_m", "imu_none_m"])
        )
    if common is None:  # no calibration: every stride the uncalibrated run includes
        inc = uncalibrated[uncalibrated["included"].astype(bool)]
        common = pd.DataFrame(
            {
                "subject": inc["subject"].to_numpy(),
                "trial": inc["trial"].to_numpy(),
                "side": inc["side"].to_numpy(),
                "stride_before": inc["stride"].to_numpy(dtype=int),
                "ref_length_m": inc["ref_length_m"].to_numpy(dtype=float),
                "imu_none_m": (inc["ref_length_m"] + inc["eps_mm"] / 1000.0).to_numpy(float),
            }
        )
    n_included = {"none": uncalibrated}
    n_included.update(calibrated)
    rows = []
    for name, frame in n_included.items():
        for side in ("left", "right", "both"):
            sel = common if side == "both" else common[common["side"] == side]
            inc = frame[frame["included"].astype(bool)]
            inc = inc if side == "both" else inc[inc["side"] == side]
            a = agreement(sel[f"imu_{name}_m"].to_numpy(float), sel["ref_length_m"].to_numpy(float))
            rows.append(
                {
                    "calibration": name,
                    "side": side,
                    "n": a.n,
                    "eps_mean_mm": a.eps_mean_mm,
                    "eps_mean_pct": a.eps_mean_pct,
                    "eps_sd_mm": a.eps_sd_mm,
                    "eps_sd_pct": a.eps_sd_pct,
                    "loa_low_mm": a.loa_low_mm,
                    "loa_high_mm": a.loa_high_mm,
                    "n_included": len(inc),
                }
            )
    return pd.DataFrame(rows, columns=BEFORE_AFTER_COLUMNS), common.rename(
        columns={"stride_before": "stride"}
    )
