"""``cohort`` (issue 7): ``gaitcal cohort`` subjects per second on one and two workers,
then the ``batching`` section in a process of one XLA thread."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def run():
    """``gaitcal cohort`` on simulated shank subjects with six trials each (mocap
    objective, per-leg thresholds, pivot stance update).

    ``GAITCAL_BENCH_COHORT_SUBJECTS`` sets the cohort size (default 200, the issue's
    goal; a smaller one gives a quicker, extrapolated figure, marked as such). The same
    cohort is fitted on a LocalCluster of one and of two single-threaded workers, with a
    warm persistent compilation cache (a first pass fills it), so the figures are fitting
    throughput, not compile time. Batching across subjects: ``bench_batching.py``, in a
    process of one XLA thread.
    """
    import json
    import shutil

    from calib.cohort import CohortSpec, run_cohort
    from pipeline.sim import simulate_study, write_sim_study

    n = int(os.environ.get("GAITCAL_BENCH_COHORT_SUBJECTS", "200"))
    trials = int(os.environ.get("GAITCAL_BENCH_COHORT_TRIALS", "6"))
    tmp = Path(tempfile.mkdtemp(prefix="gaitcal-bench-cohort-"))
    cache = tmp / "jax-cache"
    try:
        sim = simulate_study("cohort", seed=11, n_subjects=n, n_trials=trials, mount="shank")
        manifest = write_sim_study(sim, tmp / "study")
        load = os.getloadavg()[0]
        print(
            f"[cohort] {n} subjects x {trials} trials (shank, mocap objective, per-leg "
            f"thresholds); {os.cpu_count()} CPUs, load average {load:.1f} at the start"
        )
        spec = CohortSpec({"mocap": 1.0}, zupt="pivot")
        t0 = time.perf_counter()
        run_cohort(manifest, spec, tmp / "warm", workers=2, progress=False, jax_cache=str(cache))
        print(
            f"  first pass (fills the compilation cache), 2 workers: "
            f"{time.perf_counter() - t0:.0f} s"
        )
        rate = {}
        for w in (1, 2):
            t0 = time.perf_counter()
            table = run_cohort(
                manifest, spec, tmp / f"w{w}", workers=w, progress=False, jax_cache=str(cache)
            )
            wall = time.perf_counter() - t0
            rate[w] = n / wall
            fit = [
                json.loads(p.read_text()).get("wall_s", np.nan)
                for p in (tmp / f"w{w}" / "subjects").glob("*.json")
            ]
            ok = int(table.groupby("subject")["status"].first().eq("ok").sum())
            print(
                f"  {w} worker(s): {wall:.0f} s for {n} subjects ({ok} fitted), "
                f"{rate[w]:.3f} subjects/s; per subject median {np.nanmedian(fit):.1f} s"
            )
        print(f"  two workers / one worker: {rate[2] / rate[1]:.2f}x (goal 1.7x)")
        eta = 200 / rate[2]
        tag = "" if n >= 200 else f" (extrapolated from {n} subjects)"
        print(f"  200 subjects on two workers: {eta / 60:.1f} min{tag} (goal under 10 min)")
        load = os.getloadavg()[0]
        print(f"  load average {load:.1f} at the end (other work on the machine slows both)")

        # batching across subjects: in a process of its own with one XLA thread, as a worker
        from calib.cohort import worker_env

        subprocess.run(
            [sys.executable, str(Path(__file__).with_name("run.py")), "batching"],
            check=True,
            env={**os.environ, **worker_env(None)},
        )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
