"""Fixed-shape data of legs for the twin: padding, masks and what the runtime decides once.

Structure is fixed when a study is built (array shapes, the initial rest, the initial
contacts that the runtime detector finds, the edge extension of the stance filters);
everything that is fitted (threshold, effective rate, scale) stays a traced number, so a
new value never recompiles. Legs of different lengths share one buffer length ``m``
through padding and masks, so that trials can be ``vmap``-ed.

Buffer layout per leg (``P`` = edge extension length, ``n`` valid samples)::

    [ P extension | n samples | P extension | padding ... ]   length m = P + N + P

The IMU arrays (``acc``, ``gyr``) are stored without the leading extension: sample ``t``
of the recording is index ``t``; padding is a sensor at rest (no NaN can arise there).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pipeline.constants import GRAVITY_M_S2
from pipeline.params import LegParams
from pipeline.process import process_leg
from pipeline.stance import REST_PADLEN, rest_level

from ._jax import jnp

__all__ = ["Extension", "LegData", "build_leg", "stack_legs", "pad_length"]


class Extension(NamedTuple):
    """A linear rule that fills the extension samples of a buffer from its valid part:
    ``out[t] = ca[t] * r[ia[t]] + cb[t] * r[ib[t]] + c0[t]`` (identity on valid samples)."""

    ia: np.ndarray
    ib: np.ndarray
    ca: np.ndarray
    cb: np.ndarray
    c0: np.ndarray
    end_ext: np.ndarray  # scalar int: index of the last extension sample

    def extend(self, r):
        return self.ca * r[self.ia] + self.cb * r[self.ib] + self.c0


def pad_length(edge: str) -> int:
    return {"rest": REST_PADLEN, "matlab": 3, "scipy": 6}[edge]


def _extension(n: int, m: int, edge: str, level: float | None) -> Extension:
    p = pad_length(edge)
    t = np.arange(m)
    ia = t.copy()
    ib = t.copy()
    ca = np.ones(m)
    cb = np.zeros(m)
    c0 = np.zeros(m)
    first, last = p, p + n - 1
    if edge == "rest":
        outside = (t < p) | (t > last)
        ca[outside] = 0.0
        c0[outside] = level
        ia[outside] = first
        ib[outside] = first
    else:
        p = min(p, n - 1)
        for j in range(p):  # start: 2 x[0] - x[p - j]
            ia[j], ca[j], ib[j], cb[j] = first, 2.0, first + p - j, -1.0
        for j in range(m - last - 1):  # end: 2 x[n-1] - x[n-2-j], repeated past the pad
            k = min(j, p - 1)
            ia[last + 1 + j], ca[last + 1 + j] = last, 2.0
            ib[last + 1 + j], cb[last + 1 + j] = last - 1 - k, -1.0
    return Extension(ia, ib, ca, cb, c0, np.asarray(last + pad_length(edge)))


class LegData(NamedTuple):
    """One leg, padded to buffer length; stackable along a leading axis."""

    acc: np.ndarray  # (N, 3) m/s^2, padded with rest
    gyr: np.ndarray  # (N, 3) rad/s, bias not removed
    mag_ext: np.ndarray  # (m,) extended |a| (high-pass input), or in 'rest' mode the
    # extended deviation from the rest level (low-pass input)
    ext_hp: Extension
    ext_lp: Extension
    n: np.ndarray  # scalar int: valid samples
    valid: np.ndarray  # (N,) bool
    init_mask: np.ndarray  # (N,) float, 1 on the initial rest
    contacts: np.ndarray  # (K,) int, padded with 0
    contact_mask: np.ndarray  # (K,) bool
    stride_mask: np.ndarray  # (K-1,) bool: stride k from contact k to k+1 exists
    stride_trusted: np.ndarray  # (K-1,) bool: the runtime did not flag it
    pivot_r: np.ndarray  # (3,) ankle-to-sensor vector of the pivot-aware update (sensor frame)
    q_init: np.ndarray  # (4,) the AHRS's converged start at fs_build (the runtime's own loop)
    dq_init_dfs: np.ndarray  # (4,) its derivative with respect to the rate, per Hz
    fs_build: np.ndarray  # scalar: the rate the structure was built at


def build_leg(
    acc_m_s2: np.ndarray,
    gyr_rad_s: np.ndarray,
    fs_hz: float,
    params: LegParams,
    *,
    n_buffer: int | None = None,
    n_contacts: int | None = None,
    ic_feature: str = "jerkage",
    result=None,
) -> LegData:
    """Run the runtime once at ``params`` to fix the structure; pad to ``n_buffer``.

    ``result``: the runtime's result at ``fs_hz`` and ``params`` (and ``ic_feature``),
    where the caller has it already; it is not run again."""
    n = acc_m_s2.shape[0]
    N = n if n_buffer is None else n_buffer
    if N < n:
        raise ValueError(f"buffer {N} shorter than the recording ({n})")
    res = result
    if res is None:
        res = process_leg(acc_m_s2, gyr_rad_s, fs_hz, params, ic_feature=ic_feature)
    if res.bouts.shape[0] != 1:
        from pipeline.errors import FitError

        raise FitError(
            f"at threshold {params.stationary_threshold_m_s2:.3g} m/s^2 and {fs_hz:.6g} Hz the"
            f" runtime splits this recording into {res.bouts.shape[0]} walking bouts (a rest"
            " of 5 s or more inside it); the fit handles one bout per recording: cut the"
            " recording at the rest, or check the stationary threshold"
        )
    p = pad_length(params.filter_edge)
    m = p + N + p
    mag = np.linalg.norm(acc_m_s2, axis=1)
    if params.filter_edge == "rest":
        # the deviation from the rest level is data only; the low-pass input is ready
        dev = np.abs(mag - rest_level(mag, fs_hz))
        ext_lp = _extension(n, m, "rest", rest_level(dev, fs_hz))
        ext_hp = ext_lp
        buf = np.zeros(m)
        buf[p : p + n] = dev
    else:
        ext_hp = _extension(n, m, params.filter_edge, None)
        ext_lp = ext_hp
        buf = np.zeros(m)
        buf[p : p + n] = mag
    mag_ext = ext_hp.extend(buf)
    acc = np.tile([0.0, 0.0, GRAVITY_M_S2], (N, 1))
    acc[:n] = acc_m_s2
    gyr = np.zeros((N, 3))
    gyr[:n] = gyr_rad_s
    from pipeline.orientation import initial_rest

    s, e = initial_rest(res.stance, fs_hz, params.init_rest_max_s)
    from pipeline.process import pivot_vector

    pivot_r = pivot_vector(params, acc_m_s2, (s, e))
    q_init, dq_init = _initial_quaternion(acc_m_s2[s:e].mean(axis=0), fs_hz, params)
    init = np.zeros(N)
    init[s:e] = 1.0
    ic = res.contacts
    K = ic.size if n_contacts is None else n_contacts
    if K < ic.size:
        raise ValueError(f"{ic.size} contacts do not fit in {K} slots")
    contacts = np.zeros(K, dtype=np.int64)
    contacts[: ic.size] = ic
    cmask = np.zeros(K, dtype=bool)
    cmask[: ic.size] = True
    smask = cmask[1:] & cmask[:-1]
    trusted = np.zeros(max(K - 1, 0), dtype=bool)
    trusted[: res.strides.n] = res.strides.trusted
    return LegData(
        acc,
        gyr,
        mag_ext,
        ext_hp,
        ext_lp,
        np.asarray(n),
        np.arange(N) < n,
        init,
        contacts,
        cmask,
        smask,
        trusted,
        pivot_r,
        q_init,
        dq_init,
        np.asarray(float(fs_hz)),
    )


def _initial_quaternion(init_acc: np.ndarray, fs_hz: float, params: LegParams):
    """The AHRS's start at ``fs_hz`` and its derivative with respect to the rate.

    The start is the fixed point of 2000 updates on the first rest's mean acceleration;
    it depends on the rate only through the residual of that convergence. Measured with
    the runtime's loop: a 1 % change of rate moves it by 1.6e-6 rad at a 0.05 rad tilt
    and 3.5e-5 rad at 1 rad. A first-order expansion about the build rate (derivative by
    central differences of the runtime's loop) stays within 2e-6 rad of the loop for a
    1 % change at tilts up to 90 degrees (5e-5 rad for 5 %), and replaces the 2000-step
    loop that every evaluation ran (17 ms of a paper-preset Jacobian).
    """
    from pipeline.orientation import initial_quaternion

    kw = dict(kp_init=params.kp_init, init_iterations=params.init_iterations)
    q = initial_quaternion(init_acc, fs_hz, **kw)
    h = 1e-3 * fs_hz
    dq = (
        initial_quaternion(init_acc, fs_hz + h, **kw)
        - initial_quaternion(init_acc, fs_hz - h, **kw)
    ) / (2.0 * h)
    return q, dq


def stack_legs(legs: list[LegData]) -> LegData:
    """Stack legs built with the same buffer and contact slots along a new leading axis."""
    import jax

    return jax.tree_util.tree_map(lambda *xs: jnp.asarray(np.stack(xs)), *legs)
