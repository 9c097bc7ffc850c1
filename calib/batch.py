"""Batches of legs for the twin: a study's legs padded to shared shapes, and the compiled
entry points that evaluate them.

Every leg of a batch has the same buffer length and contact slots (padding with masks,
see :mod:`calib.layout`), so one compiled function serves every batch of that shape and
a leg's numbers never depend on which other legs share its batch. Fitted values enter as
a flat vector ``x`` with an index map ``(L, 3)`` from each leg's (threshold, rate, scale)
into ``x`` (``(L, 4)`` with a pivot radius): shared and per-leg parameters are the same
code. :func:`leg_values` turns the two into the twin's named :class:`LegValues`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import numpy as np

from pipeline.errors import FitError
from pipeline.params import LegParams
from pipeline.types import LegRecording

from .layout import LegData, build_leg, stack_legs
from .process import LegValues, TwinSettings, settings_from
from .twin import batch_differentiable, batch_forward

__all__ = [
    "LegKey",
    "Batch",
    "build_batch",
    "LegValues",
    "leg_values",
    "batch_outputs",
    "batch_jacobian",
    "round_up",
]


@dataclass(frozen=True)
class LegKey:
    subject: str
    trial: str
    side: str
    device: str


@dataclass(frozen=True)
class Batch:
    data: LegData
    keys: tuple[LegKey, ...]
    settings: TwinSettings
    fs_build_hz: np.ndarray
    """``(L,)`` the rate each leg's structure was built at."""

    @property
    def n_legs(self) -> int:
        return len(self.keys)


def round_up(n: int, step: int) -> int:
    return int(-(-n // step) * step)


def build_batch(
    legs: list[tuple[LegKey, LegRecording, float, LegParams]],
    *,
    n_buffer: int | None = None,
    n_contacts: int | None = None,
    n_slots: int | None = None,
    buffer_step: int = 512,
    results: list | None = None,
) -> Batch:
    """Pad ``(key, recording, rate, params)`` legs to one shape.

    ``n_buffer`` and ``n_contacts`` default to the longest leg (rounded up to
    ``buffer_step`` samples, so that studies of similar length share a compiled
    function); ``n_slots`` pads the batch with copies of its last leg (masked by the
    caller), so that batches of fewer legs keep the compiled shape. ``results``: the
    runtime's result for each leg at its rate and params, where the caller has run it
    already (:func:`calib.layout.build_leg`; it is not run again for the structure).
    """
    if not legs:
        raise FitError("no legs to batch: the study has no leg recordings to fit")
    settings = {settings_from(p) for _, _, _, p in legs}
    if len(settings) != 1:
        raise FitError(
            "every leg of a batch needs the same non-fitted settings, got "
            + "; ".join(str(dict(s._asdict())) for s in sorted(settings))
        )
    from pipeline.process import process_leg

    n_max = max(rec.n_samples for _, rec, _, _ in legs)
    N = round_up(n_max, buffer_step) if n_buffer is None else n_buffer
    if n_contacts is None:
        k = max(process_leg(r.acc_m_s2, r.gyr_rad_s, fs, p).contacts.size for _, r, fs, p in legs)
        n_contacts = max(2, round_up(k, 8))
    data = [
        build_leg(r.acc_m_s2, r.gyr_rad_s, fs, p, n_buffer=N, n_contacts=n_contacts, result=res)
        for (_, r, fs, p), res in zip(legs, results or [None] * len(legs), strict=True)
    ]
    keys = [k for k, _, _, _ in legs]
    fs_build = [fs for _, _, fs, _ in legs]
    if n_slots is not None and n_slots > len(data):
        extra = n_slots - len(data)
        data += [data[-1]] * extra
        fs_build += [fs_build[-1]] * extra
    return Batch(stack_legs(data), tuple(keys), settings.pop(), np.asarray(fs_build))


def leg_values(x, index) -> LegValues:
    """The named values of every leg from the fit's parameter vector.

    Parameters
    ----------
    x:
        ``(P,)`` physical values of the parameters.
    index:
        ``(L, 3)`` int: each leg's threshold, rate and scale in ``x``; ``(L, 4)`` with
        the pivot radius last, where it is fitted.

    Returns
    -------
    LegValues
        ``(L,)`` arrays; ``pivot_radius_m`` is ``None`` for a three-column ``index``.
    """
    radius = x[index[:, 3]] if index.shape[1] > 3 else None
    return LegValues(x[index[:, 0]], x[index[:, 1]], x[index[:, 2]], radius)


@partial(jax.jit, static_argnames=("settings",))
def batch_outputs(data: LegData, x, index, temperature_m_s2, settings: TwinSettings):
    """Stride and endpoint outputs of every leg at :func:`leg_values` ``(x, index)``."""
    return batch_forward(data, leg_values(x, index), temperature_m_s2, settings).strides


@partial(jax.jit, static_argnames=("settings",))
def batch_jacobian(data: LegData, x, index, temperature_m_s2, settings: TwinSettings):
    """Value and Jacobian (with respect to ``x``) of the stride outputs.

    Forward mode through :func:`calib.twin.batch_differentiable`, whose JVP rule costs
    two tangent directions per leg whatever the length of ``x``.
    """

    def f(xx):
        out = batch_differentiable(data, leg_values(xx, index), temperature_m_s2, settings)
        return out, out

    jac, value = jax.jacfwd(f, has_aux=True)(x)
    return value, jac
