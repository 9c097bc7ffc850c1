"""What the benchmark sections share: the recording they time, and a best-of timer."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
FS = 256.0


def best_time(fn, repeat=5):
    """Seconds of the fastest of ``repeat`` calls of ``fn()``, after one warm-up call."""
    fn()  # warm-up (numba compile or cache load)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def long_recording(minutes: float, seed: int = 0):
    """A long shank-like walk at 256 Hz: simulated trials joined end to end (each starts
    and ends at rest), or the real x-IMU straight walk tiled when the simulator is absent."""
    n_target = int(minutes * 60 * FS)
    try:
        from pipeline.sim import simulate_study

        sim = simulate_study("cohort", seed=seed, n_subjects=2, n_trials=2, noise=True)
        legs = {"left": [], "right": []}
        for t in sim.study.trials:
            for side in ("left", "right"):
                rec = t.leg(side)
                legs[side].append(np.hstack([rec.acc_m_s2, rec.gyr_rad_s]))
        out = {}
        for side, blocks in legs.items():
            block = np.vstack(blocks)
            reps = int(np.ceil(n_target / block.shape[0]))
            out[side] = np.tile(block, (reps, 1))[:n_target]
        return out["left"], out["right"], "simulated shank walks, joined"
    except ImportError:
        import pandas as pd

        df = pd.read_csv(SHARED / "ximu-gait-tracking" / "straightLine_CalInertialAndMag.csv")
        block = np.hstack(
            [
                df.iloc[int(6 * FS) : int(26 * FS), 4:7].to_numpy() * 9.80665,
                np.deg2rad(df.iloc[int(6 * FS) : int(26 * FS), 1:4].to_numpy()),
            ]
        )
        reps = int(np.ceil(n_target / block.shape[0]))
        rec = np.tile(block, (reps, 1))[:n_target]
        return rec, rec.copy(), "real x-IMU straight walk (6-26 s), tiled"
