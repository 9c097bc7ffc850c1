"""Agreement of IMU stride lengths with motion capture (the seed's Table 1 and beyond).

- :func:`plate_track` (:mod:`.reference`): a plate's reference point and orientation,
  with rigid-body rebuilding of occluded markers and gap filling;
- :func:`mocap_contacts` (:mod:`.mocap_events`): initial contacts from the markers alone;
- :func:`cross_correlate` (:mod:`.clock`): the IMU's samples on the mocap clock;
- :func:`match_leg` / :func:`match_trial` (:mod:`.match`): a leg's IMU strides with
  their reference lengths and mocap stride durations: what a calibration consumes;
- :func:`match_contacts`, :func:`match_strides` (:mod:`.pairing`): its pairing of IMU
  contacts with mocap events, on arrays alone;
- :func:`agreement`, :func:`agreement_table` (:mod:`.stats`): Table 1 statistics;
- :func:`evaluate_study` (:mod:`.evaluate`), its tables (:mod:`.tables`) and
  :func:`write_evaluation` (:mod:`.report`, figures from :mod:`.figures`):
  ``gaitcal evaluate``.

Nothing here imports JAX.
"""

from __future__ import annotations

from .clock import ClockMap as ClockMap
from .clock import Sync as Sync
from .clock import cross_correlate as cross_correlate
from .evaluate import Evaluation as Evaluation
from .evaluate import evaluate_study as evaluate_study
from .match import LegMatch as LegMatch
from .match import MatchInfo as MatchInfo
from .match import match_leg as match_leg
from .match import match_trial as match_trial
from .mocap_events import MocapEvents as MocapEvents
from .mocap_events import mocap_contacts as mocap_contacts
from .pairing import StrideEvents as StrideEvents
from .pairing import contact_index as contact_index
from .pairing import match_contacts as match_contacts
from .pairing import match_strides as match_strides
from .reference import PlateTrack as PlateTrack
from .reference import plate_track as plate_track
from .report import write_evaluation as write_evaluation
from .stats import Agreement as Agreement
from .stats import agreement as agreement
from .stats import agreement_table as agreement_table
from .stats import icc_a1 as icc_a1

__all__ = [
    "Agreement",
    "ClockMap",
    "Evaluation",
    "LegMatch",
    "MatchInfo",
    "MocapEvents",
    "PlateTrack",
    "StrideEvents",
    "Sync",
    "agreement",
    "agreement_table",
    "contact_index",
    "cross_correlate",
    "evaluate_study",
    "icc_a1",
    "match_contacts",
    "match_leg",
    "match_strides",
    "match_trial",
    "mocap_contacts",
    "plate_track",
    "write_evaluation",
]
