"""Twin of :mod:`pipeline.strides`: stride lengths at the runtime's initial contacts,
durations on the IMU clock, and the endpoint quantities of a trial.

Contacts are sample indices that the runtime detector finds (fixed with the structure,
:mod:`calib.events`); a change of effective rate moves their times (``index / fs``) and
changes the positions through every ``dt``, consistently with the runtime, which finds
the same samples. In place of the runtime's flags the twin has ``mask``: the stride
slots that hold a stride.
"""

from __future__ import annotations

from typing import NamedTuple

from ._jax import jnp

__all__ = ["Strides", "extract_strides"]


class Strides(NamedTuple):
    """One entry per stride slot of one leg, ``(K-1,)`` each (0 where masked); the fields
    of :class:`pipeline.strides.Strides`, ``mask`` for its flags, and the endpoint
    quantities of the trial summary."""

    i_start: jnp.ndarray
    i_end: jnp.ndarray
    length_m: jnp.ndarray
    length_horizontal_m: jnp.ndarray
    duration_s: jnp.ndarray
    stance_s: jnp.ndarray
    """Time in (soft) stance within the stride."""
    swing_s: jnp.ndarray
    speed_m_s: jnp.ndarray
    mask: jnp.ndarray
    """``(K-1,)`` bool: the slot holds a stride."""
    final_position_m: jnp.ndarray
    """``(3,)`` the position at the last valid sample."""
    start_to_end_horizontal_m: jnp.ndarray
    """Scalar: horizontal distance from the first to the last position."""


def _safe_norm(d):
    # the norm's gradient at 0 is NaN; masked strides have d = 0
    sq = jnp.sum(d * d, axis=-1)
    ok = sq > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, sq, 1.0)), 0.0)


def extract_strides(position_m, contacts, stance, fs_hz, *, stride_mask, n_valid) -> Strides:
    """Strides between successive contacts, as :func:`pipeline.strides.extract_strides`.

    Parameters
    ----------
    position_m:
        ``(N, 3)`` earth-frame positions.
    contacts:
        ``(K,)`` int sample indices of the initial contacts (slots padded with 0).
    stance:
        ``(N,)`` soft stance weight (for ``stance_s``).
    fs_hz:
        The rate used.
    stride_mask:
        ``(K-1,)`` bool: stride ``k`` from contact ``k`` to ``k + 1`` exists.
    n_valid:
        Scalar int: the leg's valid samples (for the final position).
    """
    i0, i1 = contacts[:-1], contacts[1:]
    d = position_m[i1] - position_m[i0]
    d = jnp.where(stride_mask[:, None], d, 0.0)
    dur = jnp.where(stride_mask, (i1 - i0) / fs_hz, 0.0)
    cs = jnp.concatenate([jnp.zeros(1, stance.dtype), jnp.cumsum(stance)])
    stance_s = jnp.where(stride_mask, (cs[i1] - cs[i0]) / fs_hz, 0.0)
    length = _safe_norm(d)
    speed = jnp.where(stride_mask, length / jnp.where(stride_mask, dur, 1.0), 0.0)
    final = position_m[n_valid - 1]
    return Strides(
        jnp.where(stride_mask, i0, 0),
        jnp.where(stride_mask, i1, 0),
        length,
        _safe_norm(d[:, :2]),
        dur,
        stance_s,
        dur - stance_s,
        speed,
        stride_mask,
        final,
        _safe_norm((final - position_m[0])[:2]),
    )
