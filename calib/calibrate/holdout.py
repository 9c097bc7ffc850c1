"""The held-out check of a calibration: k-fold by trial, each fold fitted on the other
trials and judged by the runtime on the trials it did not see.

Folds
-----
Every wearer with two or more trials that have mocap is held out: its trials, in the
study's order, go to folds ``0, 1, ..., K-1, 0, ...``, so each fold holds out at most
``ceil(n/K)`` of a wearer's ``n`` trials and fits on the rest (all the trials of the
other folds, of every wearer, plus the trials without mocap and the wearers with a single
trial, which are never held out). ``K`` defaults to a wearer's largest number of trials,
at most :data:`DEFAULT_FOLDS` (leave one trial out on small studies).

Each fold is fitted as the calibration was (:func:`~calib.calibrate.calibrate`, the same
spec), warm-started from the fit on all trials and padded to its shapes so that the folds
share the compiled functions. The exported calibration remains the fit on all trials; the
folds only judge it.

Agreement
---------
On the held-out trials only, per wearer leg, the runtime against the mocap exactly as
``gaitcal evaluate`` computes it (:func:`pipeline.agreement.evaluate.evaluate_study`,
included strides): *before*, the settings the fit started from (the mount's defaults, the
recording's rate); *after*, each held-out trial processed with the calibration of the fold
that did not see it. Per leg, eps = IMU minus mocap, in % of the mocap stride:

- the mean is worse when ``|mean_after| - |mean_before|`` exceeds both ``2
  sqrt(sd_after^2/n_after + sd_before^2/n_before)`` and :data:`MIN_WORSE_PCT` (0.5 %);
- the RMS is worse when ``rms_after - rms_before`` exceeds both ``2
  sqrt(rms_after^2/(2 n_after) + rms_before^2/(2 n_before))`` (the standard error of an
  RMS of ``n`` strides is about ``rms/sqrt(2n)``) and :data:`MIN_WORSE_PCT`;
- a leg with held-out strides before and none the runtime trusts after is worse.

Two standard errors of the difference, taking before and after as independent samples
(they are mostly the same strides, so the noise is over- rather than under-stated): a
calibration is refused only where the held-out strides show it worse beyond what their
number can tell, and by more than the accuracy asked of a calibration (on the simulator's
consistent strides 2 SE can be 0.1 %: a held-out mean of +0.11 % that became +0.22 % was
refused before that floor). A leg with fewer than 2 included strides before is not judged.

A fold whose fit fails (it does not converge, a value runs to its bound, too few strides)
leaves the legs it held out unjudged by it: the calibration could not be reproduced
without those trials, so nothing vouches for it there. Such a leg is *unreproduced*
(verdict ``"fold failed"``, with the fold's error), and the check fails as for a worse
leg: a calibration that the data could not check where it could have been checked is not
written silently (``--force`` writes it, and the file records the folds that failed).

The check *fails* where any leg is worse or unreproduced; it is *passed* where at least
one leg was judged and none is worse or unreproduced; else (one trial per wearer, no
mocap, too few strides) it was *not checked*, with the reason.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from pipeline.agreement.stats import agreement
from pipeline.errors import GaitcalError
from pipeline.types import Study, Trial

from .rounds import STRIDE_SE_TOL_PCT
from .spec import Calibrated

__all__ = ["DEFAULT_FOLDS", "HoldoutCheck", "LegCheck", "holdout_check", "make_folds"]

#: Folds at most by default (a wearer's trials beyond it share folds).
DEFAULT_FOLDS = 5

#: A held-out error that grows by less than this (% of stride) is not worse, however
#: consistent the strides: the accuracy asked of a calibration
#: (:data:`calib.calibrate.rounds.STRIDE_SE_TOL_PCT`, held-out |mean| <= 0.5 %).
MIN_WORSE_PCT = STRIDE_SE_TOL_PCT

#: The rule, as recorded in the file.
RULE = (
    "per wearer leg, on the held-out strides (eps = IMU - mocap, % of mocap): worse when "
    "|mean_after| - |mean_before| > max(2 sqrt(sd_after^2/n_after + sd_before^2/n_before), "
    f"{MIN_WORSE_PCT:g}), or rms_after - rms_before > max(2 sqrt(rms_after^2/(2 n_after) + "
    f"rms_before^2/(2 n_before)), {MIN_WORSE_PCT:g}), or no trusted held-out stride after; "
    "legs with fewer than 2 strides before are not judged"
)


@dataclass(frozen=True)
class LegCheck:
    """The held-out agreement of one wearer leg, before and after (``*_pct`` in % of the
    mocap stride, ``*_mm`` in mm; NaN where there are too few strides)."""

    subject: str
    side: str
    trials: tuple[str, ...]
    n_before: int
    mean_mm_before: float
    mean_pct_before: float
    sd_mm_before: float
    sd_pct_before: float
    rms_pct_before: float
    n_after: int
    mean_mm_after: float
    mean_pct_after: float
    sd_mm_after: float
    sd_pct_after: float
    rms_pct_after: float
    verdict: str
    """``"ok"``, ``"worse"``, ``"fold failed"`` or ``"not judged"``."""
    why: str
    """What made it worse, or why it was not judged; empty where ok."""

    def describe(self) -> str:
        """``S01 left: mean -1.2 -> +2.5 %, SD 1.0 -> 3.1 %, RMS 1.5 -> 4.0 % (N 14 -> 14)``."""
        return (
            f"{self.subject} {self.side}: held-out mean {self.mean_pct_before:+.2f} -> "
            f"{self.mean_pct_after:+.2f} %, SD {self.sd_pct_before:.2f} -> "
            f"{self.sd_pct_after:.2f} %, RMS {self.rms_pct_before:.2f} -> "
            f"{self.rms_pct_after:.2f} % (N {self.n_before} -> {self.n_after})"
        )

    def to_json(self) -> dict:
        def num(v):
            return float(v) if np.isfinite(v) else None

        out = {"subject": self.subject, "side": self.side, "trials": list(self.trials)}
        for when in ("before", "after"):
            out[when] = {
                "n_strides": getattr(self, f"n_{when}"),
                "eps_mean_mm": num(getattr(self, f"mean_mm_{when}")),
                "eps_mean_pct": num(getattr(self, f"mean_pct_{when}")),
                "eps_sd_mm": num(getattr(self, f"sd_mm_{when}")),
                "eps_sd_pct": num(getattr(self, f"sd_pct_{when}")),
                "eps_rms_pct": num(getattr(self, f"rms_pct_{when}")),
            }
        out["verdict"] = self.verdict
        if self.why:
            out["why"] = self.why
        return out


@dataclass(frozen=True)
class HoldoutCheck:
    """The held-out check of a calibration (see the module docstring)."""

    status: str
    """``"passed"``, ``"failed"`` or ``"not checked"``."""
    reason: str
    """Why it was not checked, or what failed; empty where passed."""
    folds: tuple[tuple[str, ...], ...] = ()
    """Per fold, the held-out trials (``subject/trial``)."""
    legs: tuple[LegCheck, ...] = ()
    notes: tuple[str, ...] = ()
    """Per fold, what happened (a fit that failed, values kept at priors)."""
    wall_s: float = 0.0

    def to_json(self) -> dict:
        """The file's ``provenance.holdout``."""
        return {
            "status": self.status,
            "reason": self.reason,
            "rule": RULE,
            "folds": [list(f) for f in self.folds],
            "legs": [leg.to_json() for leg in self.legs],
            "notes": list(self.notes),
            "wall_s": round(self.wall_s, 1),
        }

    def table(self) -> pd.DataFrame:
        """One row per wearer leg: N, mean and SD (mm, %) before and after, verdict."""
        rows = [
            {
                "subject": g.subject,
                "side": g.side,
                "n_before": g.n_before,
                "mean_mm_before": g.mean_mm_before,
                "mean_pct_before": g.mean_pct_before,
                "sd_mm_before": g.sd_mm_before,
                "sd_pct_before": g.sd_pct_before,
                "n_after": g.n_after,
                "mean_mm_after": g.mean_mm_after,
                "mean_pct_after": g.mean_pct_after,
                "sd_mm_after": g.sd_mm_after,
                "sd_pct_after": g.sd_pct_after,
                "verdict": g.verdict,
            }
            for g in self.legs
        ]
        return pd.DataFrame(rows)


def _has_mocap(t: Trial) -> bool:
    return t.mocap is not None and bool(t.mocap_links)


def make_folds(trials: tuple[Trial, ...], folds: int | None = None) -> list[list[int]]:
    """Per fold, the indices into ``trials`` it holds out (see the module docstring);
    empty where no wearer has two trials with mocap."""
    by_subject: dict[str, list[int]] = {}
    for i, t in enumerate(trials):
        if _has_mocap(t):
            by_subject.setdefault(t.subject, []).append(i)
    held = {s: ix for s, ix in by_subject.items() if len(ix) >= 2}
    if not held:
        return []
    k = folds if folds is not None else min(DEFAULT_FOLDS, max(len(ix) for ix in held.values()))
    out: list[list[int]] = [[] for _ in range(k)]
    for ix in held.values():
        for j, i in enumerate(ix):
            out[j % k].append(i)
    return [sorted(f) for f in out if f]


def _leg_errors(strides: pd.DataFrame, length: str) -> dict[tuple[str, str], tuple]:
    """Per (subject, side), the included strides' IMU and mocap lengths (m)."""
    col = "length_m" if length == "3d" else "length_horizontal_m"
    df = strides[strides["included"].astype(bool)]
    out = {}
    for (subject, side), g in df.groupby(["subject", "side"], sort=False):
        out[(str(subject), str(side))] = (
            g[col].to_numpy(float),
            g["ref_length_m"].to_numpy(float),
        )
    return out


def stride_stats(imu_m: np.ndarray, ref_m: np.ndarray) -> tuple:
    """``(n, mean_mm, mean_pct, sd_mm, sd_pct, rms_pct)`` of IMU minus reference strides
    (m): what :func:`judge` compares."""
    a = agreement(imu_m, ref_m)
    eps_pct = 100.0 * (imu_m - ref_m) / ref_m
    rms = float(np.sqrt(np.mean(eps_pct**2))) if eps_pct.size else float("nan")
    return a.n, a.eps_mean_mm, a.eps_mean_pct, a.eps_sd_mm, a.eps_sd_pct, rms


def judge(before: tuple, after: tuple) -> tuple[str, str]:
    """The verdict on one leg (:data:`RULE`) from the :func:`stride_stats` tuples before and after:
    ``("ok" | "worse" | "not judged", why)``."""
    nb, _, mb, _, sb, rb = before
    na, _, ma, _, sa, ra = after
    if nb < 2:
        return "not judged", f"{nb} held-out stride(s) before: too few to judge"
    if na == 0:
        return "worse", "no held-out stride that the runtime trusts after the calibration"
    if na < 2:
        return "worse", f"only {na} held-out stride the runtime trusts after the calibration"
    why = []
    tol_mean = max(2.0 * np.sqrt(sa**2 / na + sb**2 / nb), MIN_WORSE_PCT)
    if abs(ma) - abs(mb) > tol_mean:
        why.append(f"|mean| {abs(mb):.2f} -> {abs(ma):.2f} % (by more than {tol_mean:.2f} %)")
    tol_rms = max(2.0 * np.sqrt(ra**2 / (2 * na) + rb**2 / (2 * nb)), MIN_WORSE_PCT)
    if ra - rb > tol_rms:
        why.append(f"RMS {rb:.2f} -> {ra:.2f} % (by more than {tol_rms:.2f} %)")
    return ("worse", "; ".join(why)) if why else ("ok", "")


def holdout_check(
    study: Study,
    cal: Calibrated,
    *,
    folds: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> HoldoutCheck:
    """Judge a calibration on trials it did not see (see the module docstring).

    Parameters
    ----------
    study:
        The trials the calibration ``cal`` was fitted on.
    cal:
        The fit on all trials (:func:`~calib.calibrate.calibrate`): each fold is fitted
        with its spec, starts from its values and pads to its shapes.
    folds:
        Number of folds (at least 2); default the largest number of trials of a wearer,
        at most :data:`DEFAULT_FOLDS`.
    progress:
        Called with a line per fold (start and end).

    Returns
    -------
    HoldoutCheck
        Its ``status`` says whether the calibration may be written (``"failed"``: not
        without ``--force``).
    """
    from pipeline.agreement.evaluate import evaluate_study

    from .export import to_calibration
    from .rounds import calibrate

    t0 = time.perf_counter()
    say = progress or (lambda line: None)
    trials = study.trials
    if not any(_has_mocap(t) for t in trials):
        return HoldoutCheck(
            "not checked",
            "no trial has a per-trial reference (mocap) to hold out against, so this "
            "calibration could not be checked on trials it was not fitted to",
        )
    fold_ix = make_folds(trials, folds)
    if not fold_ix:
        return HoldoutCheck(
            "not checked",
            "one trial with mocap per wearer: no trial can be held out, so this calibration "
            "could not be checked on trials it was not fitted to (record two or more)",
        )
    fitted = cal.result
    warm = tuple(
        (p.name, float(v)) for p, v in zip(cal.params, fitted.values, strict=True) if p.free
    )
    fold_spec = replace(cal.spec, warm_start=warm)
    data = fitted.problem.batch.data
    shapes = {
        "n_buffer": int(data.acc_m_s2.shape[1]),
        "n_contacts": int(data.contacts.shape[1]),
        "n_legs": int(data.contacts.shape[0]),
    }
    names = [f"{t.subject}/{t.trial}" for t in trials]
    held_trials = [trials[i] for f in fold_ix for i in f]
    before_ev = evaluate_study(
        Study(tuple(held_trials), study.manifest),
        base=cal.spec.base,
        length=cal.spec.length,
        include_turns=cal.spec.include_turns,
    )
    after_parts: list[pd.DataFrame] = []
    checked: set[tuple[str, str]] = set()  # (subject, trial) whose fold was fitted
    failed: dict[tuple[str, str], str] = {}  # (subject, trial) -> its fold's error
    notes: list[str] = []
    for k, held in enumerate(fold_ix):
        fit_trials = tuple(t for i, t in enumerate(trials) if i not in held)
        held_names = ", ".join(names[i] for i in held)
        say(
            f"held-out check, fold {k + 1}/{len(fold_ix)}: fitting on {len(fit_trials)} trials,"
            f" holding out {held_names} ..."
        )
        tk = time.perf_counter()
        try:
            cal_k = calibrate(Study(fit_trials, study.manifest), fold_spec, **shapes)
            file_k = to_calibration(cal_k, {"holdout_fold": k + 1})
            ev = evaluate_study(
                Study(tuple(trials[i] for i in held), study.manifest),
                calibration=file_k,
                base=cal.spec.base,
                length=cal.spec.length,
                include_turns=cal.spec.include_turns,
            )
        except GaitcalError as exc:
            line = f"fold {k + 1} (holding out {held_names}): not checked: {exc}"
            notes.append(line)
            say(f"  {line}")
            failed |= {(trials[i].subject, trials[i].trial): f"fold {k + 1}: {exc}" for i in held}
            continue
        after_parts.append(ev.strides)
        checked |= {(trials[i].subject, trials[i].trial) for i in held}
        notes += [f"fold {k + 1}: {n}" for n in cal_k.notes if n.startswith("kept at their")]
        say(f"  fold {k + 1} done in {time.perf_counter() - tk:.0f} s")

    def of_checked(strides: pd.DataFrame) -> pd.DataFrame:
        keys = list(zip(strides["subject"].astype(str), strides["trial"].astype(str), strict=True))
        return strides[[k in checked for k in keys]]

    before = _leg_errors(of_checked(before_ev.strides), cal.spec.length)
    after = (
        _leg_errors(pd.concat(after_parts, ignore_index=True), cal.spec.length)
        if after_parts
        else {}
    )
    empty = (np.zeros(0), np.zeros(0))
    legs = []
    for key in dict.fromkeys((t.subject, leg.side) for t in held_trials for leg in t.legs):
        seen = tuple(
            f"{key[0]}/{t.trial}"
            for t in held_trials
            if t.subject == key[0] and (t.subject, t.trial) in checked
        )
        b, a = stride_stats(*before.get(key, empty)), stride_stats(*after.get(key, empty))
        lost = [
            failed[(t.subject, t.trial)]
            for t in held_trials
            if t.subject == key[0]
            and (t.subject, t.trial) in failed
            and any(leg.side == key[1] for leg in t.legs)
        ]
        if lost:
            verdict = "fold failed"
            why = "the fit without its trial(s) failed, so it could not be checked there: " + (
                "; ".join(dict.fromkeys(lost))
            )
        else:
            verdict, why = judge(b, a)
        legs.append(LegCheck(key[0], key[1], seen, *b, *a, verdict, why))
    worse = [g for g in legs if g.verdict in ("worse", "fold failed")]
    judged = [g for g in legs if g.verdict == "ok"]
    folds_t = tuple(tuple(names[i] for i in f) for f in fold_ix)
    wall = time.perf_counter() - t0
    if worse:
        reason = "; ".join(
            f"{g.subject} {g.side}: {g.why}"
            if g.verdict == "fold failed"
            else f"{g.describe()}: {g.why}"
            for g in worse
        )
        return HoldoutCheck("failed", reason, folds_t, tuple(legs), tuple(notes), wall)
    if not judged:
        reason = "no wearer leg could be judged on held-out trials: " + "; ".join(
            f"{g.subject} {g.side}: {g.why}" for g in legs
        )
        return HoldoutCheck("not checked", reason, folds_t, tuple(legs), tuple(notes), wall)
    return HoldoutCheck("passed", "", folds_t, tuple(legs), tuple(notes), wall)
