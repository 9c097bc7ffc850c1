"""Do paretic and non-paretic legs need different stance thresholds? (issue 7)

Simulates a cohort (``--subjects`` hemiparetic and as many healthy wearers, each with
their own bracelet pair), calibrates every subject against mocap twice with
``gaitcal cohort`` machinery (per-leg thresholds, and one shared threshold per wearer),
and reports:

- paretic against non-paretic fitted thresholds of the hemiparetic wearers (paired:
  Wilcoxon signed-rank and paired t, effect size Cohen's d_z = mean/SD of the
  differences), with the healthy wearers' left against right as the control;
- whether per-leg thresholds reduce the stride-length error (|mean| and SD of IMU minus
  mocap, per leg) and the left/right bias (left minus right mean error, per wearer)
  compared with a shared threshold. Errors are on the trials the fit used (in-sample).

Writes ``report.md``, ``thresholds.png``, ``per_leg/`` and ``shared/`` (cohort outputs)
and the simulated study under ``--out``.

    python experiments/paretic_study.py [--subjects 30] [--trials 6] [--workers 2]
        [--mount shank|foot] [--seed S] [--out DIR]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd


def paired(a: np.ndarray, b: np.ndarray) -> dict:
    """Paired comparison of ``a`` against ``b``: Wilcoxon, paired t, Cohen's d_z."""
    from scipy import stats

    d = np.asarray(a, float) - np.asarray(b, float)
    ok = np.isfinite(d)
    d = d[ok]
    out = {
        "n": int(d.size),
        "mean_diff": float(np.mean(d)) if d.size else np.nan,
        "sd_diff": float(np.std(d, ddof=1)) if d.size > 1 else np.nan,
    }
    out["d_z"] = out["mean_diff"] / out["sd_diff"] if d.size > 1 and out["sd_diff"] > 0 else np.nan
    if d.size >= 5 and np.any(d != 0):
        out["wilcoxon_p"] = float(stats.wilcoxon(d).pvalue)
        out["t_p"] = float(stats.ttest_1samp(d, 0.0).pvalue)
    else:
        out["wilcoxon_p"] = out["t_p"] = np.nan
    return out


def _leg_table(summary: pd.DataFrame) -> pd.DataFrame:
    s = summary[summary["status"] == "ok"].copy()
    s["role"] = np.where(
        s["group"] == "hemiparetic",
        np.where(s["side"] == s["paretic_side"], "paretic", "non-paretic"),
        s["side"],
    )
    return s


def _fmt(d: dict) -> str:
    return (
        f"n = {d['n']}, mean difference {d['mean_diff']:.4g} (SD {d['sd_diff']:.3g}), "
        f"d_z = {d['d_z']:.2f}, Wilcoxon p = {d['wilcoxon_p']:.3g}, paired t p = "
        f"{d['t_p']:.3g}"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--subjects",
        type=int,
        default=30,
        help="hemiparetic wearers (and as many healthy ones); default 30",
    )
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--mount", choices=["shank", "foot"], default="shank")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--workers", type=int, default=2, help="Dask workers (0: this process)")
    ap.add_argument("--out", default="out/paretic_study")
    args = ap.parse_args(argv)
    from pipeline.mounts import mount_params

    zupt = mount_params(args.mount).zupt  # the mount's default stance update

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from calib.cohort import CohortSpec, run_cohort
    from pipeline.sim import simulate_study, write_sim_study

    out = Path(args.out)
    t0 = time.perf_counter()
    manifest = out / "study" / "manifest.csv"
    if not manifest.is_file():
        sim = simulate_study(
            "cohort",
            seed=args.seed,
            n_subjects=2 * args.subjects,
            n_trials=args.trials,
            mount=args.mount,
        )
        write_sim_study(sim, out / "study", force=True)
    print(
        f"study: {2 * args.subjects} wearers x {args.trials} trials ({args.mount}), "
        f"{time.perf_counter() - t0:.0f} s"
    )
    runs = {}
    for name, shared in (("per_leg", False), ("shared", True)):
        t1 = time.perf_counter()
        spec = CohortSpec({"mocap": 1.0}, shared_threshold=shared, zupt=zupt)
        runs[name] = run_cohort(manifest, spec, out / name, workers=args.workers)
        n_ok = runs[name].groupby("subject")["status"].first().eq("ok").sum()
        print(
            f"{name}: {n_ok} of {2 * args.subjects} wearers fitted, "
            f"{time.perf_counter() - t1:.0f} s"
        )

    legs = _leg_table(runs["per_leg"])
    thr = legs.pivot_table(index="subject", columns="role", values="stationary_threshold_m_s2")
    hemi = (
        thr[["paretic", "non-paretic"]].dropna()
        if {"paretic", "non-paretic"} <= set(thr)
        else pd.DataFrame(columns=["paretic", "non-paretic"])
    )
    healthy = (
        thr[["left", "right"]].dropna()
        if {"left", "right"} <= set(thr)
        else pd.DataFrame(columns=["left", "right"])
    )
    t_hemi = paired(hemi["paretic"].to_numpy(), hemi["non-paretic"].to_numpy())
    t_healthy = paired(healthy["left"].to_numpy(), healthy["right"].to_numpy())

    # errors and left/right bias, per-leg against shared, on wearers fitted both ways
    both = {}
    for name, table in runs.items():
        ok = table[table["status"] == "ok"]
        both[name] = ok.set_index(["subject", "side"])
    common = both["per_leg"].index.intersection(both["shared"].index)
    err = {}
    for name in runs:
        t = both[name].loc[common]
        err[name] = t
    abs_mean = paired(
        err["per_leg"]["eps_mean_mm_after"].abs().to_numpy(),
        err["shared"]["eps_mean_mm_after"].abs().to_numpy(),
    )
    sd = paired(
        err["per_leg"]["eps_sd_mm_after"].to_numpy(), err["shared"]["eps_sd_mm_after"].to_numpy()
    )

    def lr_bias(t: pd.DataFrame) -> pd.Series:
        e = t["eps_mean_mm_after"].unstack("side")
        return (e["left"] - e["right"]).dropna()

    bias = {n: lr_bias(err[n]) for n in runs}
    bsub = bias["per_leg"].index.intersection(bias["shared"].index)
    bias_cmp = paired(
        bias["per_leg"].loc[bsub].abs().to_numpy(), bias["shared"].loc[bsub].abs().to_numpy()
    )

    def by_group(name: str) -> pd.DataFrame:
        t = err[name].reset_index()
        t = t.assign(abs_eps_mean_mm=t["eps_mean_mm_after"].abs())
        return t.groupby("group")[["abs_eps_mean_mm", "eps_sd_mm_after"]].mean()

    fig, ax = plt.subplots(1, 3, figsize=(13, 4.2))
    for _, r in hemi.iterrows():
        ax[0].plot([0, 1], [r["non-paretic"], r["paretic"]], "-o", color="tab:red", alpha=0.5)
    for _, r in healthy.iterrows():
        ax[0].plot([2, 3], [r["left"], r["right"]], "-o", color="tab:blue", alpha=0.5)
    ax[0].set_xticks([0, 1, 2, 3], ["non-paretic", "paretic", "healthy L", "healthy R"])
    ax[0].set_ylabel("fitted stance threshold (m/s²)")
    ax[0].set_title(f"per-leg thresholds (d_z = {t_hemi['d_z']:.2f})")
    for k, name in enumerate(("shared", "per_leg")):
        v = err[name]["eps_mean_mm_after"].abs()
        ax[1].scatter(
            np.full(v.size, k) + np.random.default_rng(k).uniform(-0.1, 0.1, v.size), v, s=12
        )
    ax[1].set_xticks([0, 1], ["shared", "per leg"])
    ax[1].set_ylabel("|mean stride error| after fit (mm), per leg")
    b_sh, b_pl = bias["shared"].loc[bsub].abs(), bias["per_leg"].loc[bsub].abs()
    ax[2].scatter(b_sh, b_pl, s=14)
    lim = float(max(b_sh.max(), b_pl.max(), 1.0)) if len(bsub) else 1.0
    ax[2].plot([0, lim], [0, lim], "k--", lw=0.8)
    ax[2].set_xlabel("|left - right bias|, shared threshold (mm)")
    ax[2].set_ylabel("per-leg thresholds (mm)")
    fig.tight_layout()
    fig.savefig(out / "thresholds.png", dpi=120)

    lines = [
        "# Paretic versus non-paretic stance thresholds",
        "",
        f"Simulated cohort: {args.subjects} hemiparetic and {args.subjects} healthy wearers, "
        f"{args.trials} trials each, {args.mount}-mounted bracelets (seed {args.seed}); each "
        f"wearer calibrated against mocap (zupt {zupt}) with per-leg thresholds and with one "
        "shared threshold. Errors are IMU minus mocap horizontal stride length on the "
        "fitted trials (in-sample).",
        "",
        "## Fitted thresholds (per-leg fit)",
        "",
        f"- hemiparetic, paretic minus non-paretic: {_fmt(t_hemi)}",
        f"- healthy control, left minus right: {_fmt(t_healthy)}",
        f"- thresholds with a standard error (determined by the data): "
        f"{int(legs['stationary_threshold_m_s2_se'].notna().sum())} of {len(legs)} legs; "
        f"median SE {legs['stationary_threshold_m_s2_se'].median():.3g} m/s²",
        "- thresholds that sit at an edge of the cost (the fit's note; per role, of the "
        "legs judged, that is with a determined threshold): "
        + (
            ", ".join(
                f"{role} {int(g['threshold_edge'].isin(['above', 'below']).sum())} of "
                f"{int((g['threshold_edge'] != 'not judged').sum())}"
                for role, g in legs.groupby("role")
            )
            or "no legs fitted"
        ),
        f"- mean threshold (m/s²): paretic {hemi['paretic'].mean():.3f}, non-paretic "
        f"{hemi['non-paretic'].mean():.3f}, healthy {healthy.stack().mean():.3f}",
        "",
        "## Per-leg against shared thresholds",
        "",
        f"- |mean error| per leg, per-leg minus shared (mm): {_fmt(abs_mean)}",
        f"- error SD per leg, per-leg minus shared (mm): {_fmt(sd)}",
        f"- |left - right bias| per wearer, per-leg minus shared (mm): {_fmt(bias_cmp)}",
        "",
        "Mean over legs, per group (mm), per-leg fit:",
        "",
        by_group("per_leg").round(2).to_markdown()
        if _has_tabulate()
        else by_group("per_leg").round(2).to_string(),
        "",
        "Shared threshold:",
        "",
        by_group("shared").round(2).to_markdown()
        if _has_tabulate()
        else by_group("shared").round(2).to_string(),
        "",
        "Wearers whose fit failed (status):",
        "",
    ]
    for name, table in runs.items():
        bad = table[table["status"] != "ok"].groupby("subject")["status"].first()
        lines += [f"- {name} {s}: {msg}" for s, msg in bad.items()] or [f"- {name}: none"]
    lines += [
        "",
        "![thresholds](thresholds.png)",
        "",
        f"Total time {time.perf_counter() - t0:.0f} s.",
    ]
    text = "\n".join(lines) + "\n"
    (out / "report.md").write_text(text, encoding="utf-8")
    print(text)
    return 0


def _has_tabulate() -> bool:
    import importlib.util

    return importlib.util.find_spec("tabulate") is not None


if __name__ == "__main__":
    raise SystemExit(main())
