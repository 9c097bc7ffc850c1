"""A study against its mocap: every trial processed, every leg matched, the tables built.

:func:`evaluate_study` is ``gaitcal evaluate`` without its files: per trial
:func:`pipeline.study.process_trial`, per leg with mocap :func:`match_leg
<pipeline.agreement.match.match_leg>`, then the tables (:mod:`pipeline.agreement.tables`)
and Table 1 (:func:`pipeline.agreement.stats.agreement_table`). The files are
:func:`pipeline.agreement.report.write_evaluation`'s.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..errors import InputError
from ..mounts import MountSettings
from ..params import LegParams
from ..study import TrialRun, process_trial
from ..types import Study, Trial
from .match import LegMatch, check_alignment, match_leg
from .pairing import MATCH_TOLERANCE_S
from .reference import MAX_GAP_S
from .stats import agreement_table
from .tables import contacts_frame, strides_frame

__all__ = ["Evaluation", "evaluate_study", "LENGTHS"]

LENGTHS = ("horizontal", "3d")


@dataclass(frozen=True)
class Evaluation:
    """A study's evaluation against mocap.

    Attributes
    ----------
    runs:
        The runtime's results, one per trial with mocap.
    matches:
        One :class:`LegMatch` per leg with mocap.
    strides:
        ``strides.csv``: the runtime's stride columns plus the reference
        (:func:`strides_frame`).
    agreement:
        ``agreement.csv``: Table 1 (:func:`pipeline.agreement.stats.agreement_table`).
    contacts:
        ``contacts.csv``: per leg and trial, the IMU contacts against the mocap events.
    length:
        ``"horizontal"`` or ``"3d"``.
    notes:
        ``(subject, trial, side, note)`` for everything handled on the way.
    """

    runs: tuple[TrialRun, ...]
    matches: tuple[LegMatch, ...]
    strides: pd.DataFrame
    agreement: pd.DataFrame
    contacts: pd.DataFrame
    length: str
    notes: tuple[tuple[str, str, str, str], ...]


def evaluate_study(
    study: Study | Iterable[Trial],
    *,
    calibration=None,
    base: LegParams | MountSettings | None = None,
    fs_option: float | None = None,
    allow_other_devices: bool = False,
    ic_feature: str = "jerkage",
    length: str = "horizontal",
    offset: str = "manifest",
    clock: str = "auto",
    max_gap_s: float = MAX_GAP_S,
    tolerance_s: float = MATCH_TOLERANCE_S,
    check_offset: bool = True,
    trials: Iterable[str] | None = None,
    include_turns: bool = False,
    progress: Callable[[Trial], None] | None = None,
    allow_far_rate: bool = False,
) -> Evaluation:
    """Process every trial with mocap and compare it with the mocap.

    Parameters
    ----------
    study:
        The study (trials without mocap are skipped, with a note).
    calibration, base, fs_option, allow_other_devices, ic_feature, allow_far_rate:
        As :func:`pipeline.study.process_trial` (``base`` defaults to each leg's mount
        defaults, :class:`~pipeline.mounts.MountSettings`).
    length:
        ``"horizontal"`` (default, as DESIGN.md) or ``"3d"``.
    offset, clock, max_gap_s, tolerance_s, check_offset:
        As :func:`match_leg`.
    trials:
        Trial names to score (e.g. the held-out ones); default every trial.
    include_turns:
        Count strides flagged ``turn`` (whose length is measured by the mocap as any
        other: on loops in a small room most strides turn); default they are left out.
    progress:
        Called with each trial before it is processed.

    Returns
    -------
    Evaluation
        The runs, the per-leg matches and the tables ``strides``, ``agreement`` and
        ``contacts`` that ``gaitcal evaluate`` writes (columns in ``docs/columns.md``).

    Raises
    ------
    InputError
        No trial has mocap, or any check of :func:`match_leg` fails.
    """
    if length not in LENGTHS:
        raise InputError(f"--length must be one of {', '.join(LENGTHS)}, got {length!r}")
    chosen = study.trials if isinstance(study, Study) else tuple(study)
    if trials is not None:
        keep = {str(t) for t in trials}
        unknown = sorted(keep - {t.trial for t in chosen})
        if unknown:
            raise InputError(
                f"--trials: {', '.join(unknown)} not in the study (its trials:"
                f" {', '.join(sorted({t.trial for t in chosen}))})"
            )
        chosen = tuple(t for t in chosen if t.trial in keep)
    runs, matches, notes = [], [], []
    for t in chosen:
        if t.mocap is None or not t.mocap_links:
            notes.append((t.subject, t.trial, "", "no mocap: trial skipped"))
            continue
        if progress is not None:
            progress(t)
        run = process_trial(
            t,
            calibration=calibration,
            fs_option=fs_option,
            base=MountSettings() if base is None else base,
            allow_other_devices=allow_other_devices,
            ic_feature=ic_feature,
            allow_far_rate=allow_far_rate,
        )
        runs.append(run)
        legs: dict[str, LegMatch] = {}
        for side, leg in run.legs.items():
            if side not in t.mocap_links:
                notes.append((t.subject, t.trial, side, "no mocap markers for this leg: skipped"))
                continue
            m = match_leg(
                t,
                leg,
                offset=offset,
                clock=clock,
                max_gap_s=max_gap_s,
                tolerance_s=tolerance_s,
                check_offset=check_offset,
            )
            turn = np.array(["turn" in f.split(";") for f in m.flags], dtype=bool)
            if include_turns and turn.any():
                m = m.with_turns()
            elif m.n and (turn & m.captured).sum() > 0.5 * m.captured.sum():
                notes.append(
                    (
                        t.subject,
                        t.trial,
                        side,
                        f"{int((turn & m.captured).sum())} of {int(m.captured.sum())} captured"
                        " strides turn (flag turn) and are left out; --include-turns counts them",
                    )
                )
            matches.append(m)
            legs[side] = m
            notes += [(t.subject, t.trial, side, x) for x in m.info.notes]
            notes += [(t.subject, t.trial, side, f"runtime: {x}") for x in leg.notes]
        if check_offset:
            check_alignment(t, legs)
    if not matches:
        raise InputError(
            "no trial of the study has mocap for any leg; give mocap_path and"
            " mocap_markers in the manifest"
        )
    strides = strides_frame(runs, matches, length)
    table = agreement_table(
        strides.assign(
            imu_m=strides["length_m" if length == "3d" else "length_horizontal_m"],
            ref_m=strides["ref_length_m"],
        ),
        length=length,
    )
    return Evaluation(
        tuple(runs), tuple(matches), strides, table, contacts_frame(matches), length, tuple(notes)
    )
