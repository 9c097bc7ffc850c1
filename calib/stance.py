"""Twin of :mod:`pipeline.stance`: the same filters with rate-dependent coefficients, and
a soft stance weight ``sigmoid((threshold - m_t) / temperature)``.

Arrays follow the padded layout of :mod:`calib.layout`: each leg's samples sit in a
fixed-length buffer, ``pad`` extension samples first, then ``n`` valid samples, then
``pad`` extension samples, then padding. The backward pass of each zero-phase filter
restarts at the leg's own last extension sample, so padding never reaches valid samples
and the result equals scipy's ``filtfilt`` on the unpadded signal.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._jax import linear_recurrence

__all__ = ["butter1", "filtfilt", "filtered_magnitude", "stance_weight"]


def butter1(cutoff_hz, fs_hz, kind: str):
    """First-order Butterworth ``(b0, b1, a1)`` (``a0 = 1``); the closed form of
    :func:`pipeline.stance.butter1` with a traced ``fs_hz``."""
    k = jnp.tan(jnp.pi * cutoff_hz / fs_hz)
    a1 = (k - 1.0) / (k + 1.0)
    if kind == "low":
        return k / (1.0 + k), k / (1.0 + k), a1
    if kind == "high":
        return 1.0 / (1.0 + k), -1.0 / (1.0 + k), a1
    raise ValueError(f"kind must be 'low' or 'high', got {kind!r}")


def _lfilter(coef, x, restart):
    """Direct form II transposed, first order, started in steady state for ``x[0]``; where
    ``restart`` is true the state is reset to the steady state for the current input."""
    b0, b1, a1 = coef
    zi = (b1 - a1 * b0) / (1.0 + a1)
    x_prev = jnp.concatenate([x[:1], x[:-1]])
    # y[t] = -a1 y[t-1] + b0 x[t] + b1 x[t-1]; at a restart y[t] = (b0 + zi) x[t]
    first = jnp.zeros_like(restart).at[0].set(True) | restart
    u = jnp.where(first, (b0 + zi) * x, b0 * x + b1 * x_prev)
    alpha = jnp.where(first, 0.0, -a1)
    return linear_recurrence(alpha, u)


def filtfilt(coef, x_ext, end_ext):
    """Zero-phase first-order filter on an extended, padded buffer.

    Parameters
    ----------
    coef:
        ``(b0, b1, a1)``.
    x_ext:
        ``(m,)`` buffer: extension, valid samples, extension, padding.
    end_ext:
        Index of the last extension sample (``pad + n + pad - 1``); the backward pass
        starts there.
    """
    m = x_ext.shape[0]
    idx = jnp.arange(m)
    y = _lfilter(coef, x_ext, idx > end_ext)
    # backward: the reversed buffer starts (restarts) at end_ext
    yr = _lfilter(coef, y[::-1], idx[::-1] >= end_ext)
    return yr[::-1]


def filtered_magnitude(acc_mag_ext, fs_hz, hp_cutoff_hz, lp_cutoff_hz, ext_hp, ext_lp, rest: bool):
    """Filtered magnitude deviation over the padded buffer (valid part and extensions).

    Parameters
    ----------
    acc_mag_ext:
        ``(m,)`` data only: ``|a|`` extended for the high-pass, or with ``rest`` the
        extended deviation ``| |a| - rest level |`` (the low-pass input).
    ext_hp, ext_lp:
        :class:`calib.layout.Extension` of the two stages (rest level or odd reflection),
        each with its ``end_ext``.
    """
    if rest:
        r_ext = acc_mag_ext
    else:
        hp = filtfilt(butter1(hp_cutoff_hz, fs_hz, "high"), acc_mag_ext, ext_hp.end_ext)
        r_ext = ext_lp.extend(jnp.abs(hp))
    return filtfilt(butter1(lp_cutoff_hz, fs_hz, "low"), r_ext, ext_lp.end_ext)


def stance_weight(m, threshold_m_s2, temperature_m_s2):
    """Soft stance indicator in ``[0, 1]``; the hard ``m < threshold`` as T -> 0."""
    return jax.nn.sigmoid((threshold_m_s2 - m) / temperature_m_s2)
