"""Calibrating a study: from trials and objectives to a fitted calibration file.

What is fitted
--------------
Device values (effective rate, scale) belong to a device id; stance thresholds to a
wearer's leg (``subject``, ``side``), or one per subject with ``shared_threshold``.
A device's ``scale`` is the stride-length correction the fit finds for it: it multiplies
the positions, so it takes up the accelerometer's gain together with the algorithm's
length bias on the wearers it was fitted on (device plus algorithm), and is not the
accelerometer's scale factor. Which of them the chosen objectives can determine:

============ =========== ===================== ===================================
objective    thresholds  effective rates       scales
============ =========== ===================== ===================================
mocap        yes         yes (durations)       yes
endpoint     no          no                    left/right ratio only
loop         yes         yes (turning angle)   no (a closure is scale-free)
distance     yes         no                    yes
timestamps   no          yes (prior)           no
============ =========== ===================== ===================================

With the mocap objective and the pivot-aware stance update (shank), the pivot radius (how
high the bracelets sit above the ankles) is fitted per wearer too, relative to one anchor
wearer among those who share devices: a radius that is off biases stride lengths by the
wearer's stance rotation (1 cm: +0.4 % for a simulated healthy gait, +0.8 % for a
hemiparetic one), which one scale per device cannot absorb for both. Where no device was
worn by two wearers it is not fitted (``fit_pivot_radius=False`` turns it off).

A value no chosen objective can determine stays at its start (nominal rate, or the rate
from the time stamps; scale 1; the seed's threshold) and is written with ``se: null``
and the reason. When scales are fitted but no objective fixes absolute scale (endpoint
without mocap or distance), one device, the *anchor* (``anchor``; by default the device
on the left leg), keeps scale 1 and the file says so.

The fit runs in rounds: the twin's structure (contacts, first rest) is fixed at the
current values, the parameters are fitted, the structure is rebuilt at the result by the
runtime, and so on until the contacts no longer change (at most ``max_rounds``; a round
that took the thresholds back to their priors is followed by one that fits the other
values again, the thresholds held, and does not count). The
runtime runs once per leg for each set of values tried; its result fixes the structure,
gives the mocap targets and, at the final values, the parity check. A fit whose last
solve did not converge (:func:`calib.fit.convergence`: a Gauss-Newton step from its
result would still take more than :data:`calib.fit.CONVERGED_GAIN` of the cost) is an
error, and no file is written. (On the rebuilt structure the values are not exactly
stationary: its first rest, which the twin holds fixed, moves by whole samples with the
threshold; measured on a simulated pair, a Gauss-Newton step there would take 0.2-0.7 %
of the cost, and further rounds do not settle it.) The reported stride lengths are the
twin's at the hard limit on the final structure, which the runtime reproduces (checked,
and recorded as ``parity_max_mm``).

Each round anneals the stance temperature over :data:`calib.fit.DEFAULT_TEMPERATURES`.
When that ends with a threshold at its bound (the spurious basin of tiny thresholds that a
soft start can fall into), the fit is run once more over
:data:`calib.fit.FALLBACK_TEMPERATURES`, which starts harder; its result is kept if no
value ends at a bound (a note says so), else the first error stands.

Modules, one job each: :mod:`.spec` (what is asked and what comes back, ``--objective``
parsing), :mod:`.params` (which values are fitted and shared), :mod:`.targets` (what the
objectives compare with), :mod:`.structure` (the runtime pass per leg, the twin's batch,
the first problem), :mod:`.rounds` (the rounds, fallback and final checks), :mod:`.export`
(the calibration file), :mod:`.holdout` (the held-out check: k-fold by trial, each fold
warm-started from the fit on all trials and judged by the runtime on the trials it did not
see).
"""

from .export import to_calibration
from .params import leg_params as _leg_params  # noqa: F401 - benchmarks/run.py imports it
from .rounds import calibrate
from .spec import Calibrated, CalibrationSpec, LegInput, parse_objectives
from .structure import initial_problem

__all__ = [
    "CalibrationSpec",
    "LegInput",
    "Calibrated",
    "calibrate",
    "initial_problem",
    "to_calibration",
    "parse_objectives",
]
