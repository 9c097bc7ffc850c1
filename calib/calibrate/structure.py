"""The twin's structure at a set of values, fixed by one pass of the runtime per leg, and
the first fit problem of a study.

A :class:`RuntimePass` runs :func:`pipeline.process.process_leg` once per leg at the
values; the contacts and first rest of the twin's batch (:func:`build`), the objectives'
mocap targets (:func:`calib.calibrate.targets.objective_targets`), the study's contact
count and the parity check (:func:`parity_max_mm`) are all read from it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from pipeline.errors import FitError, InputError
from pipeline.params import LegParams
from pipeline.process import LegResult, process_leg
from pipeline.study import GAP_FLAG_S, gap_samples, gaps_over
from pipeline.types import Trial

from .._jax import enable_x64, jnp
from ..batch import Batch, LegKey, batch_outputs, build_batch, round_up
from ..fit import FitProblem, Param
from ..objectives import Targets
from .params import leg_inputs, leg_params, make_params, resolve_settings
from .spec import CalibrationSpec, LegInput
from .targets import FitTargets, objective_targets

__all__ = [
    "HARD_T",
    "pad_legs",
    "RuntimePass",
    "runtime_pass",
    "build",
    "hard_lengths",
    "parity_max_mm",
    "Setup",
    "initial_problem",
]

#: The stance temperature (m/s^2) at which the twin's stride lengths are reported: the
#: hard limit.
HARD_T = 1e-6


class RuntimePass(NamedTuple):
    """The runtime once per leg at one set of parameter values."""

    values: np.ndarray
    """``(P,)`` every parameter's value."""
    params: tuple[LegParams, ...]
    """Per leg, the runtime's settings at ``values`` (:func:`leg_params`)."""
    results: tuple[LegResult, ...]
    """Per leg, :func:`pipeline.process.process_leg` at those settings and their rate."""


def runtime_pass(
    legs: list[LegInput], values: np.ndarray, index: np.ndarray, spec: CalibrationSpec
) -> RuntimePass:
    """Run the runtime on every leg at ``values`` (``index`` maps legs to them).

    Raises
    ------
    InputError
        Where the runtime refuses a leg at these values (no stance, too short).
    """
    params = tuple(
        leg_params(spec, values[index[i]], leg.recording.mount) for i, leg in enumerate(legs)
    )
    # the gaps as process sees them: a stride across a gap is flagged and never a target
    # (the legs reach here only without gaps that end a bout: leg_inputs refuses those)
    results = tuple(
        process_leg(
            leg.recording.acc_m_s2,
            leg.recording.gyr_rad_s,
            p.fs_effective_hz,
            p,
            inserted=gap_samples(leg.recording, p.fs_effective_hz),
        )
        for leg, p in zip(legs, params, strict=True)
    )
    return RuntimePass(np.asarray(values), params, results)


def build(
    legs: list[LegInput],
    runs: RuntimePass,
    n_buffer: int,
    n_contacts: int,
    n_legs: int | None = None,
) -> Batch:
    """The twin's batch with the structure of ``runs`` (its contacts and first rests),
    padded to ``n_legs`` legs with copies of the last (:func:`pad_legs` masks them).

    Raises
    ------
    FitError
        Where the structure cannot be fixed there (the runtime splits a recording into
        several walking bouts).
    """
    entries = [
        (
            LegKey(leg.trial.subject, leg.trial.trial, leg.recording.side, leg.recording.device),
            leg.recording,
            p.fs_effective_hz,
            p,
        )
        for leg, p in zip(legs, runs.params, strict=True)
    ]
    try:
        return build_batch(
            entries,
            n_buffer=n_buffer,
            n_contacts=n_contacts,
            n_slots=n_legs,
            results=list(runs.results),
        )
    except InputError as exc:
        raise FitError(f"the runtime fails at the fitted values: {exc}") from None


def pad_legs(index: np.ndarray, targets: Targets, n_legs: int) -> tuple[np.ndarray, Targets]:
    """``index`` and ``targets`` of ``L`` legs padded to ``n_legs``: the padding legs
    (copies of the last, :func:`build`) map to the last leg's values and every target of
    theirs is masked, so that their residuals are 0 and the fit is the same; a fit of fewer
    legs then keeps the compiled shapes of a larger one (the held-out check's folds)."""
    L = index.shape[0]
    extra = n_legs - L
    if extra <= 0:
        return index, targets
    index = np.concatenate([index, np.repeat(index[-1:], extra, axis=0)])

    def pad(a, rows):
        a = np.asarray(a)
        if a.ndim == 0 or a.shape[0] != rows:
            return a
        return np.concatenate([a, np.zeros((n_legs - rows, *a.shape[1:]), a.dtype)])

    t = targets._asdict()
    for name in ("ref_length_m", "ref_mask", "ref_duration_s", "duration_mask"):
        t[name] = pad(t[name], L)
    for name in ("loop_mask", "distance_m", "distance_mask"):
        t[name] = pad(t[name], L)
    for name in ("pair_left", "pair_right", "pair_mask"):  # max(1, L) pairs
        a = np.asarray(t[name])
        t[name] = np.concatenate([a, np.zeros(max(1, n_legs) - a.shape[0], a.dtype)])
    return index, Targets(**t)


def hard_lengths(batch: Batch, values, index, length: str) -> list[np.ndarray]:
    """Per leg, the twin's stride lengths (m) at the hard limit, ``"horizontal"`` or
    ``"3d"``; NaN where the stride has no length."""
    out = batch_outputs(batch.data, jnp.asarray(values), jnp.asarray(index), HARD_T, batch.settings)
    arr = np.asarray(out.length_horizontal_m if length == "horizontal" else out.length_m)
    # as the runtime: no length (NaN) for no_stance/no_contact strides
    arr = np.where(np.asarray(batch.data.length_mask), arr, np.nan)
    mask = np.asarray(batch.data.stride_mask)
    return [arr[i][mask[i]] for i in range(batch.n_legs)]


def parity_max_mm(runs: RuntimePass, lengths_m: list[np.ndarray], length: str) -> float:
    """The largest difference (mm) between the runtime's stride lengths in ``runs`` and
    the twin's ``lengths_m`` at the same values; ``inf`` where a leg's stride counts
    differ."""
    parity = 0.0
    for r, twin in zip(runs.results, lengths_m, strict=True):
        ref = r.strides.length_horizontal_m if length == "horizontal" else r.strides.length_m
        if ref.size == twin.size and ref.size:
            has = np.isfinite(ref)  # strides without a length (no_stance) are 0 in the twin
            parity = max(parity, float(np.abs(ref[has] - twin[has]).max(initial=0.0) * 1e3))
        elif ref.size != twin.size:
            parity = float("inf")
    return parity


def _gap_notes(legs: list[LegInput], runs: RuntimePass) -> list[str]:
    """One note per gap that process flags (shorter ones than end a bout: the others are
    refused by :func:`calib.calibrate.params.leg_inputs`)."""
    out = []
    for leg, r in zip(legs, runs.results, strict=True):
        fs = leg.fs_start_hz
        for a, b in gaps_over(leg.recording, fs, GAP_FLAG_S):
            over = int(np.count_nonzero((r.strides.i_start < b) & (r.strides.i_end > a)))
            out.append(
                f"{leg.trial.subject}/{leg.trial.trial} {leg.recording.side}: samples {a}-{b}:"
                f" a gap of {(b - a) / fs:.3g} s ({b - a} samples lost); the {over} stride(s)"
                " over it are flagged gap, as in process, and are no fit target"
            )
    return out


@dataclass(frozen=True)
class Setup:
    """The first fit problem of a study and what it was made of."""

    legs: list[LegInput]
    params: list[Param]
    index: np.ndarray
    notes: tuple[str, ...]
    values: np.ndarray
    n_buffer: int
    n_contacts: int
    rate_index: np.ndarray
    batch: Batch
    problem: FitProblem
    runs: RuntimePass
    """The runtime at ``values``: the structure of ``batch``."""
    segmentation_errors: int
    """Of the targets at ``values`` (:class:`calib.calibrate.targets.FitTargets`)."""
    priors: np.ndarray
    """``(P,)`` every parameter's prior (its start without
    :attr:`~calib.calibrate.CalibrationSpec.warm_start`): where a value not determined
    is kept."""
    n_legs: int
    """Legs of the batch (``len(legs)``, or more: :func:`pad_legs`); ``index`` has as many
    rows."""


def initial_problem(
    trials: tuple[Trial, ...],
    spec: CalibrationSpec,
    *,
    n_buffer: int | None = None,
    n_contacts: int | None = None,
    n_legs: int | None = None,
) -> Setup:
    """The first fit problem of :func:`calib.calibrate.calibrate`: parameters at their
    starts, the twin's structure built by the runtime there, and the objectives' targets.
    ``n_buffer`` and ``n_contacts`` default to the study's own (longest leg, most
    contacts); larger ones pad with masks (the numbers do not change), and so does
    ``n_legs`` (:func:`pad_legs`).

    Raises
    ------
    InputError
        Where the runtime refuses a leg at the start.
    FitError
        Where the study has no legs, too few strides, or nothing for an objective.
    """
    enable_x64()
    spec = resolve_settings(spec, trials)
    legs = leg_inputs(trials)
    if not legs:
        raise FitError("the study has no leg recordings to fit")
    params, index, notes = make_params(legs, spec)
    priors = np.array([p.init for p in params])
    warm = dict(spec.warm_start)
    params = [replace(p, init=warm[p.name]) if p.free and p.name in warm else p for p in params]
    values = np.array([p.init for p in params])
    n_max = max(leg.recording.n_samples for leg in legs)
    runs = runtime_pass(legs, values, index, spec)
    notes = [*notes, *_gap_notes(legs, runs)]
    counts = [r.contacts.size for r in runs.results]
    if sum(max(c - 1, 0) for c in counts) < 2:
        raise FitError(
            "too few strides to fit: the runtime finds fewer than two strides in the whole study"
        )
    n_buffer = max(round_up(n_max, 512), n_buffer or 0)
    n_contacts = max(round_up(max(counts) + 4, 8), n_contacts or 0)
    rate_index = np.unique(index[:, 1])
    n_legs = max(n_legs or 0, len(legs))
    batch = build(legs, runs, n_buffer, n_contacts, n_legs)
    fit_targets: FitTargets = objective_targets(
        legs, runs, index, int(batch.data.stride_mask.shape[1]), spec, rate_index
    )
    index, targets = pad_legs(index, fit_targets.targets, n_legs)
    problem = FitProblem(tuple(params), index, batch, targets, dict(spec.objectives), rate_index)
    return Setup(
        legs,
        params,
        index,
        tuple(notes),
        values,
        n_buffer,
        n_contacts,
        rate_index,
        batch,
        problem,
        runs,
        fit_targets.segmentation_errors,
        priors,
        n_legs,
    )
