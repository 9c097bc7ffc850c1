"""What a calibration is asked for and what it gives: the spec, the legs it fits, the
fitted result, and the parsing of ``--objective NAME[:WEIGHT]``."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.errors import InputError
from pipeline.mounts import MountSettings
from pipeline.params import LegParams
from pipeline.types import LegRecording, Trial

from ..edges import Edge
from ..fit import FitResult, Param
from ..objectives import OBJECTIVES

__all__ = ["CalibrationSpec", "LegInput", "Calibrated", "parse_objectives"]


def parse_objectives(items: list[str]) -> dict[str, float]:
    """``["mocap", "endpoint:0.5"]`` -> ``{"mocap": 1.0, "endpoint": 0.5}``."""
    out: dict[str, float] = {}
    for item in items:
        name, _, w = item.partition(":")
        if name not in OBJECTIVES:
            raise InputError(
                f"--objective {item!r}: unknown objective {name!r}; choose from "
                f"{', '.join(OBJECTIVES)} (NAME or NAME:WEIGHT)"
            )
        try:
            weight = float(w) if w else 1.0
        except ValueError:
            raise InputError(f"--objective {item!r}: weight {w!r} is not a number") from None
        if not (np.isfinite(weight) and weight > 0):
            raise InputError(f"--objective {item!r}: the weight must be positive")
        if name in out:
            raise InputError(f"--objective {name!r} given twice; give it once with its weight")
        out[name] = weight
    if not out:
        raise InputError("no objective: pass --objective mocap|endpoint|loop|distance|timestamps")
    return out


@dataclass(frozen=True)
class CalibrationSpec:
    """How to fit a study.

    Attributes
    ----------
    objectives:
        Objective name -> weight (:func:`parse_objectives`).
    shared_threshold:
        One stance threshold per wearer (side ``"both"``) instead of one per leg.
    anchor:
        The device (id, or ``"left"``/``"right"`` for the device worn there) that keeps
        scale 1 where no objective fixes absolute scale; default the left leg's.
    length:
        ``"horizontal"`` or ``"3d"`` stride lengths.
    base:
        The runtime's settings the fitted values replace: per leg from its mount
        (:class:`~pipeline.mounts.MountSettings`, default: each mount's defaults), or one
        :class:`~pipeline.params.LegParams` for every leg. The twin fits legs that share
        one set of settings, so a study whose mounts give different ones is refused
        (:func:`calib.calibrate.params.settings_for`); :func:`calib.calibrate.calibrate`
        returns the spec with ``base`` the settings the legs ran with.
    max_rounds:
        Rebuilds of the twin's structure at most.
    temperatures:
        The annealing (m/s^2, soft to hard); ``None``: :data:`calib.fit.DEFAULT_TEMPERATURES`
        with :data:`calib.fit.FALLBACK_TEMPERATURES` as the fallback.
    fit_pivot_radius:
        Fit the pivot radius per wearer where the data can tell it from the scales.
    timestamps_prior:
        Where a recording has time stamps and ``objectives`` does not name
        ``timestamps``, add it (weight 1): the rate then moves off the time stamps' rate
        only as far as their standard error allows.
    warm_start:
        ``(name, value)`` pairs (:attr:`calib.fit.Param.name`) that free values start
        from instead of their priors: a fold of the held-out check
        (:mod:`calib.calibrate.holdout`) starts from the fit on all trials. Such a fit
        is solved at the hardest temperature only, from these values only (no competing
        threshold starts, no annealing from soft); a value it does not determine is still
        kept at its prior.
    include_turns:
        The mocap objective compares strides flagged ``turn`` too, as ``gaitcal evaluate
        --include-turns`` counts them (on loops in a small room most strides turn): the
        fit, the check that the calibration leaves each leg a stride to compare and the
        held-out check then use the strides that evaluation scores.
    """

    objectives: dict[str, float]
    shared_threshold: bool = False
    anchor: str | None = None
    length: str = "horizontal"
    base: LegParams | MountSettings = field(default_factory=MountSettings)
    max_rounds: int = 3
    temperatures: tuple[float, ...] | None = None
    fit_pivot_radius: bool = True
    timestamps_prior: bool = True
    warm_start: tuple[tuple[str, float], ...] = ()
    include_turns: bool = False


@dataclass(frozen=True)
class LegInput:
    """One leg of one trial to fit, with the rate it starts at (Hz) and where that came
    from; ``fs_timestamps_hz`` is the rate from its time stamps, where it has them."""

    trial: Trial
    recording: LegRecording
    fs_start_hz: float
    fs_source: str
    fs_timestamps_hz: float | None


@dataclass(frozen=True)
class Calibrated:
    """A finished fit: the last solve's result (its problem the final one), the legs and
    parameters, the stride lengths before and after, and what happened on the way."""

    result: FitResult
    legs: tuple[LegInput, ...]
    params: tuple[Param, ...]
    lengths_m: list[np.ndarray]
    """Per leg, the fitted stride lengths (twin, hard limit, final structure)."""
    lengths_before_m: list[np.ndarray]
    rounds: int
    parity_max_mm: float
    notes: tuple[str, ...]
    spec: CalibrationSpec
    stride_se_pct: tuple[float | None, ...] = ()
    """Per value, the change of the mean stride length (%) that one standard error of it
    causes (:func:`calib.calibrate.rounds.stride_effects`); ``None`` without one."""

    @property
    def edges(self) -> tuple[Edge, ...]:
        """The cost 2 standard errors either side of each determined threshold, at the last
        solve's result (:func:`calib.edges.one_sided_edges`; empty where a round kept other
        values); a note names those at an edge."""
        return self.result.edges
