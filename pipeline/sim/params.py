"""Parameters of the simulator: a leg's gait, a subject, a device, a trial.

All are frozen dataclasses with SI units in their names (angles in degrees where the name
says ``_deg``, because gait literature reports them so). The magnitudes, their sources and
which of them are assumed are tabulated in the docstring of :mod:`pipeline.sim`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

from pipeline.constants import BRACELET_FS_HZ, MOCAP_FS_HZ, MOUNTS, STANDARD_GRAVITY_M_S2
from pipeline.errors import InputError

__all__ = [
    "GaitParams",
    "BodyGeometry",
    "SubjectParams",
    "DeviceParams",
    "TrialConfig",
    "MOUNTS",
    "FLOORS",
    "GROUPS",
]

FLOORS = ("hard", "soft")
GROUPS = ("healthy", "hemiparetic")

_G = STANDARD_GRAVITY_M_S2
_DEG = math.pi / 180.0


def _check(cond: bool, what: str) -> None:
    if not cond:
        raise InputError(what)


def _in_range(owner: str, name: str, value: float, lo: float, hi: float, unit: str) -> None:
    """Refuse a value outside its physical range, naming both (an :class:`InputError`)."""
    if not (math.isfinite(value) and lo <= value <= hi):
        raise InputError(
            f"{owner}.{name} = {value:g} {unit} is outside its physical range {lo:g} to"
            f" {hi:g} {unit}"
        )


#: Physical ranges of gait and body values (inclusive; units in the names): what any
#: walking adult shows, wide on purpose; a value outside is a typo or a unit slip.
GAIT_RANGES = {
    "step_length_sd_m": (0.0, 0.3, "m"),
    "shank_swing_amplitude_deg": (10.0, 120.0, "deg"),
    "ankle_swing_height_m": (0.08, 0.4, "m"),
    "toe_clearance_m": (0.0, 0.1, "m"),
    "circumduction_m": (0.0, 0.2, "m"),
    "heel_contact_speed_m_s": (0.0, 2.0, "m/s"),
    "heel_strike_sd": (0.0, 1.0, ""),
    "angle_sd_deg": (0.0, 10.0, "deg"),
    "lateral_offset_m": (-0.3, 0.3, "m"),
    "lateral_sd_m": (0.0, 0.1, "m"),
    "stance_roll_deg": (0.0, 15.0, "deg"),
    "heel_rise_sd": (0.0, 0.5, ""),
    "foot_flat_sd": (0.0, 0.5, ""),
    "stance_roll_sd": (0.0, 1.0, ""),
}
GEOMETRY_RANGES = {
    "ankle_height_m": (0.04, 0.15, "m"),
    "heel_back_m": (0.02, 0.15, "m"),
    "toe_pivot_m": (0.05, 0.25, "m"),
    "toe_tip_m": (0.08, 0.35, "m"),
    "toe_tip_height_m": (0.0, 0.06, "m"),
    "shank_sensor_height_m": (0.05, 0.45, "m"),
    "shank_sensor_lateral_m": (0.0, 0.1, "m"),
    "instep_forward_m": (-0.05, 0.2, "m"),
    "instep_up_m": (0.0, 0.1, "m"),
}


@dataclass(frozen=True)
class GaitParams:
    """One leg's gait.

    A leg's *stride* (initial contact to the next initial contact of the same foot) is its
    own step plus the other leg's step, so on a straight walk both legs cover the same
    distance while their steps may differ (step-length asymmetry). The stride time is
    the subject's (:class:`SubjectParams`); each leg has its own stance fraction.

    Attributes
    ----------
    step_length_m:
        How far this foot lands ahead of the other foot at its initial contact.
    step_length_sd_m:
        Stride-to-stride SD of that step length.
    stance_fraction:
        Stance time / stride time (initial contact to toe-off of the same foot).
    foot_flat_fraction, heel_off_fraction:
        Foot flat and heel off after initial contact, as fractions of the stride time.
    shank_ic_deg:
        Shank pitch (sagittal inclination of the ankle-to-knee axis from vertical,
        positive with the knee ahead of the ankle) at initial contact. In stance the
        shank rolls forward over the foot, fastest after contact and before toe off,
        slowest (never still) in mid-stance.
    shank_swing_amplitude_deg:
        Range of shank pitch in swing, from its backward maximum just after toe off to its
        forward minimum in terminal swing; set mostly by swing knee flexion. The forward
        swing's rate is a bell that peaks at mid-swing at about 1.9 times this range over
        the swing time.
    foot_swing_max_deg, foot_swing_amplitude_deg:
        Foot pitch (toe up positive): the toe-up value of terminal swing, and the range
        from the plantar-flexed value of early swing to it. The foot leaves the floor at
        0.85 of the plantar-flexed value and meets it at 0.85 of the toe-up value; smooth
        ramps join flat foot, toe off, mid-swing (fastest dorsiflexion), contact and flat
        foot again, monotone on the rockers.
    ankle_swing_height_m:
        Peak ankle height above the floor in early swing.
    toe_clearance_m:
        Target toe-tip height at mid-swing (minimum toe clearance).
    circumduction_m:
        Outward lateral excursion of the ankle at mid-swing (hip hiking/circumduction).
    heel_contact_speed_m_s:
        Speed of the heel when it meets the floor (30 deg below the walking direction);
        the floor stops it within a few milliseconds (the impact, see
        :mod:`pipeline.sim.kinematics`): a heavier heel strike is a faster contact.
    heel_strike_sd:
        Relative stride-to-stride SD of that speed.
    angle_sd_deg:
        Stride-to-stride SD of the prescribed shank and foot angles.
    lateral_offset_m:
        Lateral position of the foot line (earth y; positive to the left).
    lateral_sd_m:
        Stride-to-stride SD of the foot's lateral placement.
    stance_roll_deg:
        How far the shank and the foot roll sideways through each walking stance (the
        foot everts, the shank sways over it), fastest in mid-stance: a stance is never
        still. Assumed, of the order of rearfoot eversion in stance (a few degrees).
    heel_rise_sd, stance_roll_sd:
        Relative stride-to-stride SDs of the heel rise (heel off to toe off) and of the
        stance roll: no two stances of a real foot are alike. Set so that the angle a
        sensor turns in its detected stance varies from stride to stride as on the real
        recordings (the realism report's ``stance_turn_cv``: real 0.10-0.66 on the
        straight strides of the feet; with both at 0 every simulated stance has the same
        shape and that CV is 0.02-0.06).
    foot_flat_sd:
        Relative stride-to-stride SD of the loading (initial contact to foot flat); 0 by
        default. At 0.3 a short loading (70 ms) moved the jerkage contacts against the
        mocap's end-of-swing events by up to 56 ms (0.1: up to 16 ms; 0: up to 9 ms),
        and no real recording here measures how much real loadings vary.
    """

    step_length_m: float = 0.68
    step_length_sd_m: float = 0.02
    stance_fraction: float = 0.60
    foot_flat_fraction: float = 0.14
    heel_off_fraction: float = 0.35
    shank_ic_deg: float = -22.0
    shank_swing_amplitude_deg: float = 75.0
    foot_swing_max_deg: float = 24.0
    foot_swing_amplitude_deg: float = 86.0
    ankle_swing_height_m: float = 0.17
    toe_clearance_m: float = 0.015
    circumduction_m: float = 0.01
    heel_contact_speed_m_s: float = 0.45
    heel_strike_sd: float = 0.15
    angle_sd_deg: float = 1.0
    lateral_offset_m: float = 0.05
    lateral_sd_m: float = 0.01
    stance_roll_deg: float = 4.0
    heel_rise_sd: float = 0.15
    foot_flat_sd: float = 0.0
    stance_roll_sd: float = 0.3

    def __post_init__(self) -> None:
        _in_range("GaitParams", "step_length_m", self.step_length_m, 0.1, 1.5, "m")
        _check(
            0.4 < self.stance_fraction < 0.9,
            f"stance_fraction out of range: {self.stance_fraction}",
        )
        _check(
            0.0 < self.foot_flat_fraction < self.heel_off_fraction < self.stance_fraction,
            "need 0 < foot_flat_fraction < heel_off_fraction < stance_fraction",
        )
        _check(-45.0 < self.shank_ic_deg < 10.0, f"shank_ic_deg out of range: {self.shank_ic_deg}")
        _check(
            self.shank_swing_amplitude_deg > 10.0, "shank_swing_amplitude_deg must exceed 10 deg"
        )
        _check(
            self.foot_swing_max_deg > 5.0,
            "foot_swing_max_deg (toe up in terminal swing) must exceed 5 deg",
        )
        _check(
            self.foot_swing_amplitude_deg > self.foot_swing_max_deg + 10.0,
            "foot_swing_amplitude_deg must take the foot at least 10 deg toe-down after toe off",
        )
        _check(self.heel_contact_speed_m_s >= 0.0, "heel_contact_speed_m_s must be >= 0")
        for f in fields(self):
            _check(math.isfinite(getattr(self, f.name)), f"{f.name} must be finite")
        for name, (lo, hi, unit) in GAIT_RANGES.items():
            _in_range("GaitParams", name, getattr(self, name), lo, hi, unit)

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class BodyGeometry:
    """Segment geometry (metres), the same for every subject unless changed.

    The foot frame has its origin at the ankle joint, x forward, z up; in foot flat the
    ankle is ``ankle_height_m`` above the floor, the heel contact ``heel_back_m`` behind it
    and the metatarsal heads (toe pivot) ``toe_pivot_m`` ahead of it; the toe tip, used for
    toe clearance, is ``toe_tip_m`` ahead and ``toe_tip_height_m`` above the floor.
    """

    ankle_height_m: float = 0.08
    heel_back_m: float = 0.06
    toe_pivot_m: float = 0.13
    toe_tip_m: float = 0.19
    toe_tip_height_m: float = 0.02
    shank_sensor_height_m: float = 0.27
    shank_sensor_lateral_m: float = 0.05
    instep_forward_m: float = 0.06
    instep_up_m: float = 0.03

    def __post_init__(self) -> None:
        for name, (lo, hi, unit) in GEOMETRY_RANGES.items():
            _in_range("BodyGeometry", name, getattr(self, name), lo, hi, unit)

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class SubjectParams:
    """A wearer: both legs' gait, the shared cadence and the body geometry.

    Attributes
    ----------
    subject:
        Identifier used in the manifest.
    group:
        ``"healthy"`` or ``"hemiparetic"``.
    paretic_side:
        ``"left"``, ``"right"`` or ``"none"``.
    stride_time_s, stride_time_sd_s:
        Mean stride time and its stride-to-stride SD (both legs share the cadence).
    left, right:
        Each leg's :class:`GaitParams`.
    stand_still_deg:
        Shank pitch while standing.
    """

    subject: str
    group: str = "healthy"
    paretic_side: str = "none"
    stride_time_s: float = 1.05
    stride_time_sd_s: float = 0.02
    left: GaitParams = field(default_factory=GaitParams)
    right: GaitParams = field(default_factory=lambda: GaitParams(lateral_offset_m=-0.05))
    geometry: BodyGeometry = field(default_factory=BodyGeometry)
    stand_still_deg: float = 2.0

    def __post_init__(self) -> None:
        _check(self.group in GROUPS, f"group must be one of {GROUPS}, got {self.group!r}")
        _check(
            self.paretic_side in ("left", "right", "none"),
            f"bad paretic_side {self.paretic_side!r}",
        )
        # a stride of 0.6-3 s is a cadence of 40-200 steps/min
        _in_range("SubjectParams", "stride_time_s", self.stride_time_s, 0.6, 3.0, "s")
        _in_range("SubjectParams", "stride_time_sd_s", self.stride_time_sd_s, 0.0, 0.3, "s")
        _check(
            self.left.lateral_offset_m > self.right.lateral_offset_m,
            "left foot line must be left of the right one",
        )
        dsup = 1.0 - (1.0 - self.left.stance_fraction) - (1.0 - self.right.stance_fraction)
        _check(
            dsup > 0.08,
            f"stance fractions leave too little double support ({dsup:.2f} of the stride)",
        )

    def leg(self, side: str) -> GaitParams:
        return getattr(self, side)

    @property
    def stride_length_m(self) -> float:
        """Mean stride length: the sum of both legs' step lengths."""
        return self.left.step_length_m + self.right.step_length_m

    def to_dict(self) -> dict:
        return {
            "subject": self.subject,
            "group": self.group,
            "paretic_side": self.paretic_side,
            "stride_time_s": self.stride_time_s,
            "stride_time_sd_s": self.stride_time_sd_s,
            "stride_length_m": self.stride_length_m,
            "stand_still_deg": self.stand_still_deg,
            "left": self.left.to_dict(),
            "right": self.right.to_dict(),
            "geometry": self.geometry.to_dict(),
        }


_VEC3 = tuple[float, float, float]


@dataclass(frozen=True)
class DeviceParams:
    """One IMU: clock, sensor errors, noise, resolution, range and stream defects.

    The model (see :func:`pipeline.sim.device.apply_device`) maps the true specific force
    ``f`` and angular rate ``w`` of the device's own (misaligned) frame, sampled at the
    device's *effective* rate, to ``clip(quantise(scale * x + bias + bias_walk + noise))``.

    Attributes
    ----------
    device_id:
        The IMU's id (``BR01-L``...); device parameters belong to it.
    fs_nominal_hz:
        The rate the device claims (files and manifest say this).
    fs_effective_hz:
        The rate at which it really samples (true seconds).
    acc_scale, gyr_scale:
        Per-axis scale factors (1 = exact).
    acc_bias_m_s2, gyr_bias_rad_s:
        Per-axis constant (turn-on) biases.
    acc_noise_density_m_s2_rthz, gyr_noise_density_rad_s_rthz:
        White-noise densities; the per-sample SD is ``density * sqrt(fs_effective / 2)``.
    acc_bias_walk_m_s2_rts, gyr_bias_walk_rad_s_rts:
        Bias random walk (per square root of a second).
    acc_lsb_m_s2, gyr_lsb_rad_s:
        Quantisation step (0 = none).
    acc_range_m_s2, gyr_range_rad_s:
        Clipping limits (inf = none).
    misalignment_rotvec_rad:
        Rotation vector of the device inside its plate (device frame relative to the
        nominal mounting frame).
    host_timestamps:
        Write host receive time stamps (``time_s``) to the file.
    timestamp_latency_s, timestamp_jitter_s:
        Constant latency and the width of a uniform jitter of those time stamps.
    drop_probability, duplicate_probability:
        Per-sample probability of a lost sample and of a repeated row.
    """

    device_id: str = "IMU"
    fs_nominal_hz: float = BRACELET_FS_HZ
    fs_effective_hz: float = BRACELET_FS_HZ
    acc_scale: _VEC3 = (1.0, 1.0, 1.0)
    gyr_scale: _VEC3 = (1.0, 1.0, 1.0)
    acc_bias_m_s2: _VEC3 = (0.0, 0.0, 0.0)
    gyr_bias_rad_s: _VEC3 = (0.0, 0.0, 0.0)
    acc_noise_density_m_s2_rthz: float = 300e-6 * _G
    gyr_noise_density_rad_s_rthz: float = 0.01 * _DEG
    acc_bias_walk_m_s2_rts: float = 1.0e-4
    gyr_bias_walk_rad_s_rts: float = 2.0e-5
    acc_lsb_m_s2: float = 16.0 * _G / 32768.0
    gyr_lsb_rad_s: float = 2000.0 * _DEG / 32768.0
    acc_range_m_s2: float = 16.0 * _G
    gyr_range_rad_s: float = 2000.0 * _DEG
    misalignment_rotvec_rad: _VEC3 = (0.0, 0.0, 0.0)
    host_timestamps: bool = False
    timestamp_latency_s: float = 0.0
    timestamp_jitter_s: float = 0.0
    drop_probability: float = 0.0
    duplicate_probability: float = 0.0

    def __post_init__(self) -> None:
        for name in (
            "acc_scale",
            "gyr_scale",
            "acc_bias_m_s2",
            "gyr_bias_rad_s",
            "misalignment_rotvec_rad",
        ):
            v = tuple(float(x) for x in getattr(self, name))
            _check(
                len(v) == 3 and all(math.isfinite(x) for x in v), f"{name} must be 3 finite numbers"
            )
            object.__setattr__(self, name, v)
        _check(self.fs_nominal_hz > 0 and self.fs_effective_hz > 0, "rates must be positive")
        _check(
            abs(self.fs_effective_hz / self.fs_nominal_hz - 1.0) < 0.05,
            f"effective rate {self.fs_effective_hz} Hz is more than 5 % off nominal {self.fs_nominal_hz} Hz",
        )
        _check(
            all(s > 0 for s in self.acc_scale + self.gyr_scale), "scale factors must be positive"
        )
        _check(
            0.0 <= self.drop_probability < 0.5 and 0.0 <= self.duplicate_probability < 0.5,
            "bad probabilities",
        )
        _check(0.0 <= self.timestamp_jitter_s, "timestamp_jitter_s must be >= 0")
        for name in (
            "acc_lsb_m_s2",
            "gyr_lsb_rad_s",
            "acc_noise_density_m_s2_rthz",
            "gyr_noise_density_rad_s_rthz",
            "acc_bias_walk_m_s2_rts",
            "gyr_bias_walk_rad_s_rts",
        ):
            _check(getattr(self, name) >= 0.0, f"{name} must be >= 0")
        _check(self.acc_range_m_s2 > 0 and self.gyr_range_rad_s > 0, "ranges must be positive")

    @classmethod
    def perfect(
        cls, fs_nominal_hz: float = BRACELET_FS_HZ, device_id: str = "IDEAL"
    ) -> DeviceParams:
        """A device without any error or noise: exact rate, unit scale, no bias, no
        quantisation, no clipping, no misalignment, no stream defects."""
        return cls(
            device_id=device_id,
            fs_nominal_hz=fs_nominal_hz,
            fs_effective_hz=fs_nominal_hz,
            acc_noise_density_m_s2_rthz=0.0,
            gyr_noise_density_rad_s_rthz=0.0,
            acc_bias_walk_m_s2_rts=0.0,
            gyr_bias_walk_rad_s_rts=0.0,
            acc_lsb_m_s2=0.0,
            gyr_lsb_rad_s=0.0,
            acc_range_m_s2=math.inf,
            gyr_range_rad_s=math.inf,
        )

    def applied(self, *, device_errors: bool, noise: bool) -> DeviceParams:
        """The parameters in effect with errors and/or noise switched off.

        ``device_errors=False`` removes the rate error, scale, bias, misalignment,
        quantisation, clipping, time-stamp jitter and latency, drops and duplicates;
        ``noise=False`` removes the white noise and the bias random walk.
        """
        out = self
        if not device_errors:
            out = replace(
                out,
                fs_effective_hz=out.fs_nominal_hz,
                acc_scale=(1.0, 1.0, 1.0),
                gyr_scale=(1.0, 1.0, 1.0),
                acc_bias_m_s2=(0.0, 0.0, 0.0),
                gyr_bias_rad_s=(0.0, 0.0, 0.0),
                acc_lsb_m_s2=0.0,
                gyr_lsb_rad_s=0.0,
                acc_range_m_s2=math.inf,
                gyr_range_rad_s=math.inf,
                misalignment_rotvec_rad=(0.0, 0.0, 0.0),
                timestamp_latency_s=0.0,
                timestamp_jitter_s=0.0,
                drop_probability=0.0,
                duplicate_probability=0.0,
            )
        if not noise:
            out = replace(
                out,
                acc_noise_density_m_s2_rthz=0.0,
                gyr_noise_density_rad_s_rthz=0.0,
                acc_bias_walk_m_s2_rts=0.0,
                gyr_bias_walk_rad_s_rts=0.0,
            )
        return out

    @property
    def rate_error_ppm(self) -> float:
        return (self.fs_effective_hz / self.fs_nominal_hz - 1.0) * 1e6

    def to_dict(self) -> dict:
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = (
                list(v)
                if isinstance(v, tuple)
                else (None if isinstance(v, float) and math.isinf(v) else v)
            )
        out["rate_error_ppm"] = self.rate_error_ppm
        return out

    @classmethod
    def from_dict(cls, d: dict) -> DeviceParams:
        kw = {}
        for f in fields(cls):
            if f.name not in d:
                continue
            v = d[f.name]
            if f.name in ("acc_range_m_s2", "gyr_range_rad_s") and v is None:
                v = math.inf
            if isinstance(v, list):
                v = tuple(v)
            kw[f.name] = v
        return cls(**kw)


@dataclass(frozen=True)
class TrialConfig:
    """How one trial is recorded.

    Attributes
    ----------
    trial:
        Trial identifier.
    walk_length_m:
        Straight walk along earth +x: both feet start level at x = 0 and end level at
        ``walk_length_m``.
    stand_start_s, stand_end_s:
        Quiet standing (sensor perfectly still) before the first and after the last
        movement.
    leading_side:
        The leg that steps first.
    mount:
        ``"shank"`` (mid-shank, lateral, as in the seed) or ``"foot"`` (instep).
    floor:
        ``"hard"`` or ``"soft"``: sets the impact transient's frequency and size.
    heel_strike_scale:
        Multiplies every leg's impact peak (light or heavy heel strikes).
    capture_length_m, capture_width_m, capture_height_m:
        Size of the mocap capture volume, centred on the middle of the walkway.
    mocap_fs_hz:
        Mocap frame rate on the mocap clock.
    mocap_offset_s:
        Time on the mocap clock at the IMU's first sample.
    mocap_tail_s:
        Mocap keeps recording this long after the IMU's last sample.
    marker_noise_m:
        SD of the marker position noise per coordinate.
    mocap_sync_sd_s:
        SD of the synchronisation error: the offset the manifest states is the true one
        plus a draw of this SD (with noise on).
    marker_gap_rate_hz, marker_gap_max_s:
        Occlusions of single markers (with noise on): per marker and second of capture,
        each 20 ms to ``marker_gap_max_s`` long.
    plate_half_size_m:
        The four plate markers sit at (+-h, +-h, 0) in the plate (sensor) frame.
    noise, device_errors:
        Switch noise (sensor and marker) and device errors on or off.
    loop:
        Closed-loop walks are not simulated; must be False.
    """

    trial: str = "T01"
    walk_length_m: float = 8.0
    stand_start_s: float = 2.0
    stand_end_s: float = 2.0
    leading_side: str = "right"
    mount: str = "shank"
    floor: str = "hard"
    heel_strike_scale: float = 1.0
    capture_length_m: float = 5.0
    capture_width_m: float = 2.0
    capture_height_m: float = 2.0
    mocap_fs_hz: float = MOCAP_FS_HZ
    mocap_offset_s: float = 0.5
    mocap_tail_s: float = 0.2
    marker_noise_m: float = 0.0004
    mocap_sync_sd_s: float = 0.0
    marker_gap_rate_hz: float = 0.0
    marker_gap_max_s: float = 0.25
    plate_half_size_m: float = 0.04
    noise: bool = True
    device_errors: bool = True
    loop: bool = False

    def __post_init__(self) -> None:
        _check(self.mount in MOUNTS, f"mount must be one of {MOUNTS}, got {self.mount!r}")
        _check(self.floor in FLOORS, f"floor must be one of {FLOORS}, got {self.floor!r}")
        _check(
            self.leading_side in ("left", "right"),
            f"leading_side must be left or right, got {self.leading_side!r}",
        )
        _check(
            2.0 <= self.walk_length_m <= 100.0, f"walk_length_m out of range: {self.walk_length_m}"
        )
        _check(
            self.stand_start_s >= 0.5 and self.stand_end_s >= 0.5,
            "standing periods must be >= 0.5 s",
        )
        _in_range("TrialConfig", "heel_strike_scale", self.heel_strike_scale, 0.0, 4.0, "")
        _check(self.mocap_fs_hz > 0, "mocap_fs_hz must be positive")
        _in_range("TrialConfig", "mocap_sync_sd_s", self.mocap_sync_sd_s, 0.0, 0.05, "s")
        _in_range("TrialConfig", "marker_gap_rate_hz", self.marker_gap_rate_hz, 0.0, 5.0, "Hz")
        _in_range("TrialConfig", "marker_gap_max_s", self.marker_gap_max_s, 0.02, 2.0, "s")
        _check(not self.loop, "loop walks are not simulated (loop must be False)")
