"""``command``: the whole ``gaitcal process`` command on canonical CSV files of 10 to 60
minutes, CSV parsing and the summary's writing included, start-up apart.

The command runs in this process (``calib.cli.main``, what the ``gaitcal`` script calls),
best of five after a warm-up, so the figure is the slope of the times against size without
the noise of starting an interpreter each time; the start-up (interpreter, imports, the
compiled functions' cache) is measured on its own, as a separate ``gaitcal`` process on the
smallest file minus that file's in-process time.
"""

from __future__ import annotations

import contextlib
import io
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


def _argv(path: Path, out: Path) -> list[str]:
    return ["process", str(path), "--fs", str(FS), "--out", str(out), "--force"]


def _in_process(argv: list[str], repeat: int = 5) -> float:
    """Fastest of ``repeat`` in-process runs of the command (after one warm-up), console
    output discarded."""
    from calib.cli import main

    best = np.inf
    for k in range(repeat + 1):
        sink = io.StringIO()
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
            rc = main(argv)
        if rc not in (0, None):
            raise RuntimeError(f"gaitcal {' '.join(argv)} exited {rc}: {sink.getvalue()}")
        if k:
            best = min(best, time.perf_counter() - t0)
    return best


def _as_process(argv: list[str], repeat: int = 3) -> float:
    exe = Path(sys.executable).with_name("gaitcal")
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([str(exe), *argv], check=True, capture_output=True)
        best = min(best, time.perf_counter() - t0)
    return best


def run():
    sizes_min = (10, 25, 40, 60)
    left, _, what = long_recording(max(sizes_min))
    print(f"[command] recording: {what}")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "s.csv"
        ns, best_s = [], []
        first = None
        for minutes in sizes_min:
            n = int(minutes * 60 * FS)
            path = Path(tmp) / f"walk_{minutes}min.csv"
            _write_canonical(path, left[:n])
            best = _in_process(_argv(path, out))
            mb = path.stat().st_size / 1e6
            if first is None:
                first = (path, best)
            else:
                path.unlink()
            ns.append(n)
            best_s.append(best)
            print(
                f"[command] gaitcal process on {minutes} min ({n} samples, {mb:.0f} MB): "
                f"{best:.3f} s (best of 5, in process)"
            )
        slope, _ = np.polyfit(np.asarray(ns, float), np.asarray(best_s), 1)
        whole = _as_process(_argv(first[0], out))
        print(
            f"[command] whole command, CSV parsing included, start-up excluded (slope of the "
            f"best times against size, {len(ns)} sizes): {1 / slope / 1e6:.2f} M samples/s; "
            f"60 min in {best_s[-1]:.2f} s ({ns[-1] / best_s[-1] / 1e6:.2f} M samples/s "
            f"overall)"
        )
        print(
            f"[command] start-up of a gaitcal process (interpreter, imports, cached compiled "
            f"functions): {whole - first[1]:.2f} s ({sizes_min[0]} min file: {whole:.2f} s as a "
            f"process, best of 3)"
        )
