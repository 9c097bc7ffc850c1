"""Twin of :mod:`pipeline.strides`: stride lengths at the runtime's initial contacts,
durations on the IMU clock, and the endpoint quantities of a trial.

Contacts are sample indices that the runtime detector finds (fixed with the structure);
a change of effective rate moves their times (``index / fs``) and changes the positions
through every ``dt``, consistently with the runtime, which finds the same samples.
"""

from __future__ import annotations

from typing import NamedTuple

from ._jax import jnp

__all__ = ["StrideOutputs", "extract_strides"]


class StrideOutputs(NamedTuple):
    length_m: jnp.ndarray  # (K-1,), 0 where masked
    length_horizontal_m: jnp.ndarray
    duration_s: jnp.ndarray
    mask: jnp.ndarray  # (K-1,) bool
    final_position_m: jnp.ndarray  # (3,)
    start_to_end_horizontal_m: jnp.ndarray  # ()


def _safe_norm(d):
    # the norm's gradient at 0 is NaN; masked strides have d = 0
    sq = jnp.sum(d * d, axis=-1)
    ok = sq > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, sq, 1.0)), 0.0)


def extract_strides(position_m, contacts, stride_mask, fs_hz, n_valid):
    i0, i1 = contacts[:-1], contacts[1:]
    d = position_m[i1] - position_m[i0]
    d = jnp.where(stride_mask[:, None], d, 0.0)
    dur = jnp.where(stride_mask, (i1 - i0) / fs_hz, 0.0)
    final = position_m[n_valid - 1]
    return StrideOutputs(
        _safe_norm(d),
        _safe_norm(d[:, :2]),
        dur,
        stride_mask,
        final,
        _safe_norm((final - position_m[0])[:2]),
    )
