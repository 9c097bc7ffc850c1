"""``command``: the whole ``gaitcal process`` command on canonical CSV files of 10 to 60
minutes, CSV parsing included; start-up apart (the slope of the times against size)."""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_common import FS, long_recording


def _write_canonical(path: Path, block: np.ndarray) -> None:
    from pipeline.io import write_canonical_imu
    from pipeline.types import LegRecording

    rec = LegRecording(block[:, :3], block[:, 3:], FS, "left")
    write_canonical_imu(rec, path, force=True)


def run():
    sizes_min = (10, 25, 40, 60)
    left, _, what = long_recording(max(sizes_min))
    exe = Path(sys.executable).with_name("gaitcal")
    with tempfile.TemporaryDirectory() as tmp:
        ns, best_s = [], []
        for minutes in sizes_min:
            n = int(minutes * 60 * FS)
            path = Path(tmp) / f"walk_{minutes}min.csv"
            _write_canonical(path, left[:n])
            best = np.inf
            for _ in range(4):
                t0 = time.perf_counter()
                subprocess.run(
                    [
                        str(exe),
                        "process",
                        str(path),
                        "--fs",
                        str(FS),
                        "--out",
                        str(Path(tmp) / "s.csv"),
                        "--force",
                    ],
                    check=True,
                    capture_output=True,
                )
                best = min(best, time.perf_counter() - t0)
            mb = path.stat().st_size / 1e6
            path.unlink()
            ns.append(n)
            best_s.append(best)
            print(
                f"[command] gaitcal process on {minutes} min ({n} samples, {mb:.0f} MB): "
                f"{best:.2f} s (best of 4)"
            )
        slope, start = np.polyfit(np.asarray(ns, float), np.asarray(best_s), 1)
        print(
            f"[command] whole command, CSV parsing included, start-up excluded (slope of the "
            f"best times against size, {len(ns)} sizes): {1 / slope / 1e6:.2f} M samples/s; "
            f"start-up {start:.2f} s"
        )
