"""Walk planning: footprints and gait events of both legs, then each leg's motion model.

A straight walk along earth +x (earth z up, y to the left). Both feet start level at
x = 0, stand still, walk, and end level at ``walk_length_m``, standing still again.

Footprints
----------
Placements ``k = 1 .. N + 1`` alternate legs, the leading leg first. Placement ``k <= N``
lands ``s_k`` ahead of the other foot (its *step*); the last one brings the trailing foot
level. The first and the last step are shorter (gait initiation and termination:
factors :data:`INIT_STEP_FACTOR` and :data:`TERM_STEP_FACTOR`, assumed). ``N`` is the
whole number of steps that best fits the walk, then every step is scaled by the same
factor so that the feet end exactly at ``walk_length_m`` (the factor is within about half
a step over the walk of 1, and is recorded).

Events
------
Stride time ``T_k`` is drawn per step; leg X swings for ``(1 - stance_fraction_X) T_k``;
the two double supports share what is left. Toe off of the stepping leg follows the
other leg's initial contact by one double support. Foot flat and heel off follow initial
contact by ``foot_flat_fraction T`` and ``heel_off_fraction T``.

Each leg's motion (:class:`LegModel`) is then built from these events as C4 curves
(:mod:`pipeline.sim._design`, :mod:`pipeline.sim._curves`): shank pitch and roll, foot
pitch, and the ankle's path in swing; in stance the ankle follows the foot's rockers
exactly (heel rocker about the settling heel contact, foot flat, toe rocker about the
metatarsal heads), so the foot never slides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from pipeline.constants import STANDARD_GRAVITY_M_S2

from . import _design as D
from ._rotation import rot_y_derivs
from .kinematics import SETTLE_PEAK, stance_pivot_state
from .leg import FLAT, HEEL_ROCKER, SWING, TOE_ROCKER, LegModel, foot_points
from .params import BodyGeometry, SubjectParams, TrialConfig

__all__ = ["LegPlan", "WalkPlan", "LegModel", "plan_walk", "build_leg_model"]

DEG = math.pi / 180.0
G = STANDARD_GRAVITY_M_S2

#: First step / nominal step (gait initiation), assumed.
INIT_STEP_FACTOR = 0.6
#: Last full step / nominal step (gait termination), assumed.
TERM_STEP_FACTOR = 0.75
#: Heel rise of the leading leg at gait initiation starts this long after motion onset (s).
INIT_HEEL_RISE_DELAY_S = 0.15
#: After the last initial contact the body comes to rest over at least this time (s),
#: assumed; each shank comes upright half a stride after its last heel off.
SETTLE_S = 0.6

#: Peak forward swing rate (at mid-swing) = this factor * swing range / swing time; the
#: realised range between the swing's extremes is then a little less than the nominal.
#: 2.5 (was 1.9) gives the healthy shank a |gyr| maximum of 462 deg/s, inside the real
#: shanks' 460-508 deg/s as measured with their turn (neura-sparse-sample,
#: experiments/realism.py; without the turning strides they reach 331-339 deg/s, which
#: the simulated wearer at that walker's gait matches: 337-338).
SHANK_PEAK_RATE_FACTOR = 2.5
#: The shank's rate at contact and at toe off, relative to its mean rate over the stance:
#: quick after contact (loading response), slower in mid-stance, fastest in pre-swing
#: (knee flexion before toe off), the shape of shank angular-rate recordings (Aminian et
#: al. 2002). Set (were 1.2 and 1.8) when one ramp ran from contact to toe off; the
#: middle of the stance now comes from STANCE_FLAT_RATE.
STANCE_IC_RATE = 1.2
STANCE_TO_RATE = 1.75
#: The shank's rate over the flat foot (foot flat to heel off), relative to its mean rate
#: over the stance (contact to toe off): the heel rocker turns the shank quickly, then over
#: the flat foot (the ankle rocker) it rolls forward steadily and slower, then the forefoot
#: rocker and the knee's flexion turn it fast again. Measured on the one real shank walker
#: (neura-sparse-sample, the Vicon knee and ankle centres; contact at the foot sensor's
#: impact peak, foot flat and heel off at the ends of its hand-reviewed stance flags; its
#: ten straight strides): 35-50 deg/s over the flat foot (mean 39, SD 8) against about
#: 77 deg/s over the stance. One ramp from contact to toe off instead dipped to a third of
#: the stance's mean in mid-stance (24 deg/s at that walker's gait), where a
#: zero-velocity update looks at the shank. Each stance draws its own factor (SD 0.2 of
#: it, as the walker's strides vary); the turn left over goes to the heel and forefoot
#: rockers.
STANCE_FLAT_RATE = 0.5
STANCE_FLAT_RATE_CV = 0.2
#: Over the flat foot the shank's rate rises (the body moves over the foot): from
#: ``1 - STANCE_FLAT_RISE`` to ``1 + STANCE_FLAT_RISE`` times its mean there (the real
#: walker's rate a quarter and three quarters into its flags: 1.1-1.7 times higher at the
#: later; 1.35 at 0.15).
STANCE_FLAT_RISE = 0.15
#: Swing fractions of the foot's plantar-flexed minimum and toe-up maximum.
FOOT_SWING_MIN_AT = 0.20
FOOT_SWING_MAX_AT = 0.80
#: Foot pitch at toe off and at contact as shares of the swing's minimum and maximum.
FOOT_TO_SHARE = 0.85
FOOT_IC_SHARE = 0.85
#: The toe tip must clear the floor from this swing fraction on (minimum toe clearance
#: is reported from here to 0.85; it occurs about mid-swing); before, the metatarsal
#: heads must, with a smooth hand-over from 0.30.
TOE_CLEARANCE_WINDOW_START = 0.45
#: Swing fractions of the ankle's peak height and of minimum toe clearance.
ANKLE_PEAK_AT = 0.30
TOE_CLEARANCE_AT = 0.62
#: Direction of the heel's velocity at contact: this far below the walking direction.
HEEL_CONTACT_ANGLE_DEG = 30.0

#: Impact per floor: the time (s) in which the floor stops the heel (see
#: :func:`pipeline.sim.kinematics.settle_shape`), the soft-tissue/strap oscillation's
#: frequency (Hz) and duration (s). Assumed (see the package docstring).
FLOOR_IMPACT = {
    "hard": (0.048, 22.0, 0.15),
    "soft": (0.096, 11.0, 0.25),
}
#: Peak acceleration of the strap/tissue/shoe oscillation relative to the heel's
#: stopping deceleration, per mount. Assumed: a sensor on the shoe, next to the impact,
#: rings harder than a plate strapped to the shank (foot-worn recordings show heel-strike
#: peaks of 5-8 g, shank-worn ones a few g).
WOBBLE_GAIN = {"shank": 0.4, "foot": 0.8}


@dataclass(frozen=True)
class LegPlan:
    """One leg's events and per-stride parameters.

    Swing ``j`` runs from ``to_s[j]`` to ``ic_s[j]``; heel off ``ho_s[j]`` precedes it and
    foot flat ``ff_s[j]`` follows it. ``footprint_m[j]`` is where the foot stands before
    swing ``j`` (``[0]``: the start), ``footprint_m[j + 1]`` where it lands.
    """

    side: str
    ho_s: np.ndarray
    to_s: np.ndarray
    ic_s: np.ndarray
    ff_s: np.ndarray
    footprint_m: np.ndarray
    stride_time_s: np.ndarray
    shape_scale: np.ndarray
    shank_min_rad: np.ndarray
    shank_max_rad: np.ndarray
    foot_min_rad: np.ndarray
    foot_max_rad: np.ndarray
    ankle_peak_m: np.ndarray
    toe_clearance_m: np.ndarray
    circumduction_m: np.ndarray
    contact_velocity_m_s: np.ndarray
    rest_s: float
    stance_roll_rad: np.ndarray | None = None  # (n,) roll through the stance after swing j
    #: (n,) the shank's rate over the flat foot in the stance after swing j, relative to
    #: its mean over that stance (drawn by plan_walk about STANCE_FLAT_RATE)
    stance_flat_rate: np.ndarray | None = None

    @property
    def n_swings(self) -> int:
        return int(self.ic_s.size)


@dataclass(frozen=True)
class WalkPlan:
    """Both legs' plans and the trial's timeline (true seconds from the IMU's first sample)."""

    legs: dict
    leading_side: str
    t_motion_s: float
    t_settle_s: float
    t_end_s: float
    walk_length_m: float
    step_scale: float
    n_steps: int


def _other(side: str) -> str:
    return "right" if side == "left" else "left"


def _jitter(rng: np.random.Generator, sd: float, n: int, floor: float) -> np.ndarray:
    """``n`` factors ``1 + sd z`` (z standard normal) within ``[floor, 2 - floor]``; ones,
    and no draw, when ``sd`` is 0 (so that a preset with the jitter off draws as before)."""
    if sd <= 0.0:
        return np.ones(n)
    return np.clip(1.0 + sd * rng.standard_normal(n), floor, 2.0 - floor)


def plan_walk(subject: SubjectParams, config: TrialConfig, rng: np.random.Generator) -> WalkPlan:
    """Draw footprints and events for one straight walk.

    Parameters
    ----------
    subject:
        The wearer.
    config:
        Walk length, standing times, leading leg, floor, heel-strike scale, mount.
    rng:
        Source of the stride-to-stride variability.

    Returns
    -------
    WalkPlan
    """
    lead = config.leading_side
    trail = _other(lead)
    gp = {"left": subject.left, "right": subject.right}
    d_total = config.walk_length_m

    def leg_of(k: int) -> str:  # placement k = 1, 2, ...
        return lead if k % 2 == 1 else trail

    def base_steps(n: int) -> np.ndarray:
        b = np.array([gp[leg_of(k)].step_length_m for k in range(1, n + 1)])
        b[0] *= INIT_STEP_FACTOR
        b[-1] *= TERM_STEP_FACTOR
        return b

    best_n, best_err = 3, math.inf
    for n in range(3, 400):
        tot = base_steps(n).sum()
        err = abs(math.log(d_total / tot))
        if err < best_err:
            best_n, best_err = n, err
        if tot > 1.5 * d_total:
            break
    n_steps = best_n
    base = base_steps(n_steps)
    sd = np.array([gp[leg_of(k)].step_length_sd_m for k in range(1, n_steps + 1)])
    steps = base + sd * rng.standard_normal(n_steps)
    steps = np.maximum(steps, 0.3 * base)
    step_scale = d_total / steps.sum()
    steps = steps * step_scale
    x_place = np.concatenate([np.cumsum(steps), [d_total]])
    x_place[-2] = d_total  # exact: both feet end level at the walk length
    n_place = n_steps + 1
    y_place = np.empty(n_place)
    for k in range(1, n_place + 1):
        g = gp[leg_of(k)]
        last_two = k >= n_place - 1
        y_place[k - 1] = g.lateral_offset_m + (
            0.0 if last_two else g.lateral_sd_m * rng.standard_normal()
        )

    # timing
    t_mean, t_sd = subject.stride_time_s, subject.stride_time_sd_s
    t_k = np.maximum(t_mean + t_sd * rng.standard_normal(n_place), 0.6 * t_mean)
    sw = {s: (1.0 - gp[s].stance_fraction) * t_k for s in ("left", "right")}
    t0 = config.stand_start_s
    ic = np.empty(n_place)
    to = np.empty(n_place)
    ho = np.empty(n_place)
    for k in range(1, n_place + 1):
        i = k - 1
        leg = leg_of(k)
        g = gp[leg]
        heel_rise = (g.stance_fraction - g.heel_off_fraction) * t_k[i]
        heel_rise *= float(_jitter(rng, g.heel_rise_sd, 1, 0.5)[0])
        if k == 1:
            ho[i] = t0 + INIT_HEEL_RISE_DELAY_S
            to[i] = ho[i] + 0.8 * heel_rise
        else:
            dsup = 0.5 * (t_k[i] - sw["left"][i] - sw["right"][i])
            to[i] = ic[i - 1] + dsup
            ho[i] = max(to[i] - heel_rise, t0 + 0.05)
        ic[i] = to[i] + sw[leg][i]
    # each leg comes to rest half a stride after its last heel off would have been; the
    # trial's final standing starts when both have
    rest = {}
    for side in ("left", "right"):
        k_last = max(k for k in range(1, n_place + 1) if leg_of(k) == side) - 1
        rest[side] = ic[k_last] + (gp[side].heel_off_fraction + 0.5) * t_k[k_last]
    t_settle = max(ic[-1] + SETTLE_S, *rest.values())
    t_end = t_settle + config.stand_end_s

    stride_len = subject.stride_length_m
    phi_st = subject.stand_still_deg * DEG
    c_ang = HEEL_CONTACT_ANGLE_DEG * DEG
    legs = {}
    for side in ("left", "right"):
        g = gp[side]
        idx = np.array([k - 1 for k in range(1, n_place + 1) if leg_of(k) == side])
        n = idx.size
        fp = np.empty((n + 1, 2))
        fp[0] = (0.0, g.lateral_offset_m)
        fp[1:, 0] = x_place[idx]
        fp[1:, 1] = y_place[idx]
        disp = np.diff(fp[:, 0])
        # gait initiation/termination: shorter displacements swing less (towards standing)
        scale = np.clip(disp / stride_len, 0.5, 1.0)
        a_sd = g.angle_sd_deg * DEG

        def jit(mean_rad, n=n, a_sd=a_sd):
            return mean_rad + a_sd * rng.standard_normal(n)

        sh_amp = g.shank_swing_amplitude_deg * DEG * (1.0 + 0.03 * rng.standard_normal(n))
        # the forward minimum of terminal swing lies a little below the pitch at contact
        sh_min = jit(g.shank_ic_deg * DEG) - 2.0 * DEG
        sh_max = sh_min + sh_amp
        ft_max = jit(g.foot_swing_max_deg * DEG)
        ft_min = ft_max - g.foot_swing_amplitude_deg * DEG * (1.0 + 0.03 * rng.standard_normal(n))
        speed = (
            g.heel_contact_speed_m_s
            * config.heel_strike_scale
            * np.maximum(1.0 + g.heel_strike_sd * rng.standard_normal(n), 0.2)
        )
        ff = ic[idx] + g.foot_flat_fraction * t_k[idx] * _jitter(rng, g.foot_flat_sd, n, 0.4)
        # foot flat stays before the next heel off (half way to it at the latest)
        ho_next = np.append(ho[idx][1:], np.inf)
        ff = np.minimum(ff, 0.5 * (ic[idx] + ho_next))
        roll = g.stance_roll_deg * DEG * _jitter(rng, g.stance_roll_sd, n, 0.0)
        vland = np.column_stack([speed * math.cos(c_ang), np.zeros(n), -speed * math.sin(c_ang)])
        legs[side] = LegPlan(
            side=side,
            ho_s=ho[idx],
            to_s=to[idx],
            ic_s=ic[idx],
            ff_s=ff,
            footprint_m=fp,
            stride_time_s=t_k[idx],
            shape_scale=scale,
            shank_min_rad=phi_st + scale * (sh_min - phi_st),
            shank_max_rad=phi_st + scale * (sh_max - phi_st),
            foot_min_rad=scale * ft_min,
            foot_max_rad=scale * ft_max,
            ankle_peak_m=np.full(n, g.ankle_swing_height_m),
            toe_clearance_m=np.maximum(
                g.toe_clearance_m * (1.0 + 0.25 * rng.standard_normal(n)), 0.004
            ),
            circumduction_m=np.full(n, g.circumduction_m),
            stance_roll_rad=roll,
            contact_velocity_m_s=vland,
            rest_s=float(rest[side]),
        )
    # each stance's rate over the flat foot (drawn after the rest, so that the plan's
    # other draws do not depend on it)
    for side in ("left", "right"):
        k = STANCE_FLAT_RATE * _jitter(rng, STANCE_FLAT_RATE_CV, legs[side].n_swings, 0.5)
        legs[side] = replace(legs[side], stance_flat_rate=k)
    return WalkPlan(
        legs=legs,
        leading_side=lead,
        t_motion_s=t0,
        t_settle_s=t_settle,
        t_end_s=t_end,
        walk_length_m=d_total,
        step_scale=step_scale,
        n_steps=n_steps,
    )


# ----------------------------------------------------------------------------- leg model


def _lowest_point(pitch_rad: np.ndarray, u: np.ndarray, geo: BodyGeometry) -> np.ndarray:
    """Height of the foot's lowest point relative to the ankle at swing fractions ``u``.

    The heel or the toe; the model's toe is rigid, so until the toe-clearance window it
    is the metatarsal heads that count (a real toe bends away), handing over smoothly to
    the toe tip by the window's start.
    """
    heel, mtp, tip = foot_points(geo)
    r = rot_y_derivs(-np.asarray(pitch_rad))[0]
    share = np.clip((u - 0.30) / (TOE_CLEARANCE_WINDOW_START - 0.30), 0.0, 1.0)
    share = share * share * (3.0 - 2.0 * share)
    toe = (1.0 - share) * (r @ mtp)[:, 2] + share * (r @ tip)[:, 2]
    return np.minimum(toe, (r @ heel)[:, 2])


def mount_matrix(mount: str, side: str) -> np.ndarray:
    """Sensor axes (columns) in the segment frame.

    Shank (board flat on the lateral side of the shank): sensor x up the shank, sensor z
    out of the plate (lateral), y completing a right-handed frame (anterior on the left
    leg, posterior on the right). Foot (instep): sensor x forward, y left, z up.
    """
    ex, ey, ez = np.eye(3)
    if mount == "foot":
        return np.eye(3)
    if side == "left":
        return np.stack([ez, ex, ey], axis=1)
    return np.stack([ez, -ex, -ey], axis=1)


def build_leg_model(
    plan: WalkPlan, side: str, subject: SubjectParams, config: TrialConfig
) -> LegModel:
    """Turn a leg's events into curves and rocker phases (see the module docstring)."""
    lp: LegPlan = plan.legs[side]
    geo = subject.geometry
    n = lp.n_swings
    t_end = plan.t_end_s
    t0 = plan.t_motion_s
    sw = lp.ic_s - lp.to_s
    out = 1.0 if side == "left" else -1.0
    phi_st = subject.stand_still_deg * DEG
    # --- segment angles: designed pieces, joined with four continuous derivatives ----
    ft_args = [
        (
            lp.to_s[j] + FOOT_SWING_MAX_AT * sw[j],
            lp.to_s[j] + FOOT_SWING_MIN_AT * sw[j],
            lp.foot_max_rad[j],
            lp.foot_min_rad[j],
        )
        for j in range(n)
    ]

    def now(t):
        return (t, t)

    # shank pitch: chained ramps (each meets the next with zero acceleration, jerk and
    # snap, so the whole is C4). Stance: the shank rolls forward over the foot, its rate
    # STANCE_IC_RATE times its mean at contact, slowest in mid-stance, STANCE_TO_RATE
    # times the mean at toe off; swing: its rate turns smoothly from the stance's to the
    # peak forward rate
    # at mid-swing and back to the next stance's at contact (two sigmoids, no bump).
    t_mid = lp.to_s + 0.5 * sw
    w_peak = SHANK_PEAK_RATE_FACTOR * (lp.shank_max_rad - lp.shank_min_rad) / sw
    phi_ic = lp.shank_min_rad + 2.0 * DEG
    h1 = t_mid - lp.to_s
    h2 = lp.ic_s - t_mid
    v_to = np.full(n, 100.0 * DEG)
    v_ic = np.full(n, 100.0 * DEG)
    for _ in range(8):  # fixed point: stance end rates <-> pitch at toe off
        phi_to = phi_ic + 0.5 * h1 * (w_peak - v_to) + 0.5 * h2 * (w_peak - v_ic)
        v_to[0] = 1.2 * (phi_to[0] - phi_st) / (lp.to_s[0] - t0)
        for j in range(1, n):
            mean = (phi_to[j] - phi_ic[j - 1]) / (lp.to_s[j] - lp.ic_s[j - 1])
            v_to[j] = STANCE_TO_RATE * mean
            v_ic[j - 1] = STANCE_IC_RATE * mean
        v_ic[-1] = max(0.0, 1.2 * (phi_st - phi_ic[-1]) / (lp.rest_s - lp.ic_s[-1]))
    if (v_to <= 0).any():
        raise ValueError(
            f"{side} leg: the shank would roll backwards in stance; check the swing range and stance time"
        )
    phi_mid = phi_to + 0.5 * h1 * (v_to - w_peak)
    pieces, windows = [D.hold(phi_st)], []
    pieces.append(D.ramp(t0, phi_st, 0.0, lp.to_s[0], phi_to[0], v_to[0]))
    windows.append(now(t0))
    for j in range(n):
        pieces += [
            D.ramp(lp.to_s[j], phi_to[j], v_to[j], t_mid[j], phi_mid[j], -w_peak[j]),
            D.ramp(t_mid[j], phi_mid[j], -w_peak[j], lp.ic_s[j], phi_ic[j], v_ic[j]),
        ]
        windows += [now(lp.to_s[j]), now(t_mid[j]), now(lp.ic_s[j])]
        if j + 1 < n:
            # contact -> foot flat -> heel off -> toe off, steady over the flat foot; the
            # rockers' pieces take the rest of the turn with the same bump (the rate over
            # their ends' mean), so neither runs backwards
            t_ic, t_ff, t_ho, t_to = lp.ic_s[j], lp.ff_s[j], lp.ho_s[j + 1], lp.to_s[j + 1]
            turn = phi_to[j + 1] - phi_ic[j]
            v_flat = lp.stance_flat_rate[j] * turn / (t_to - t_ic)
            v_ff, v_ho = (1.0 - STANCE_FLAT_RISE) * v_flat, (1.0 + STANCE_FLAT_RISE) * v_flat
            h_a, h_b = t_ff - t_ic, t_to - t_ho
            base_a, base_b = 0.5 * (v_ic[j] + v_ff), 0.5 * (v_ho + v_to[j + 1])
            bump = (turn - v_flat * (t_ho - t_ff) - h_a * base_a - h_b * base_b) / (h_a + h_b)
            phi_ff = phi_ic[j] + h_a * (base_a + bump)
            phi_ho = phi_ff + v_flat * (t_ho - t_ff)
            pieces += [
                D.ramp(t_ic, phi_ic[j], v_ic[j], t_ff, phi_ff, v_ff),
                D.ramp(t_ff, phi_ff, v_ff, t_ho, phi_ho, v_ho),
                D.ramp(t_ho, phi_ho, v_ho, t_to, phi_to[j + 1], v_to[j + 1]),
            ]
            windows += [now(t_ff), now(t_ho)]
        else:
            pieces.append(D.ramp(lp.ic_s[j], phi_ic[j], v_ic[j], lp.rest_s, phi_st, 0.0))
    pieces.append(D.hold(phi_st))
    windows.append(now(lp.rest_s))
    shank_pitch = D.compose(pieces, windows, t_end)

    # segment roll: in each walking stance (contact to the next toe off) the shank and
    # the foot roll sideways by the stance roll (the foot everts, the shank sways over
    # it), an S-curve fastest in mid-stance, where the sagittal rates are slowest, so the
    # segments are never still; in swing they roll back (the shank outward first:
    # circumduction tilts it in swing). The first stance (standing) and the last one
    # (to rest) do not roll.
    a_st = out * lp.stance_roll_rad

    def roll_curve(swing_peak: np.ndarray):
        pieces, windows = [D.hold(0.0)], []
        for j in range(n):
            back = a_st[j - 1] if j > 0 else 0.0
            pieces.append(D.swing_bump(lp.to_s[j], lp.ic_s[j], back, 0.0, swing_peak[j]))
            windows.append(now(lp.to_s[j]))
            if j + 1 < n:
                pieces.append(D.ramp(lp.ic_s[j], 0.0, 0.0, lp.to_s[j + 1], a_st[j], 0.0))
            else:
                pieces.append(D.hold(0.0))
            windows.append(now(lp.ic_s[j]))
        return D.compose(pieces, windows, t_end)

    shank_roll = roll_curve(out * np.arctan2(lp.circumduction_m, 0.85))
    foot_roll = roll_curve(np.zeros(n))

    # foot pitch: four ramps per cycle, each meeting the next with zero acceleration,
    # jerk and snap (C4): rolling from flat onto the toe (toe-down all the way), on
    # through the swing's plantar-flexed minimum to the fastest dorsiflexion at mid-swing,
    # through the toe-up maximum of terminal swing to contact, and down off the heel to
    # flat (toe-up all the way). The rocker ramps' end rates are 1.5 times their mean, so
    # they stay monotone (no sign change while the foot rolls on a toe or a heel).
    pieces, windows = [D.hold(0.0)], []
    for j in range(n):
        t_hi, t_lo, y_hi, y_lo = ft_args[j]
        th_to = FOOT_TO_SHARE * y_lo
        th_ic = FOOT_IC_SHARE * y_hi
        h_a, h_d = lp.to_s[j] - lp.ho_s[j], lp.ff_s[j] - lp.ic_s[j]
        w_to = 1.5 * th_to / h_a
        w_ic = -1.5 * th_ic / h_d
        tm = lp.to_s[j] + 0.5 * sw[j]
        h_b, h_c = tm - lp.to_s[j], lp.ic_s[j] - tm
        w_mid = (th_ic - th_to - 0.5 * h_b * w_to - 0.5 * h_c * w_ic) / (0.5 * (h_b + h_c))
        th_mid = th_to + 0.5 * h_b * (w_to + w_mid)
        pieces += [
            D.ramp(lp.ho_s[j], 0.0, 0.0, lp.to_s[j], th_to, w_to),
            D.ramp(lp.to_s[j], th_to, w_to, tm, th_mid, w_mid),
            D.ramp(tm, th_mid, w_mid, lp.ic_s[j], th_ic, w_ic),
            D.ramp(lp.ic_s[j], th_ic, w_ic, lp.ff_s[j], 0.0, 0.0),
            D.hold(0.0),
        ]
        windows += [now(lp.ho_s[j]), now(lp.to_s[j]), now(tm), now(lp.ic_s[j]), now(lp.ff_s[j])]
    foot_pitch = D.compose(pieces, windows, t_end)

    # --- ankle: stance phases (rockers about settling pivots) and swing curves ---------
    heel_d, toe_d, tip_d = foot_points(geo)
    fp3 = np.column_stack([lp.footprint_m, np.full(n + 1, geo.ankle_height_m)])
    zero3 = np.zeros(3)
    starts, kinds, pivots, t_con, v_con = [0.0], [FLAT], [fp3[0]], [0.0], [zero3]
    for j in range(n):
        prev_t = lp.ic_s[j - 1] if j > 0 else 0.0
        prev_v = lp.contact_velocity_m_s[j - 1] if j > 0 else zero3
        starts += [lp.ho_s[j], lp.to_s[j], lp.ic_s[j], lp.ff_s[j]]
        kinds += [TOE_ROCKER, SWING, HEEL_ROCKER, FLAT]
        pivots += [fp3[j] + toe_d, zero3, fp3[j + 1] + heel_d, fp3[j + 1]]
        t_con += [prev_t, lp.to_s[j], lp.ic_s[j], lp.ic_s[j]]
        v_con += [prev_v, zero3, lp.contact_velocity_m_s[j], lp.contact_velocity_m_s[j]]
    phase_start = np.array(starts)
    if not (np.diff(phase_start) > 0).all():
        raise ValueError(
            f"{side} leg: gait events out of order (check stance fractions and foot flat/heel off)"
        )
    phases = dict(
        phase_start_s=phase_start,
        phase_kind=np.array(kinds, dtype=np.int64),
        phase_pivot_m=np.array(pivots),
        phase_contact_s=np.array(t_con),
        phase_contact_velocity_m_s=np.array(v_con),
    )
    tau_s, f_hz, wob_s = FLOOR_IMPACT[config.floor]
    # the swing curves start and end on the stance motion: toe rocker at toe off (phase
    # 1 + 4 j), heel rocker at initial contact (phase 3 + 4 j)
    st_to = stance_pivot_state(
        lp.to_s, 1 + 4 * np.arange(n), foot_pitch, geo, tau_s, order=4, **phases
    )
    st_ic = stance_pivot_state(
        lp.ic_s, 3 + 4 * np.arange(n), foot_pitch, geo, tau_s, order=4, **phases
    )
    # Swing: per coordinate a polynomial that meets the stance motion at toe off and
    # contact with four continuous derivatives and is shaped in between (D.bridge) by a
    # nominal profile; y needs no fitting (the foot line is constant in stance). In stance
    # the curves follow the rockers too (the kinematics evaluates the rockers there
    # directly), so that the sampled curve is consistent at the joins.
    memo: dict = {}

    def stance_all(t):
        key = (t.size, float(t[0]), float(t[-1]))
        if key not in memo:
            ph = np.clip(np.searchsorted(phases["phase_start_s"], t, side="right") - 1, 0, None)
            ph = np.where(phases["phase_kind"][ph] == SWING, ph - 1, ph)  # (joins only)
            memo[key] = np.stack(
                stance_pivot_state(t, ph, foot_pitch, geo, tau_s, order=4, **phases)
            )
        return memo[key]

    def stance_piece(c):
        def f(t):
            return stance_all(t)[:, :, c]

        return f

    x_pieces, y_pieces, z_pieces = [stance_piece(0)], [stance_piece(1)], [stance_piece(2)]
    windows = []
    for j in range(n):
        h = sw[j]
        t_a, t_b = lp.to_s[j], lp.ic_s[j]
        ends = [x[j] for x in st_to], [x[j] for x in st_ic]  # (5, 3) each
        # x: forward speed from toe-off speed to contact speed, plus a bump carrying the
        # rest of the distance
        at_to = [np.array([ends[0][k][c] for k in range(5)]) for c in range(3)]
        at_ic = [np.array([ends[1][k][c] for k in range(5)]) for c in range(3)]
        nominal_x = D.progression(t_a, at_to[0][0], at_to[0][1], t_b, at_ic[0][0], at_ic[0][1])
        t_fx = t_a + np.array([0.3, 0.5, 0.7]) * h
        xp = D.bridge(t_a, at_to[0], t_b, at_ic[0], t_fx, nominal_x(t_fx)[0])
        # y: from one foot line to the next, bulging outward (circumduction)
        yp = D.swing_bump(t_a, t_b, ends[0][0][1], ends[1][0][1], out * lp.circumduction_m[j])
        # z: a nominal height profile (up to the peak ankle height early, down towards
        # mid-swing, to contact), raised until the foot's lowest point (toe or heel at the
        # foot's pitch then) clears the floor by the toe clearance throughout
        u_fit = np.array([ANKLE_PEAK_AT, 0.46, TOE_CLEARANCE_AT, 0.8])
        z_peak = geo.ankle_height_m + lp.shape_scale[j] * (lp.ankle_peak_m[j] - geo.ankle_height_m)
        z_fit = np.interp(
            u_fit,
            [0.0, ANKLE_PEAK_AT, TOE_CLEARANCE_AT, 1.0],
            [at_to[2][0], z_peak, 0.5 * (z_peak + at_ic[2][0]), at_ic[2][0]],
        )
        u_chk = np.linspace(0.25, 0.95, 71)
        low = _lowest_point(foot_pitch(t_a + u_chk * h)[0], u_chk, geo)
        # the clearance asked for grows from 0 after toe off and shrinks to 0 at contact
        need = lp.toe_clearance_m[j] * np.clip(
            np.minimum((u_chk - 0.25) / 0.2, (0.9 - u_chk) / 0.1), 0.0, 1.0
        )
        m_z, b_z = D.bridge_map(t_a, at_to[2], t_b, at_ic[2], t_a + u_fit * h, t_a + u_chk * h)
        for _ in range(40):
            gap = m_z @ z_fit + b_z + low - need
            worst = int(np.argmin(gap))
            if gap[worst] >= -1e-3:
                break
            k = int(np.argmin(np.abs(u_fit - u_chk[worst])))
            z_fit[k] += 1.3 * (-gap[worst])
        else:
            raise ValueError(f"{side} leg: swing {j}: cannot lift the foot clear of the floor")
        zp = D.bridge(t_a, at_to[2], t_b, at_ic[2], t_a + u_fit * h, z_fit)
        for lst, piece, c in ((x_pieces, xp, 0), (y_pieces, yp, 1), (z_pieces, zp, 2)):
            lst.append(piece)
            lst.append(stance_piece(c))
        windows += [(t_a, t_a), (t_b, t_b)]
    ankle = [D.compose(p, windows, t_end) for p in (x_pieces, y_pieces, z_pieces)]

    # --- sensor placement and strap/tissue oscillation -------------------------------
    if config.mount == "shank":
        offset = np.array([0.0, out * geo.shank_sensor_lateral_m, geo.shank_sensor_height_m])
    else:
        offset = np.array([geo.instep_forward_m, 0.0, geo.instep_up_m])
    # peak stopping deceleration of the settle shape is SETTLE_PEAK * speed / tau
    speed = np.linalg.norm(lp.contact_velocity_m_s, axis=1)
    wobble = WOBBLE_GAIN[config.mount] * SETTLE_PEAK * speed / tau_s
    vdir = np.array(
        [math.cos(HEEL_CONTACT_ANGLE_DEG * DEG), 0.0, -math.sin(HEEL_CONTACT_ANGLE_DEG * DEG)]
    )
    return LegModel(
        side=side,
        mount=config.mount,
        geometry=geo,
        shank_pitch=shank_pitch,
        shank_roll=shank_roll,
        foot_roll=foot_roll,
        foot_pitch=foot_pitch,
        ankle_x=ankle[0],
        ankle_y=ankle[1],
        ankle_z=ankle[2],
        **phases,
        sensor_offset_m=offset,
        mount_matrix=mount_matrix(config.mount, side),
        settle_tau_s=tau_s,
        wobble_t_s=lp.ic_s.copy(),
        wobble_acc_m_s2=wobble,
        wobble_dir=vdir,
        wobble_freq_hz=f_hz,
        wobble_duration_s=wob_s,
    )
