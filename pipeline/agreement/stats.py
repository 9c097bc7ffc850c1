"""Agreement statistics of IMU against reference stride lengths, in the layout of Table 1.

For strides with IMU length ``x`` and reference length ``y`` (metres), the discrepancy is
``eps = x - y`` (IMU minus reference, as the seed's Table 1), in millimetres and in percent
of the reference, ``100 (x - y) / y``, per stride. Per group of strides:

- ``n``; Pearson's ``r`` between ``x`` and ``y``;
- ``eps_mean`` and ``eps_sd`` (sample SD, ``ddof = 1``) in mm and %: the seed's columns;
- ``mae``: mean absolute discrepancy;
- Bland and Altman (1986): the bias is ``eps_mean_mm``, the 95 % limits of agreement
  ``bias -+ 1.96 eps_sd_mm``;
- ``icc``: the intraclass correlation ICC(A,1) of McGraw and Wong (1996), two-way random
  effects, absolute agreement, single measurement; the same as Shrout and Fleiss's
  (1979) ICC(2,1) and pingouin's ``ICC2``. With ``n`` strides (targets) and the two
  systems as ``k = 2`` raters: ``(MSR - MSE) / (MSR + (k - 1) MSE + k (MSC - MSE) / n)``,
  with its 95 % confidence interval from McGraw and Wong's F-based formula.

A statistic that needs more strides than there are is NaN (``r`` and ``icc`` need 3,
an SD needs 2).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pandas as pd
from scipy import stats as sps

__all__ = [
    "Agreement",
    "agreement",
    "icc_a1",
    "agreement_table",
    "agreement_markdown",
    "AGREEMENT_COLUMNS",
    "LOA_Z",
]

#: Bland-Altman's 95 % limits: bias -+ 1.96 SD.
LOA_Z = 1.96

AGREEMENT_COLUMNS = [
    "side",
    "group",
    "n",
    "r",
    "eps_mean_mm",
    "eps_mean_pct",
    "eps_sd_mm",
    "eps_sd_pct",
    "mae_mm",
    "mae_pct",
    "loa_low_mm",
    "loa_high_mm",
    "icc",
    "icc_ci_low",
    "icc_ci_high",
    "imu_mean_m",
    "ref_mean_m",
    "length",
]


class Agreement(NamedTuple):
    """Agreement of one set of strides (see the module for the definitions)."""

    n: int
    r: float
    eps_mean_mm: float
    eps_mean_pct: float
    eps_sd_mm: float
    eps_sd_pct: float
    mae_mm: float
    mae_pct: float
    loa_low_mm: float
    loa_high_mm: float
    icc: float
    icc_ci_low: float
    icc_ci_high: float
    imu_mean_m: float
    ref_mean_m: float


def icc_a1(x: np.ndarray, y: np.ndarray, alpha: float = 0.05) -> tuple[float, float, float]:
    """ICC(A,1) (two-way random, absolute agreement, single rater) and its CI.

    Parameters
    ----------
    x, y:
        ``(n,)`` the two systems' measurements of the same ``n`` targets.
    alpha:
        ``1 - alpha`` confidence interval.

    Returns
    -------
    (icc, ci_low, ci_high); NaN when ``n < 3``.
    """
    data = np.column_stack([np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)])
    n, k = data.shape
    if n < 3:
        return (np.nan, np.nan, np.nan)
    grand = data.mean()
    ss_rows = k * np.sum((data.mean(axis=1) - grand) ** 2)
    ss_cols = n * np.sum((data.mean(axis=0) - grand) ** 2)
    ss_err = np.sum((data - grand) ** 2) - ss_rows - ss_cols
    msr = ss_rows / (n - 1)
    msc = ss_cols / (k - 1)
    mse = ss_err / ((n - 1) * (k - 1))
    denom = msr + (k - 1) * mse + k * (msc - mse) / n
    if denom <= 0:
        return (np.nan, np.nan, np.nan)
    icc = (msr - mse) / denom
    # McGraw & Wong (1996), case 2A: Satterthwaite degrees of freedom for the denominator
    a = k * icc / (n * (1 - icc)) if icc < 1 else np.inf
    b = 1 + k * icc * (n - 1) / (n * (1 - icc)) if icc < 1 else np.inf
    if not (np.isfinite(a) and np.isfinite(b)) or mse <= 0:
        return (float(icc), np.nan, np.nan)
    # degenerate data (no spread between strides, round-off residuals) leave the
    # interval undefined: NaN rather than a warning
    with np.errstate(all="ignore"):
        v = (a * msc + b * mse) ** 2 / (
            (a * msc) ** 2 / (k - 1) + (b * mse) ** 2 / ((n - 1) * (k - 1))
        )
        f_hi = sps.f.ppf(1 - alpha / 2, n - 1, v)
        f_lo = sps.f.ppf(1 - alpha / 2, v, n - 1)
        lo = n * (msr - f_hi * mse) / (f_hi * (k * msc + (k * n - k - n) * mse) + n * msr)
        hi = n * (f_lo * msr - mse) / (k * msc + (k * n - k - n) * mse + n * f_lo * msr)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return (float(icc), np.nan, np.nan)
    return (float(icc), float(lo), float(hi))


def agreement(imu_m: np.ndarray, ref_m: np.ndarray) -> Agreement:
    """Agreement statistics of ``imu_m`` against ``ref_m`` (both ``(n,)`` metres)."""
    x = np.asarray(imu_m, dtype=np.float64)
    y = np.asarray(ref_m, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(
            f"imu and reference lengths must be two (n,) arrays, got {x.shape}, {y.shape}"
        )
    n = int(x.size)
    eps_mm = 1000.0 * (x - y)
    eps_pct = 100.0 * (x - y) / y if n else np.zeros(0)
    nan = float("nan")

    def mean(v):
        return float(np.mean(v)) if n else nan

    def sd(v):
        return float(np.std(v, ddof=1)) if n >= 2 else nan

    r = nan
    if n >= 3 and np.std(x) > 0 and np.std(y) > 0:
        r = float(np.corrcoef(x, y)[0, 1])
    m, s = mean(eps_mm), sd(eps_mm)
    icc, lo, hi = icc_a1(x, y)
    return Agreement(
        n=n,
        r=r,
        eps_mean_mm=m,
        eps_mean_pct=mean(eps_pct),
        eps_sd_mm=s,
        eps_sd_pct=sd(eps_pct),
        mae_mm=mean(np.abs(eps_mm)),
        mae_pct=mean(np.abs(eps_pct)),
        loa_low_mm=m - LOA_Z * s,
        loa_high_mm=m + LOA_Z * s,
        icc=icc,
        icc_ci_low=lo,
        icc_ci_high=hi,
        imu_mean_m=mean(x),
        ref_mean_m=mean(y),
    )


def agreement_table(strides: pd.DataFrame, *, length: str = "horizontal") -> pd.DataFrame:
    """Table 1: one row per side (left, right, both) and group (each, and ``all``).

    Parameters
    ----------
    strides:
        One row per stride with columns ``side``, ``group``, ``imu_m``, ``ref_m`` and
        ``included`` (only included strides count).
    length:
        Which length the table is on (``horizontal`` or ``3d``); written to the table.

    Returns
    -------
    DataFrame with :data:`AGREEMENT_COLUMNS`; a group with no stride has ``n = 0`` and
    NaN statistics.
    """
    df = strides[strides["included"].astype(bool)]
    groups = [g for g in dict.fromkeys(strides["group"].astype(str)) if g not in ("", "all")]
    rows = []
    for side in ("left", "right", "both"):
        ds = df if side == "both" else df[df["side"] == side]
        for group in [*groups, "all"]:
            dg = ds if group == "all" else ds[ds["group"].astype(str) == group]
            a = agreement(dg["imu_m"].to_numpy(float), dg["ref_m"].to_numpy(float))
            rows.append({"side": side, "group": group, **a._asdict(), "length": length})
    return pd.DataFrame(rows, columns=AGREEMENT_COLUMNS)


def _fmt(v: float, nd: int) -> str:
    return "" if not np.isfinite(v) else f"{v:.{nd}f}"


def agreement_markdown(table: pd.DataFrame, title: str = "") -> str:
    """The table as Markdown, one block per side as in the seed's Table 1."""
    out = [f"## {title}", ""] if title else []
    names = {"left": "LEFT", "right": "RIGHT", "both": "LEFT & RIGHT"}
    head = (
        "| group | N | R | eps mean (mm) | eps mean (%) | eps SD (mm) | eps SD (%) "
        "| MAE (mm) | bias (mm) | 95 % LoA (mm) | ICC(A,1) [95 % CI] |"
    )
    for side in ("left", "right", "both"):
        t = table[table["side"] == side]
        if t.empty:
            continue
        out += [f"**{names[side]}**", "", head, "|" + "---|" * 11]
        for _, r in t.iterrows():
            loa = f"{r.loa_low_mm:.1f} to {r.loa_high_mm:.1f}" if np.isfinite(r.loa_low_mm) else ""
            icc = _fmt(r.icc, 3)
            if icc and np.isfinite(r.icc_ci_low):
                icc += f" [{r.icc_ci_low:.3f}, {r.icc_ci_high:.3f}]"
            out.append(
                f"| {r.group} | {int(r.n)} | {_fmt(r.r, 3)} | {_fmt(r.eps_mean_mm, 1)} "
                f"| {_fmt(r.eps_mean_pct, 1)} | {_fmt(r.eps_sd_mm, 1)} | {_fmt(r.eps_sd_pct, 1)} "
                f"| {_fmt(r.mae_mm, 1)} | {_fmt(r.eps_mean_mm, 1)} | {loa} | {icc} |"
            )
        out.append("")
    length = str(table["length"].iloc[0]) if len(table) else "horizontal"
    out.append(
        f"eps = IMU - mocap reference, on {length} stride length; % of the reference per"
        " stride. LoA: Bland-Altman bias -+ 1.96 SD. ICC(A,1): two-way random effects,"
        " absolute agreement, single measurement (McGraw and Wong 1996; Shrout and"
        " Fleiss ICC(2,1))."
    )
    return "\n".join(out) + "\n"
