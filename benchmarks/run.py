"""``make bench``: throughput and memory of gaitcal, with peers measured in the same run.

Each section prints its numbers; nothing here is a test. Run one section with
``python benchmarks/run.py pipeline`` (sections: pipeline, command, memory, twin, fit,
calibrate, cohort; ``batching`` runs inside cohort, in a process of one XLA thread). Section
``NAME`` is ``benchmarks/bench_NAME.py``'s ``run()``; what they share is in
``bench_common.py``.
"""

from __future__ import annotations

import os

# one core for the in-process figures: BLAS and XLA single-threaded, set before any
# section imports numpy
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import importlib  # noqa: E402
import sys  # noqa: E402

#: section name -> its module (imported when the section runs)
SECTIONS = {
    "pipeline": "bench_pipeline",
    "command": "bench_command",
    "memory": "bench_memory",
    "twin": "bench_twin",
    "fit": "bench_fit",
    "calibrate": "bench_calibrate",
    "cohort": "bench_cohort",
    "batching": "bench_batching",
}
#: run by ``make bench`` without arguments (batching runs inside cohort, one thread)
DEFAULT = ("pipeline", "command", "memory", "twin", "fit", "calibrate", "cohort")


def main(argv: list[str]) -> None:
    from calib._jax import enable_x64

    enable_x64()  # the twin and the fitter run in float64
    names = argv or list(DEFAULT)
    for name in names:
        importlib.import_module(SECTIONS[name]).run()


if __name__ == "__main__":
    main(sys.argv[1:])
