"""Study presets: the seed's two subjects with one bracelet pair, and drawn cohorts.

``paper``
    One healthy subject and one hemiparetic stroke survivor (right side paretic), one
    bracelet pair ``BR01-L``/``BR01-R`` shared by both with the same left/right
    configuration, as in the seed (Visi et al. 2017). Gait values are taken from the
    normative literature, not fitted to the seed's table:

    - healthy: stride 1.32 m at 1.05 s (1.26 m/s; adults' comfortable speed, Oberg et al.
      1993), stance 60 % (Perry & Burnfield 2010), stride-time CV about 2 % (Hausdorff
      2005);
    - hemiparetic: stride 0.95 m at 1.45 s (0.66 m/s, a community ambulator; Patterson et
      al. 2008), the paretic step 11 % longer than the non-paretic one (step-length ratio
      1.1, Patterson et al. 2008), stance 62 % paretic and 70 % non-paretic (longer
      stance on the non-paretic side, Olney & Richards 1996), less shank swing and
      dorsiflexion, 6 cm circumduction and softer heel strikes on the paretic side, about
      twice the healthy variability (Balasubramanian et al. 2009).

    Geometry: the healthy subject's bracelet sits 0.31 m above the ankle, the survivor's
    0.24 m (assumed: the seed does not say; neither is the runtime's 0.28 m default pivot
    radius, which the estimate per bout must find).

    Device pair: the left bracelet behaves like a crystal-clocked board (rate +20 ppm,
    scale errors <= 0.4 %, small biases); the right one like a cheap wireless board whose
    clock runs 0.40 % slow (the real x-io NGIMU in ``shared/data`` runs 0.44 % slow:
    2.511 ms against 2.500 ms) with an accelerometer 1.5-2.5 % under-sensitive (inside the
    +-3 % datasheet tolerance of an MPU-9250), biases near the datasheet's initial
    tolerances (50-70 mg, 1.5-2.5 deg/s) and a few degrees of misalignment. With the rate
    assumed nominal, a slow clock shortens every integration interval, and double
    integration scales displacement with the square of it (-0.8 %); the low accelerometer
    scales it down by another 2 %: the right IMU under-reads, as the seed's did. These are
    the choices' reasons; they were not tuned to the seed's numbers.

``cohort``
    ``n_subjects`` wearers, alternately healthy and hemiparetic, each with their own
    bracelet pair; gait parameters drawn per subject (hemiparetic ones scaled by a drawn
    severity), paretic side random, the body and the bracelet's height drawn
    (:func:`cohort_geometry`), how still each leg's stance is drawn (its stance roll),
    device errors drawn from the ranges of the package
    docstring (half of the boards crystal-clocked, half cheap).
"""

from __future__ import annotations

import math

import numpy as np

from .params import BodyGeometry, DeviceParams, GaitParams, SubjectParams

__all__ = [
    "paper_subjects",
    "paper_devices",
    "cohort_subject",
    "cohort_devices",
    "cohort_geometry",
    "PRESETS",
]

PRESETS = ("paper", "cohort")
_G = 9.80665
_DEG = math.pi / 180.0
_MG = _G / 1000.0


def paper_subjects() -> tuple[SubjectParams, SubjectParams]:
    """The seed's healthy subject and its hemiparetic stroke survivor (right paretic)."""
    healthy = SubjectParams(
        subject="H01",
        group="healthy",
        paretic_side="none",
        stride_time_s=1.05,
        stride_time_sd_s=0.02,
        left=GaitParams(step_length_m=0.66, lateral_offset_m=0.05),
        right=GaitParams(step_length_m=0.66, lateral_offset_m=-0.05),
        geometry=BodyGeometry(shank_sensor_height_m=0.31),
    )
    non_paretic = GaitParams(
        step_length_m=0.45,
        step_length_sd_m=0.035,
        stance_fraction=0.70,
        foot_flat_fraction=0.11,
        heel_off_fraction=0.40,
        shank_ic_deg=-18.0,
        shank_swing_amplitude_deg=60.0,
        foot_swing_max_deg=20.0,
        foot_swing_amplitude_deg=70.0,
        ankle_swing_height_m=0.15,
        toe_clearance_m=0.015,
        circumduction_m=0.015,
        heel_contact_speed_m_s=0.40,
        heel_strike_sd=0.2,
        angle_sd_deg=1.5,
        lateral_offset_m=0.09,
        lateral_sd_m=0.015,
    )
    paretic = GaitParams(
        step_length_m=0.50,
        step_length_sd_m=0.04,
        stance_fraction=0.62,
        foot_flat_fraction=0.08,
        heel_off_fraction=0.42,
        shank_ic_deg=-12.0,
        shank_swing_amplitude_deg=45.0,
        foot_swing_max_deg=10.0,
        foot_swing_amplitude_deg=45.0,
        ankle_swing_height_m=0.13,
        toe_clearance_m=0.010,
        circumduction_m=0.06,
        heel_contact_speed_m_s=0.25,
        heel_strike_sd=0.25,
        angle_sd_deg=2.0,
        lateral_offset_m=-0.09,
        lateral_sd_m=0.02,
    )
    stroke = SubjectParams(
        subject="S01",
        group="hemiparetic",
        paretic_side="right",
        stride_time_s=1.45,
        stride_time_sd_s=0.06,
        left=non_paretic,
        right=paretic,
        geometry=BodyGeometry(shank_sensor_height_m=0.24),
    )
    return healthy, stroke


def paper_devices() -> dict[str, DeviceParams]:
    """The seed's one bracelet pair: a near-perfect left and an under-reading right IMU."""
    left = DeviceParams(
        device_id="BR01-L",
        fs_effective_hz=256.0 * (1.0 + 20e-6),
        acc_scale=(1.003, 0.998, 1.004),
        gyr_scale=(1.002, 0.997, 1.003),
        acc_bias_m_s2=(15 * _MG, -10 * _MG, 20 * _MG),
        gyr_bias_rad_s=(0.5 * _DEG, -0.3 * _DEG, 0.6 * _DEG),
        misalignment_rotvec_rad=(0.5 * _DEG, -0.4 * _DEG, 0.8 * _DEG),
    )
    right = DeviceParams(
        device_id="BR01-R",
        fs_effective_hz=256.0 * (1.0 - 0.0040),
        acc_scale=(0.980, 0.975, 0.985),
        gyr_scale=(1.010, 0.985, 1.005),
        acc_bias_m_s2=(50 * _MG, -60 * _MG, 70 * _MG),
        gyr_bias_rad_s=(2.0 * _DEG, -1.5 * _DEG, 2.5 * _DEG),
        misalignment_rotvec_rad=(2.0 * _DEG, -3.0 * _DEG, 1.5 * _DEG),
    )
    return {"left": left, "right": right}


def _n(rng: np.random.Generator, mean: float, sd: float, lo: float, hi: float) -> float:
    return float(np.clip(mean + sd * rng.standard_normal(), lo, hi))


def cohort_subject(index: int, rng: np.random.Generator) -> SubjectParams:
    """Subject ``index`` of a cohort: even indices healthy, odd ones hemiparetic."""
    sid = f"C{index + 1:03d}"
    if index % 2 == 0:
        t = _n(rng, 1.06, 0.07, 0.90, 1.25)
        stride = _n(rng, 1.38, 0.10, 1.15, 1.65)
        asym = _n(rng, 0.0, 0.01, -0.02, 0.02)

        def leg(side: str, sign: float) -> GaitParams:
            return GaitParams(
                step_length_m=0.5 * stride * (1.0 + sign * asym),
                stance_fraction=_n(rng, 0.605, 0.012, 0.57, 0.64),
                shank_ic_deg=_n(rng, -22.0, 3.0, -30.0, -14.0),
                shank_swing_amplitude_deg=_n(rng, 75.0, 5.0, 62.0, 88.0),
                foot_swing_max_deg=_n(rng, 24.0, 3.0, 16.0, 32.0),
                foot_swing_amplitude_deg=_n(rng, 86.0, 6.0, 70.0, 100.0),
                heel_contact_speed_m_s=_n(rng, 0.45, 0.08, 0.25, 0.70),
                lateral_offset_m=(1.0 if side == "left" else -1.0)
                * _n(rng, 0.05, 0.01, 0.03, 0.08),
            )

        left, right = leg("left", 1.0), leg("right", -1.0)
        return SubjectParams(
            subject=sid,
            group="healthy",
            paretic_side="none",
            stride_time_s=t,
            stride_time_sd_s=0.02 * t,
            left=_with_stance_roll(left, rng),
            right=_with_stance_roll(right, rng),
            geometry=cohort_geometry(rng),
        )
    sev = float(rng.uniform(0.2, 1.0))
    paretic_side = "left" if rng.random() < 0.5 else "right"
    t = _n(rng, 1.2 + 0.4 * sev, 0.05, 1.05, 1.9)
    stride = _n(rng, 1.15 - 0.35 * sev, 0.05, 0.65, 1.2)
    longer = (
        1.0 if rng.random() < 0.75 else -1.0
    )  # most survivors step further with the paretic leg
    frac_p = 0.5 + longer * 0.05 * sev
    width = _n(rng, 0.07 + 0.03 * sev, 0.01, 0.05, 0.13)
    var = 1.0 + sev
    paretic = GaitParams(
        step_length_m=frac_p * stride,
        step_length_sd_m=0.02 * var,
        stance_fraction=_n(rng, 0.62 - 0.02 * sev, 0.015, 0.56, 0.66),
        foot_flat_fraction=0.10 - 0.02 * sev,
        heel_off_fraction=0.40 + 0.02 * sev,
        shank_ic_deg=-20.0 + 8.0 * sev,
        shank_swing_amplitude_deg=_n(rng, 72.0 - 30.0 * sev, 3.0, 32.0, 80.0),
        foot_swing_max_deg=max(6.0, 22.0 - 14.0 * sev),
        foot_swing_amplitude_deg=max(6.0, 22.0 - 14.0 * sev) + 58.0 - 30.0 * sev,
        ankle_swing_height_m=0.16 - 0.03 * sev,
        toe_clearance_m=0.015 - 0.006 * sev,
        circumduction_m=0.02 + 0.06 * sev,
        heel_contact_speed_m_s=_n(rng, 0.40 - 0.20 * sev, 0.04, 0.10, 0.55),
        heel_strike_sd=0.15 + 0.1 * sev,
        angle_sd_deg=1.0 * var,
        lateral_offset_m=0.0,
    )
    non_paretic = GaitParams(
        step_length_m=(1.0 - frac_p) * stride,
        step_length_sd_m=0.018 * var,
        stance_fraction=_n(rng, 0.66 + 0.06 * sev, 0.015, 0.62, 0.76),
        foot_flat_fraction=0.11,
        heel_off_fraction=0.38,
        shank_ic_deg=-20.0 + 2.0 * sev,
        shank_swing_amplitude_deg=_n(rng, 75.0 - 12.0 * sev, 3.0, 55.0, 85.0),
        foot_swing_max_deg=22.0 - 3.0 * sev,
        foot_swing_amplitude_deg=80.0 - 10.0 * sev,
        circumduction_m=0.015,
        heel_contact_speed_m_s=_n(rng, 0.42, 0.06, 0.25, 0.6),
        heel_strike_sd=0.15 + 0.05 * sev,
        angle_sd_deg=0.8 * var,
        lateral_offset_m=0.0,
    )
    from dataclasses import replace

    if paretic_side == "left":
        left, right = (
            replace(paretic, lateral_offset_m=width),
            replace(non_paretic, lateral_offset_m=-width),
        )
    else:
        left, right = (
            replace(non_paretic, lateral_offset_m=width),
            replace(paretic, lateral_offset_m=-width),
        )
    return SubjectParams(
        subject=sid,
        group="hemiparetic",
        paretic_side=paretic_side,
        stride_time_s=t,
        stride_time_sd_s=t * (0.03 + 0.03 * sev),
        left=_with_stance_roll(left, rng),
        right=_with_stance_roll(right, rng),
        geometry=cohort_geometry(rng),
    )


def _with_stance_roll(g: GaitParams, rng: np.random.Generator) -> GaitParams:
    """How still a wearer's stance is: the stance roll drawn per leg (assumed 4 +- 1.5
    deg, 1-8 deg)."""
    from dataclasses import replace

    return replace(g, stance_roll_deg=_n(rng, 4.0, 1.5, 1.0, 8.0))


def cohort_geometry(rng: np.random.Generator) -> BodyGeometry:
    """A wearer's body and where the bracelet sits, drawn after the gait values (so they
    keep their draws). Shank sensor 0.27 +- 0.05 m above the ankle (0.16-0.38 m: a
    bracelet anywhere from just above the ankle to below the calf; assumed); the foot's
    lengths scaled together by 1 +- 0.07 (0.85-1.15; adult foot length SD about 7 %,
    assumed of the order of anthropometric tables) and the ankle height by 1 +- 0.1."""
    h = _n(rng, 0.27, 0.05, 0.16, 0.38)
    k = _n(rng, 1.0, 0.07, 0.85, 1.15)
    a = _n(rng, 1.0, 0.1, 0.8, 1.2)
    base = BodyGeometry()
    return BodyGeometry(
        ankle_height_m=base.ankle_height_m * a,
        heel_back_m=base.heel_back_m * k,
        toe_pivot_m=base.toe_pivot_m * k,
        toe_tip_m=base.toe_tip_m * k,
        toe_tip_height_m=base.toe_tip_height_m,
        shank_sensor_height_m=h,
        shank_sensor_lateral_m=base.shank_sensor_lateral_m,
        instep_forward_m=base.instep_forward_m * k,
        instep_up_m=base.instep_up_m,
    )


def cohort_devices(index: int, rng: np.random.Generator) -> dict[str, DeviceParams]:
    """The bracelet pair ``BRnnn-L``/``BRnnn-R`` of cohort subject ``index``."""
    out = {}
    for side in ("left", "right"):
        crystal = rng.random() < 0.5
        if crystal:
            err = float(np.clip(25e-6 * rng.standard_normal(), -50e-6, 50e-6))
        else:
            err = float(rng.uniform(-0.005, 0.005))
        out[side] = DeviceParams(
            device_id=f"BR{index + 1:03d}-{'L' if side == 'left' else 'R'}",
            fs_effective_hz=256.0 * (1.0 + err),
            acc_scale=tuple(rng.uniform(0.97, 1.03, 3)),
            gyr_scale=tuple(rng.uniform(0.97, 1.03, 3)),
            acc_bias_m_s2=tuple(rng.uniform(-1.0, 1.0, 3) * np.array([60.0, 60.0, 80.0]) * _MG),
            gyr_bias_rad_s=tuple(rng.uniform(-3.0, 3.0, 3) * _DEG),
            misalignment_rotvec_rad=tuple(np.clip(2.0 * rng.standard_normal(3), -5.0, 5.0) * _DEG),
        )
    return out
