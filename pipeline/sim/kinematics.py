"""Exact sensor kinematics of a leg model at arbitrary times.

For a :class:`~pipeline.sim.leg.LegModel` this evaluates, at any times ``t`` (true
seconds from the IMU's first sample):

- the ankle ``A(t)``: in stance the foot rolls about a contact point (heel rocker, foot
  flat, toe rocker) that is itself settling onto the floor after initial contact; in swing
  the ankle follows C4 curves that start and end on the stance motion;
- the segment rotation ``R_seg(t)`` (shank: ``rot_y(pitch) @ rot_x(roll)``; foot:
  ``rot_y(-pitch) @ rot_x(roll)``) with its first two derivatives by the product rule;
- the sensor position ``p = A + R_seg r + d(t)`` where ``r`` is the sensor offset in the
  segment frame and ``d`` the strap/tissue oscillation;
- the sensor orientation ``R = R_seg rot_y(alpha(t)) M`` (``alpha``: the oscillation's
  small rotation about the segment's medio-lateral axis, ``M``: the mounting);
- the angular rate in the sensor frame ``w = vee(R^T dR/dt)`` and the specific force in
  the sensor frame ``f = R^T (d2p/dt2 + g e_z)``.

Everything is a closed-form function of time with exact derivatives; nothing is
finite-differenced. Every piece is at least C4 where it joins the next, so the sampled
signals integrate back to the path at the IMU's own rate (see :mod:`pipeline.sim._curves`).

Impact
------
The swing brings the heel to the floor with a residual velocity ``v`` (the leg's
``heel_contact_speed_m_s``, 30 deg below the walking direction). The floor stops it within
``T`` (the floor's stopping time): from initial contact ``t_c`` the heel's velocity is
``v (1 - S(u))``, ``u = (t - t_c) / T``, with ``S`` the degree-13 smoothstep (0 to 1 with
its first six derivatives 0 at both ends), so the stance pivot is displaced by

    D(u) = v T (u - int_0^u S - 1/2)   for 0 <= u <= 1,   0 after,   -v T / 2 at contact.

The heel thus arrives with velocity ``v`` with no jump in any derivative up to the
seventh, and comes to rest ``v T / 2`` further on (heel-pad and floor compression,
millimetres). The stopping deceleration peaks at ``SETTLE_PEAK |v| / T`` half-way
(``SETTLE_PEAK`` = 12012 / 4096): a hard floor (short ``T``) gives a sharp, high peak, a
soft one a low, slow one, and that is what makes acceleration and jerkage peak at
contact. On top, the sensor's strap and the soft tissue under it ring:
``c B(x) sin(2 pi f (t - t_c))`` with the envelope ``B(x) ~ x^5 (1 - x)^10`` over the
ringing time, along the contact direction and, scaled, as a small rotation about the
segment's medio-lateral axis.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.polynomial import Polynomial

from pipeline.constants import GRAVITY_M_S2

from ._rotation import rot_x, rot_y
from .leg import HEEL_ROCKER, SWING, TOE_ROCKER, LegModel, foot_points

__all__ = [
    "SensorState",
    "evaluate_leg",
    "settle_shape",
    "wobble_shape",
    "ankle_state",
    "stance_pivot_state",
    "toe_tip_height",
    "SETTLE_PEAK",
]

#: Peak angular rate of the wobble (rad/s) per m/s^2 of its peak acceleration. Assumed.
IMPACT_RATE_PER_ACC = 0.025

#: The heel's deceleration profile: dS/du = C u^6 (1 - u)^6 with C = 13! / (6! 6!), so S
#: rises from 0 to 1 with its first six derivatives 0 at both ends (a degree-13
#: smoothstep). Of the bell shapes with the same peak this one's narrow spectrum keeps
#: the trapezoid rule at 256 Hz accurate to a few 1e-6 of the velocity change.
_C = 1716.0 * 7.0  # 13! / (6! 6!) = 12012
_DS = _C * Polynomial([0, 0, 0, 0, 0, 0, 1.0]) * Polynomial([1.0, -1.0]) ** 6
_S = _DS.integ()
#: Peak of dS/du (at u = 1/2): the stopping deceleration is ``SETTLE_PEAK * |v| / T``.
SETTLE_PEAK = float(_DS(0.5))
#: Displacement per unit velocity and stopping time: u - 1/2 - int_0^u S (0 at u = 1).
_D = Polynomial([-0.5, 1.0]) - _S.integ()
#: Power-series coefficients (highest first, for np.polyval) of D and its derivatives.
_D_DERIVS = [(_D.deriv(k) if k else _D).coef[::-1].copy() for k in range(6)]

#: Wobble envelope x^5 (1 - x)^10, normalised to a peak of 1 (at x = 1/3).
_B = Polynomial([0, 0, 0, 0, 0, 1.0]) * Polynomial([1.0, -1.0]) ** 10
_B = _B / _B(1.0 / 3.0)
_B_DERIVS = [(_B.deriv(k) if k else _B).coef[::-1].copy() for k in range(3)]


@dataclass(frozen=True)
class SensorState:
    """Sensor kinematics at ``n`` times (earth frame unless stated).

    Attributes
    ----------
    t_s:
        ``(n,)`` true times (s).
    position_m, velocity_m_s, acceleration_m_s2:
        ``(n, 3)`` sensor centre.
    rotation:
        ``(n, 3, 3)`` sensor-to-earth rotation.
    angular_rate_rad_s:
        ``(n, 3)`` angular rate in the sensor frame.
    specific_force_m_s2:
        ``(n, 3)`` specific force in the sensor frame (what an ideal accelerometer reads).
    """

    t_s: np.ndarray
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    acceleration_m_s2: np.ndarray
    rotation: np.ndarray
    angular_rate_rad_s: np.ndarray
    specific_force_m_s2: np.ndarray


def settle_shape(tau_s: np.ndarray, stop_s: float, order: int = 2) -> list[np.ndarray]:
    """``D(tau)`` per unit contact velocity (s) and its derivatives up to ``order`` (<= 5).

    Zero before contact (``tau < 0``) and after the heel has stopped (``tau > stop_s``).
    """
    tau = np.asarray(tau_s, dtype=np.float64)
    on = (tau >= 0.0) & (tau <= stop_s)
    u = np.clip(tau / stop_s, 0.0, 1.0)
    out = []
    for k in range(order + 1):
        val = np.polyval(_D_DERIVS[k], u) * stop_s ** (1 - k)
        out.append(np.where(on, val, 0.0))
    return out


def wobble_shape(tau_s: np.ndarray, freq_hz: float, duration_s: float) -> list[np.ndarray]:
    """``B(tau / duration) sin(2 pi f tau)`` and its first two derivatives (0 outside)."""
    tau = np.asarray(tau_s, dtype=np.float64)
    on = (tau >= 0.0) & (tau <= duration_s)
    x = np.clip(tau / duration_s, 0.0, 1.0)
    w = 2.0 * np.pi * freq_hz
    b0, b1, b2 = (np.polyval(_B_DERIVS[k], x) / duration_s**k for k in range(3))
    s, c = np.sin(w * tau), np.cos(w * tau)
    g0 = b0 * s
    g1 = b1 * s + w * b0 * c
    g2 = b2 * s + 2.0 * w * b1 * c - w * w * b0 * s
    return [np.where(on, g, 0.0) for g in (g0, g1, g2)]


@lru_cache(maxsize=64)
def _wobble_norm(freq_hz: float, duration_s: float) -> tuple[float, float]:
    """Peak |g''| and peak |g'| of :func:`wobble_shape` for a unit coefficient."""
    tau = np.linspace(0.0, duration_s, 40001)
    _, d1, d2 = wobble_shape(tau, freq_hz, duration_s)
    return float(np.abs(d2).max()), float(np.abs(d1).max())


def _bell(x: list[np.ndarray], order: int) -> list[np.ndarray]:
    """Complete Bell polynomials B_0..B_order of x[1..order] (x[0] unused):
    d^n/dt^n exp(f(t)) = exp(f) B_n(f', ..., f^(n))."""
    one = np.ones_like(x[1])
    b = [one]
    if order >= 1:
        b.append(x[1])
    if order >= 2:
        b.append(x[2] + x[1] ** 2)
    if order >= 3:
        b.append(x[3] + 3 * x[1] * x[2] + x[1] ** 3)
    if order >= 4:
        b.append(x[4] + 4 * x[1] * x[3] + 3 * x[2] ** 2 + 6 * x[1] ** 2 * x[2] + x[1] ** 4)
    return b


def stance_pivot_state(
    t_s: np.ndarray,
    phase: np.ndarray,
    foot_pitch,
    geometry,
    stop_s: float,
    *,
    order: int = 2,
    phase_start_s: np.ndarray,
    phase_kind: np.ndarray,
    phase_pivot_m: np.ndarray,
    phase_contact_s: np.ndarray,
    phase_contact_velocity_m_s: np.ndarray,
) -> list[np.ndarray]:
    """Ankle position and its derivatives up to ``order`` (<= 4), each ``(n, 3)``, in given
    stance phases.

    ``phase`` holds each sample's phase index (any kind but SWING). The foot's rotation is
    ``rot_y(-pitch)``; the ankle is ``P + D(t) v - rot_y(-pitch) d`` with ``d`` the contact
    point relative to the ankle (heel or toe; zero in foot flat, where ``P`` is the ankle
    itself), ``P`` the final pivot and ``D v`` its settling. In the sagittal plane
    ``rot_y(-pitch) d`` is the complex number ``(d_x + i d_z) exp(i pitch)``, whose time
    derivatives are Bell polynomials in the derivatives of ``i pitch``.
    """
    t = np.asarray(t_s, dtype=np.float64)
    del phase_start_s
    kind = phase_kind[phase]
    heel, toe, _ = foot_points(geometry)
    d = np.where(
        (kind == HEEL_ROCKER)[:, None], heel, np.where((kind == TOE_ROCKER)[:, None], toe, 0.0)
    )
    dc = d[:, 0] + 1j * d[:, 2]
    th = foot_pitch(t, max(order, 1))
    e = np.exp(1j * th[0])
    bell = _bell([1j * x for x in th], order)
    settle = settle_shape(t - phase_contact_s[phase], stop_s, order)
    v = phase_contact_velocity_m_s[phase]
    out = []
    for k in range(order + 1):
        rot = dc * e * bell[k]
        a = settle[k][:, None] * v
        a[:, 0] -= rot.real
        a[:, 2] -= rot.imag
        if k == 0:
            a = a + phase_pivot_m[phase]
        out.append(a)
    return out


def ankle_state(model: LegModel, t: np.ndarray):
    """Ankle position, velocity, acceleration ``(n, 3)`` each, and the foot pitch
    ``(pitch, rate, acceleration)``."""
    fp = model.foot_pitch(t)
    phase = np.clip(np.searchsorted(model.phase_start_s, t, side="right") - 1, 0, None)
    swing = model.phase_kind[phase] == SWING
    pos = np.empty((t.size, 3))
    vel = np.empty((t.size, 3))
    acc = np.empty((t.size, 3))
    st = ~swing
    if st.any():
        p, v, a = stance_pivot_state(
            t[st],
            phase[st],
            model.foot_pitch,
            model.geometry,
            model.settle_tau_s,
            phase_start_s=model.phase_start_s,
            phase_kind=model.phase_kind,
            phase_pivot_m=model.phase_pivot_m,
            phase_contact_s=model.phase_contact_s,
            phase_contact_velocity_m_s=model.phase_contact_velocity_m_s,
        )
        pos[st], vel[st], acc[st] = p, v, a
    if swing.any():
        ts = t[swing]
        cx, cy, cz = (c(ts) for c in (model.ankle_x, model.ankle_y, model.ankle_z))
        pos[swing] = np.column_stack([cx[0], cy[0], cz[0]])
        vel[swing] = np.column_stack([cx[1], cy[1], cz[1]])
        acc[swing] = np.column_stack([cx[2], cy[2], cz[2]])
    return pos, vel, acc, fp


def toe_tip_height(model: LegModel, t: np.ndarray) -> np.ndarray:
    """``(n,)`` height of the toe tip above the floor (m)."""
    pos, _, _, (th, _, _) = ankle_state(model, t)
    _, _, tip = foot_points(model.geometry)
    return pos[:, 2] + (rot_y(-th) @ tip)[:, 2]


def _segment_motion(model: LegModel, t: np.ndarray, foot_pitch):
    """Segment rotation ``(n, 3, 3)`` with its body rate and body angular acceleration
    ``(n, 3)`` each (segment frame).

    Shank: ``R = rot_y(pitch) rot_x(roll)``, body rate ``roll' e_x + pitch' rot_x(roll)^T
    e_y``. Foot: the same with ``-pitch`` (its pitch is toe up positive) and its roll.
    """
    n = t.size
    w = np.zeros((n, 3))
    dw = np.zeros((n, 3))
    if model.mount == "foot":
        th, dth, ddth = foot_pitch
        ph, dph, ddph = -th, -dth, -ddth
        rh, drh, ddrh = model.foot_roll(t)
    else:
        ph, dph, ddph = model.shank_pitch(t)
        rh, drh, ddrh = model.shank_roll(t)
    c, s = np.cos(rh), np.sin(rh)
    w[:, 0] = drh
    w[:, 1] = dph * c
    w[:, 2] = -dph * s
    dw[:, 0] = ddrh
    dw[:, 1] = ddph * c - dph * drh * s
    dw[:, 2] = -ddph * s - dph * drh * c
    return rot_y(ph) @ rot_x(rh), w, dw


def _wobble(model: LegModel, t: np.ndarray):
    """Sum of the strap/tissue oscillations (unit direction) and its derivatives."""
    f, b = model.wobble_freq_hz, model.wobble_duration_s
    peak2, _ = _wobble_norm(f, b)
    out = [np.zeros_like(t) for _ in range(3)]
    for ti, acc in zip(model.wobble_t_s, model.wobble_acc_m_s2, strict=True):
        near = (t >= ti) & (t <= ti + b)
        if not near.any():
            continue
        c = acc / peak2
        for k, gk in enumerate(wobble_shape(t[near] - ti, f, b)):
            out[k][near] += c * gk
    return out


def evaluate_leg(model: LegModel, t_s: np.ndarray) -> SensorState:
    """Exact kinematics of the leg's sensor at times ``t_s`` (see the module docstring).

    Parameters
    ----------
    model:
        The leg.
    t_s:
        ``(n,)`` true times in seconds; outside the trial the subject stands still.

    Returns
    -------
    SensorState
    """
    t = np.asarray(t_s, dtype=np.float64)
    a_pos, a_vel, a_acc, fpitch = ankle_state(model, t)
    r, w_seg, dw_seg = _segment_motion(model, t, fpitch)
    off = model.sensor_offset_m
    d0, d1, d2 = _wobble(model, t)
    u = model.wobble_dir
    # the offset r turns with the segment: in the segment frame its velocity is w x r and
    # its acceleration dw x r + w x (w x r); rotate those to the earth frame
    wxr = np.cross(w_seg, off)
    rel_acc = np.cross(dw_seg, off) + np.cross(w_seg, wxr)
    pos = a_pos + r @ off + d0[:, None] * u
    vel = a_vel + np.einsum("nij,nj->ni", r, wxr) + d1[:, None] * u
    acc = a_acc + np.einsum("nij,nj->ni", r, rel_acc) + d2[:, None] * u
    # segment angular rate in the segment frame, then the wobble's rotation about y
    peak2, peak1 = _wobble_norm(model.wobble_freq_hz, model.wobble_duration_s)
    # alpha = k d0 has peak rate IMPACT_RATE_PER_ACC * (peak acceleration of d0)
    k_rot = IMPACT_RATE_PER_ACC * peak2 / peak1
    ra = rot_y(k_rot * d0)
    m = model.mount_matrix
    rot = r @ ra @ m
    w_inner = np.einsum("nji,nj->ni", ra, w_seg)  # ra^T w_seg
    w_inner[:, 1] += k_rot * d1
    w_sensor = w_inner @ m  # m^T w (rows)
    g = np.array([0.0, 0.0, GRAVITY_M_S2])
    f_sensor = np.einsum("nji,nj->ni", rot, acc + g)
    return SensorState(
        t_s=t,
        position_m=pos,
        velocity_m_s=vel,
        acceleration_m_s2=acc,
        rotation=rot,
        angular_rate_rad_s=w_sensor,
        specific_force_m_s2=f_sensor,
    )
