"""``pipeline``: samples per second of the runtime on a 10-minute recording (Mahony and
VQF orientation), with imufusion's AHRS loop measured in the same run."""

from __future__ import annotations

import numpy as np
from bench_common import FS, best_time, long_recording


def run():
    from pipeline.params import LegParams
    from pipeline.process import process_leg

    left, right, what = long_recording(10)
    n = left.shape[0] + right.shape[0]
    print(f"[pipeline] both legs of a 10-minute {FS:g} Hz recording ({what}): {n} samples")
    p = LegParams()

    def both_legs():
        for leg in (left, right):
            process_leg(leg[:, :3], leg[:, 3:], FS, p)

    t = best_time(both_legs)
    print(f"  gaitcal pipeline (mahony): {n / t / 1e6:.2f} M samples/s ({t * 1e3:.0f} ms)")
    pv = LegParams(ahrs="vqf")
    t = best_time(
        lambda: [process_leg(x[:, :3], x[:, 3:], FS, pv) for x in (left, right)], repeat=3
    )
    print(f"  gaitcal pipeline (vqf):    {n / t / 1e6:.2f} M samples/s ({t * 1e3:.0f} ms)")
    try:
        import imufusion
    except ImportError:
        print("  imufusion: not installed")
    else:
        m = 60 * int(FS)  # one minute of samples is enough for a per-sample rate
        gyr_deg = np.rad2deg(left[:m, 3:])
        acc_g = left[:m, :3] / 9.80665

        def fusion():
            ahrs = imufusion.Ahrs()
            ahrs.set_sample_period(1.0 / FS)
            for k in range(m):
                ahrs.update_no_magnetometer(gyr_deg[k], acc_g[k])

        t = best_time(fusion, repeat=3)
        print(
            f"  imufusion AHRS loop alone (C, called per sample from Python): "
            f"{m / t / 1e6:.2f} M samples/s"
        )
    try:
        import gaitmap  # noqa: F401
    except ImportError:
        print(
            "  gaitmap trajectory pipeline: not installed here (not a dependency); "
            "the issue quotes about 0.06 M samples/s"
        )
