"""Per-leg parameters of the runtime pipeline, with the seed's values as defaults.

The seed (Visi et al. 2017) adopted Madgwick's gait-tracking script: stance when the
high-passed (0.001 Hz), rectified, low-passed (5 Hz) acceleration magnitude is below
0.05 g; a Mahony-type AHRS with gain 1 for the initial convergence, 0.5 in stance and 0
in motion. Three values are fitted by :mod:`calib` and carried by a calibration file:
``stationary_threshold_m_s2`` (per wearer leg), ``fs_effective_hz`` and ``scale`` (per
device). Everything else is a setting with a documented default.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .constants import DEG2RAD, STANDARD_GRAVITY_M_S2
from .errors import InputError

__all__ = ["LegParams", "DEFAULTS", "DEFAULT_THRESHOLD_M_S2"]

#: The seed's stance threshold, 0.05 g.
DEFAULT_THRESHOLD_M_S2 = 0.05 * STANDARD_GRAVITY_M_S2

AHRS_NAMES = ("mahony", "vqf")
EDGE_MODES = ("rest", "matlab", "scipy")
ZUPT_MODES = ("plain", "pivot")
STRIDE_POINTS = ("stance", "contact")


@dataclass(frozen=True)
class LegParams:
    """Settings of the pipeline for one leg.

    Attributes
    ----------
    stationary_threshold_m_s2:
        Stance when the filtered acceleration-magnitude deviation is below this.
    threshold_raise:
        Raise the threshold for a recording whose gait cycles' quietest samples lie
        above it (:func:`pipeline.threshold.raised_threshold`), never lower it. On for
        each mount's defaults (:mod:`pipeline.mounts`); off here, for a threshold given
        explicitly (``--threshold``, a calibration) and for the seed's settings.
    stationary_gyr_rad_s:
        Stance also needs the filtered angular rate (``|omega - bias|``, low-passed as
        the acceleration) below this; ``None``: the acceleration alone (the seed's rule).
        See :func:`pipeline.stance.detect_stance`. Default 80 deg/s, for both mounts:
        measured on the real recordings, the acceleration alone took 100-300 deg/s of
        rotation for stance (a slow pyshoe walk: -25 +- 34 % with it, -6 +- 4 % with the
        gate; the neura shanks' SD 19 % -> 13 %), and the shank's own pivot in stance
        stays under the gate (stance is lost on the neura shanks from about 45 deg/s).
    fs_effective_hz:
        The rate used for every dt and every filter cutoff; ``None`` means "the rate the
        recording's own metadata gives" (see :func:`pipeline.study.resolve_rate`).
    scale:
        Multiplies positions (a device's scale bias).
    hp_cutoff_hz, lp_cutoff_hz:
        Stance filter cutoffs (first-order Butterworth, zero phase). The high-pass runs
        in the ``"matlab"`` and ``"scipy"`` edge modes; ``"rest"`` subtracts the rest
        level instead (:mod:`pipeline.stance`).
    filter_edge:
        ``"rest"`` (default): deviation from the sensor's rest level, low-pass ends
        extended by the rest level;
        ``"matlab"``: odd extension of 3 samples, as MATLAB's ``filtfilt`` for a
        first-order filter (the seed's environment); ``"scipy"``: scipy's default 6.
        See :mod:`pipeline.stance`.
    ahrs:
        ``"mahony"`` (the seed's stance-gated IMU AHRS) or ``"vqf"`` (Laidig and Seel
        2023, 6D, through the ``vqf`` package).
    kp_init, kp_stance, kp_motion:
        Mahony proportional gains: initial convergence, in stance, in motion.
    init_iterations:
        Iterations of the initial convergence on the mean of the first rest (2000 in the
        seed's script).
    init_rest_max_s:
        At most this much of the first rest is averaged (the script's 2 s).
    still_window_s, still_gyr_rad_s, still_acc_m_s2:
        What counts as *still* for the gyroscope bias and the initial attitude
        (:func:`pipeline.stance.detect_still`): a window of ``still_window_s`` in which
        the angular rate stays within ``still_gyr_rad_s`` (RMS over the window, three
        axes together) of the recording's resting rate and ``|a|`` within
        ``still_acc_m_s2`` (mean absolute deviation) of its rest level. The bias is the
        mean rate over every still sample (never over motion; 0, with a warning, where
        nothing is still), the initial attitude the first still run's mean
        acceleration. Defaults: 0.5 s (longer than a foot-flat of walking, so that
        mid-stance rolling is not taken for rest), 2 deg/s (2.5 times the noise of the
        noisiest gyroscope at hand, a third of a weight shift's), 0.05 g.
    zupt:
        ``"plain"`` zero-velocity update, or ``"pivot"``: in stance the shank sensor
        moves on an arc about the ankle, ``v = omega x r`` with ``r`` the ankle-to-sensor
        vector of length ``pivot_radius_m``, opposite to ``pivot_axis`` (the sensor-frame
        direction from the sensor towards the ankle). ``pivot_axis=None`` (default) takes
        it from the standing rest: the shank is upright when standing, so the direction
        towards the ankle is the measured "down", ``-a / |a|`` over the first rest.
        ``pivot_radius_m=None`` ("estimate", the shank mount's default): each bout's
        ankle-to-sensor vector is solved from its own turning stance samples
        (:func:`pipeline.process.estimate_pivot_vector`), falling back to 0.28 m with a
        warning where too few samples turn or the radius is implausible.
    ic_min_interval_s:
        Two initial contacts of one leg are at least this far apart.
    ic_rel_height:
        A jerkage peak counts when it exceeds this fraction of the bout's robust peak
        level (the 99th percentile of jerkage in motion).
    ic_search_s:
        A peak must lie within this time before the onset of a stance period (an
        initial contact starts stance).
    stride_point:
        Where a stride's length is read: ``"stance"`` (default), the positions in the
        zero-velocity runs that follow its two initial contacts, where the foot is
        placed; ``"contact"``, at the contacts themselves (the seed's definition; at a
        heel strike the foot is still moving). See :mod:`pipeline.strides`.
    """

    stationary_threshold_m_s2: float = DEFAULT_THRESHOLD_M_S2
    threshold_raise: bool = False
    stationary_gyr_rad_s: float | None = 80.0 * DEG2RAD
    fs_effective_hz: float | None = None
    scale: float = 1.0
    hp_cutoff_hz: float = 0.001
    lp_cutoff_hz: float = 5.0
    filter_edge: str = "rest"
    ahrs: str = "mahony"
    kp_init: float = 1.0
    kp_stance: float = 0.5
    kp_motion: float = 0.0
    init_iterations: int = 2000
    init_rest_max_s: float = 2.0
    still_window_s: float = 0.5
    still_gyr_rad_s: float = 2.0 * DEG2RAD
    still_acc_m_s2: float = 0.05 * STANDARD_GRAVITY_M_S2
    zupt: str = "plain"
    pivot_radius_m: float | None = 0.28
    pivot_axis: tuple[float, float, float] | None = None
    ic_min_interval_s: float = 0.5
    ic_rel_height: float = 0.1
    ic_search_s: float = 0.35
    stride_point: str = "stance"

    def __post_init__(self) -> None:
        def positive(name: str) -> None:
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"parameter {name} must be a positive number, got {v!r}")

        for name in (
            "stationary_threshold_m_s2",
            "scale",
            "hp_cutoff_hz",
            "lp_cutoff_hz",
            "ic_min_interval_s",
            "ic_rel_height",
            "ic_search_s",
            "init_rest_max_s",
            "still_window_s",
            "still_gyr_rad_s",
            "still_acc_m_s2",
        ):
            positive(name)
        if self.pivot_radius_m is not None:
            positive("pivot_radius_m")
        if self.fs_effective_hz is not None:
            positive("fs_effective_hz")
        if self.stationary_gyr_rad_s is not None:
            positive("stationary_gyr_rad_s")
        if self.ahrs not in AHRS_NAMES:
            raise InputError(f"parameter ahrs must be one of {AHRS_NAMES}, got {self.ahrs!r}")
        if self.filter_edge not in EDGE_MODES:
            raise InputError(
                f"parameter filter_edge must be one of {EDGE_MODES}, got {self.filter_edge!r}"
            )
        if self.zupt not in ZUPT_MODES:
            raise InputError(f"parameter zupt must be one of {ZUPT_MODES}, got {self.zupt!r}")
        if self.stride_point not in STRIDE_POINTS:
            raise InputError(
                f"parameter stride_point must be one of {STRIDE_POINTS}, got {self.stride_point!r}"
            )
        if self.init_iterations < 0:
            raise InputError(f"parameter init_iterations must be >= 0, got {self.init_iterations}")

    def replace(self, **changes: object) -> LegParams:
        return dataclasses.replace(self, **changes)


#: The default settings: the one place the runtime's default values are written. The
#: stage functions' keyword defaults (:mod:`pipeline.stance`, :mod:`pipeline.orientation`,
#: :mod:`pipeline.integration`, :mod:`pipeline.events`) and the twin's settings
#: (:func:`calib.process.settings_from`) are taken from it.
DEFAULTS = LegParams()
