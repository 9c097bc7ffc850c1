"""How close do fitted stance thresholds sit to an edge, on the fitting and held-out trials?

Simulates a `paper`-preset pair, calibrates it against mocap on the first half of each
subject's trials, then raises each wearer leg's fitted threshold in steps of ``--step``
m/s^2 and runs the runtime (:func:`pipeline.process.process_leg`, with the calibration's
other values) on every trial: the first raise at which the leg takes an extra stance
segment, or changes a stride by more than 3 %, or changes its number of strides, is that
trial's edge. A fitted threshold that sits just below the fitting trials' edge (the fit's
note "sits at an edge of the cost") holds on new recordings only if their edges are no
closer.

    python experiments/threshold_edges.py [--seed S] [--mount shank|foot] [--trials N]
        [--step 0.0025] [--up-to 0.3]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np


def stance_segments(stance: np.ndarray) -> int:
    """Number of stance segments (runs of True), one open at the start included."""
    s = np.asarray(stance, bool).astype(np.int8)
    return int(s[0] + np.count_nonzero(np.diff(s) == 1)) if s.size else 0


def edge(recording, params, step: float, up_to: float, rel: float = 0.03) -> float | None:
    """The smallest raise of ``params``' threshold (a multiple of ``step``, at most
    ``up_to``) at which the runtime takes an extra stance segment, finds another number of
    strides, or changes a stride length by more than ``rel``; None when no raise up to
    ``up_to`` does."""
    from pipeline.process import process_leg

    def run(p):
        out = process_leg(recording.acc_m_s2, recording.gyr_rad_s, p.fs_effective_hz, p)
        return stance_segments(out.stance), out.strides.length_horizontal_m

    n0, l0 = run(params)
    thr = params.stationary_threshold_m_s2
    for k in range(1, int(round(up_to / step)) + 1):
        n, lengths = run(replace(params, stationary_threshold_m_s2=thr + k * step))
        if (
            n > n0
            or lengths.size != l0.size
            or (l0.size and np.max(np.abs(lengths - l0) / np.maximum(l0, 1e-6)) > rel)
        ):
            return k * step
    return None


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mount", choices=["shank", "foot"], default="shank")
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--step", type=float, default=0.0025)
    ap.add_argument("--up-to", type=float, default=0.3)
    args = ap.parse_args(argv)

    from calib.calibrate import CalibrationSpec, calibrate, to_calibration
    from pipeline.mounts import mount_params
    from pipeline.sim import simulate_study
    from pipeline.types import Study

    t0 = time.perf_counter()
    sim = simulate_study("paper", seed=args.seed, mount=args.mount, n_trials=args.trials)
    names = sorted({t.trial for t in sim.study.trials})
    fit_names = names[: len(names) // 2]
    fit = Study(tuple(t for t in sim.study.trials if t.trial in fit_names))
    base = mount_params(args.mount)  # the mount's defaults (pipeline.mounts)
    cal = calibrate(fit, CalibrationSpec({"mocap": 1.0}, base=base))
    calibration = to_calibration(cal, {"experiment": "threshold_edges"})
    print(
        f"paper preset, seed {args.seed}, {args.mount} mount; fitted on {fit_names} "
        f"(* below), the others held out; edge = first raise of the fitted threshold at "
        f"which the runtime takes an extra stance segment, finds another number of strides "
        f"or changes a stride by > 3 % "
        f"(grid {args.step:g} m/s^2, up to {args.up_to:g})"
    )
    for e in cal.edges:
        print(f"  fit: {e.verdict()}")
    nearest = {"fitting": [], "held out": []}
    for subject in sim.study.subjects:
        for side in ("left", "right"):
            cells = []
            thr = None
            for trial in sim.study.trials:
                if trial.subject != subject:
                    continue
                rec = trial.leg(side)
                p, _ = calibration.leg_params(subject=subject, side=side, device=rec.device)
                thr = p.stationary_threshold_m_s2
                d = edge(rec, p, args.step, args.up_to)
                which = "fitting" if trial.trial in fit_names else "held out"
                if d is not None:
                    nearest[which].append(d)
                star = "*" if which == "fitting" else ""
                cells.append(f"{trial.trial}{star} {'none' if d is None else f'+{d:.4f}'}")
            print(f"  {subject} {side:5s} threshold {thr:.4f}: " + ", ".join(cells))
    for which, found in nearest.items():
        print(
            f"nearest edge on the {which} trials: "
            + (f"+{min(found):.4f} m/s^2" if found else f"none up to +{args.up_to:g}")
        )
    print(f"done in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
