"""``calibrate``: the cold wall time of ``gaitcal calibrate`` on the demo's pair (issue
18's goal: at most 60 s on two cores): the ``paper`` preset as ``gaitcal demo`` simulates
it (seed 0, shank, four trials per wearer), fitted on its fitting trials T01 and T02 (two
wearers, two legs, one bracelet pair) against the mocap, each run a fresh process: first
with an empty compilation cache (the twin and the solver compile: a machine's first
calibration), then again with the cache that run left (``calib._jax``: later processes load
the compiled functions), without and with the held-out check."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run():
    from pipeline.sim import simulate_study, write_sim_study

    exe = Path(sys.executable).with_name("gaitcal")
    with tempfile.TemporaryDirectory() as tmp:
        sim = simulate_study("paper", seed=0, mount="shank", n_trials=4)
        manifest = write_sim_study(sim, Path(tmp) / "study")
        env = dict(os.environ, GAITCAL_JAX_CACHE=str(Path(tmp) / "jax-cache"))
        env.pop("JAX_COMPILATION_CACHE_DIR", None)
        for label, extra in (
            ("empty compilation cache, without the held-out check", ["--no-holdout"]),
            ("compilation cache of the run before, without the held-out check", ["--no-holdout"]),
            ("compilation cache of the runs before, with the held-out check", []),
        ):
            out = Path(tmp) / "cal.json"
            argv = [str(exe), "calibrate", str(manifest), "--trials", "T01,T02"]
            argv += ["--objective", "mocap", "--out", str(out), "--force", *extra]
            t0 = time.perf_counter()
            res = subprocess.run(argv, capture_output=True, text=True, env=env)
            wall = time.perf_counter() - t0
            last = (res.stderr.strip().splitlines() or [""])[-1] if res.returncode else ""
            print(
                f"[calibrate] gaitcal calibrate of the demo pair (paper seed 0, shank, T01 and "
                f"T02 of 2 wearers, mocap), cold, {label}: {wall:.0f} s, exit {res.returncode}"
                + (f" ({last})" if last else "")
                + " (goal: 60 s on two cores)"
            )
