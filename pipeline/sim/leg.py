"""The motion model of one leg (:class:`LegModel`), the phase kinds of its ankle, and the
foot's contact points: the data that :mod:`pipeline.sim.gait` builds and
:mod:`pipeline.sim.kinematics` evaluates (apart from both, so neither imports the other's
module back)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._curves import Curve
from .params import BodyGeometry

__all__ = ["FLAT", "HEEL_ROCKER", "TOE_ROCKER", "SWING", "LegModel", "foot_points"]

#: Phase kinds of the ankle's motion.
FLAT, HEEL_ROCKER, TOE_ROCKER, SWING = 0, 1, 2, 3


@dataclass(frozen=True)
class LegModel:
    """Everything needed to evaluate one leg's sensor motion at any time.

    Attributes
    ----------
    side, mount:
        Leg and sensor placement.
    geometry:
        Segment geometry.
    shank_pitch, shank_roll, foot_pitch, foot_roll:
        Curves of the segment angles (rad).
    ankle_x, ankle_y, ankle_z:
        Curves of the ankle position in swing (m); outside swing the ankle follows the
        rockers.
    phase_start_s, phase_kind, phase_pivot_m:
        ``(p,)`` start times, kinds (FLAT, HEEL_ROCKER, TOE_ROCKER, SWING) and ``(p, 3)``
        final pivot points (flat: the ankle itself; rockers: the contact point).
    phase_contact_s, phase_contact_velocity_m_s:
        ``(p,)`` time of the initial contact that began the phase's stance and ``(p, 3)``
        the heel's velocity then (zero for the initial standing and for swing): in stance
        the pivot is displaced by ``v * settle_shape(t - t_contact)``.
    sensor_offset_m:
        Sensor centre in the segment frame (shank: x anterior, y left, z along the shank
        from ankle to knee; foot: x forward, y left, z up).
    mount_matrix:
        ``(3, 3)`` columns = the sensor's axes in the segment frame.
    settle_tau_s:
        Time in which the floor stops the heel.
    wobble_t_s, wobble_acc_m_s2:
        Initial-contact times and the peak acceleration of the strap/tissue oscillation.
    wobble_dir:
        Earth-frame unit vector of the oscillation's initial motion.
    wobble_freq_hz, wobble_duration_s:
        Oscillation frequency and duration.
    """

    side: str
    mount: str
    geometry: BodyGeometry
    shank_pitch: Curve
    shank_roll: Curve
    foot_pitch: Curve
    foot_roll: Curve
    ankle_x: Curve
    ankle_y: Curve
    ankle_z: Curve
    phase_start_s: np.ndarray
    phase_kind: np.ndarray
    phase_pivot_m: np.ndarray
    phase_contact_s: np.ndarray
    phase_contact_velocity_m_s: np.ndarray
    sensor_offset_m: np.ndarray
    mount_matrix: np.ndarray
    settle_tau_s: float
    wobble_t_s: np.ndarray
    wobble_acc_m_s2: np.ndarray
    wobble_dir: np.ndarray
    wobble_freq_hz: float
    wobble_duration_s: float


def foot_points(geo: BodyGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Heel contact, toe pivot and toe tip relative to the ankle, foot frame (m)."""
    heel = np.array([-geo.heel_back_m, 0.0, -geo.ankle_height_m])
    toe = np.array([geo.toe_pivot_m, 0.0, -geo.ankle_height_m])
    tip = np.array([geo.toe_tip_m, 0.0, geo.toe_tip_height_m - geo.ankle_height_m])
    return heel, toe, tip
