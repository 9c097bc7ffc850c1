"""``memory``: peak allocation of the runtime on a one-hour recording of one leg."""

from __future__ import annotations

import tracemalloc

import numpy as np
from bench_common import FS, long_recording


def run():
    from pipeline.params import LegParams
    from pipeline.process import process_leg

    left, _, what = long_recording(60)
    acc, gyr = np.ascontiguousarray(left[:, :3]), np.ascontiguousarray(left[:, 3:])
    raw = acc.nbytes + gyr.nbytes
    process_leg(acc[:5000], gyr[:5000], FS, LegParams())  # compile outside the measurement
    tracemalloc.start()
    process_leg(acc, gyr, FS, LegParams())
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(
        f"[memory] one-hour recording, one leg ({acc.shape[0]} samples, raw arrays "
        f"{raw / 1e6:.0f} MB): peak allocation {peak / 1e6:.0f} MB = {peak / raw:.1f} x raw"
    )
