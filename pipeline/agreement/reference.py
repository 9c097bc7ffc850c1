"""The mocap reference of one leg: the plate's reference point, its orientation, gaps.

The reference point of a plate is the mean of its markers (the seed's "joint" marker at
the centre of the plate, where the IMU sits). Every frame is classified:

``seen``
    All of the plate's markers are visible: the point is their mean.
``rebuilt``
    At least three, but not all, are visible: the plate's marker geometry (a template
    taken from the frames where all are seen, by generalised Procrustes) is fitted to
    the visible ones as a rigid body (Kabsch: least squares rotation and translation by
    SVD), and the point is the fitted template's centre, which is where the mean of all
    markers would have been.
``filled``
    A gap inside the recording (fewer than three markers) of at most ``max_gap_s``:
    filled by a cubic spline through up to ``GAP_CONTEXT_FRAMES`` valid frames on each
    side (orientation by spherical linear interpolation).
``missing``
    Outside the capture (before the plate is first seen, after it is last seen) or in a
    gap longer than ``max_gap_s``. Long interior gaps are excluded and reported
    (:attr:`PlateTrack.long_gaps`): a stride across one is not captured in full.

The plate's orientation (template frame to lab frame) comes out of the same fits and is
what :mod:`pipeline.agreement.mocap_events` and the cross-correlation clock use.
Times are on the mocap clock: the file's own ``time_s`` where it has one, else
``frame / fs_hz``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, Slerp

from ..errors import InputError
from ..stance import runs
from ..types import MocapRecording

__all__ = [
    "PlateTrack",
    "plate_track",
    "mocap_time_s",
    "kabsch",
    "sample_track",
    "reference_strides",
    "ReferenceStrides",
    "captured",
    "horizontal",
    "MAX_GAP_S",
    "SEEN",
    "REBUILT",
    "FILLED",
    "MISSING",
]

MISSING, SEEN, REBUILT, FILLED = 0, 1, 2, 3
#: Gaps up to this long are filled (0.1 s, ten frames at 100 Hz: under a tenth of a
#: stride, so a spline through the frames around it follows the plate's path to well
#: under a millimetre); longer ones are excluded and reported.
MAX_GAP_S = 0.1
#: Valid frames on each side of a gap that the filling spline goes through.
GAP_CONTEXT_FRAMES = 5
_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class PlateTrack:
    """The reference point and orientation of one plate, frame by frame.

    Attributes
    ----------
    time_s:
        ``(frames,)`` mocap clock.
    position_m:
        ``(frames, 3)`` reference point, lab frame; NaN where :attr:`status` is
        ``MISSING``.
    rotation:
        ``(frames, 3, 3)`` plate (template) frame to lab frame; NaN where missing or
        where the plate has fewer than three markers.
    status:
        ``(frames,)`` int8: ``SEEN``, ``REBUILT``, ``FILLED`` or ``MISSING``.
    template_m:
        ``(k, 3)`` marker positions in the plate frame (centred on their mean).
    long_gaps:
        ``((first_frame, last_frame), ...)`` interior gaps longer than the filling limit,
        inclusive frame indices.
    markers:
        The plate's marker names.
    fs_hz:
        Mocap frame rate.
    up_axis:
        0, 1 or 2: the lab axis that points up.
    rigidity_rms_m:
        RMS distance of the seen markers from the fitted template (how rigid the plate
        is, plus marker noise).
    source:
        The mocap file.
    """

    time_s: np.ndarray
    position_m: np.ndarray
    rotation: np.ndarray
    status: np.ndarray
    template_m: np.ndarray
    long_gaps: tuple[tuple[int, int], ...]
    markers: tuple[str, ...]
    fs_hz: float
    up_axis: int
    rigidity_rms_m: float
    source: str = ""

    @property
    def valid(self) -> np.ndarray:
        """``(frames,)`` bool: a reference point exists (seen, rebuilt or filled)."""
        return self.status != MISSING

    @property
    def n_frames(self) -> int:
        return int(self.time_s.shape[0])

    def count(self, status: int) -> int:
        return int(np.count_nonzero(self.status == status))

    def long_gap_times_s(self) -> tuple[tuple[float, float], ...]:
        return tuple((float(self.time_s[a]), float(self.time_s[b])) for a, b in self.long_gaps)


def mocap_time_s(mocap: MocapRecording) -> np.ndarray:
    """``(frames,)`` time of each frame on the mocap clock (s)."""
    if mocap.time_s is not None:
        return np.asarray(mocap.time_s, dtype=np.float64)
    return np.arange(mocap.n_frames, dtype=np.float64) / mocap.fs_hz


def horizontal(vectors: np.ndarray, up_axis: int) -> np.ndarray:
    """Vectors ``(..., 3)`` with their component along the up axis set to zero."""
    out = np.array(vectors, dtype=np.float64, copy=True)
    out[..., up_axis] = 0.0
    return out


def kabsch(template: np.ndarray, observed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid fits ``observed ~ R @ template + t``, batched.

    Parameters
    ----------
    template:
        ``(k, 3)`` or ``(m, k, 3)`` points in the body frame.
    observed:
        ``(m, k, 3)`` the same points measured in the lab frame.

    Returns
    -------
    (R, t):
        ``(m, 3, 3)`` proper rotations (det +1) and ``(m, 3)`` translations.
    """
    obs = np.asarray(observed, dtype=np.float64)
    tmp = np.broadcast_to(np.asarray(template, dtype=np.float64), obs.shape)
    ct = tmp.mean(axis=1)
    co = obs.mean(axis=1)
    h = np.einsum("mki,mkj->mij", tmp - ct[:, None], obs - co[:, None])
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("mij,mjk->mik", u, vt)))
    corr = np.ones((obs.shape[0], 3))
    corr[:, 2] = d
    r = np.einsum("mji,mj,mkj->mik", vt, corr, u)
    t = co - np.einsum("mij,mj->mi", r, ct)
    return r, t


def _template(pos: np.ndarray, n_iter: int = 3) -> tuple[np.ndarray, float]:
    """Generalised Procrustes mean shape of ``(m, k, 3)`` fully seen frames."""
    centred = pos - pos.mean(axis=1, keepdims=True)
    tmpl = centred[0]
    for _ in range(n_iter):
        r, _ = kabsch(centred, np.broadcast_to(tmpl, centred.shape))
        aligned = np.einsum("mij,mkj->mki", r, centred)
        tmpl = aligned.mean(axis=0)
        tmpl = tmpl - tmpl.mean(axis=0)
    r, t = kabsch(tmpl, pos)
    fit = np.einsum("mij,kj->mki", r, tmpl) + t[:, None]
    rms = float(np.sqrt(np.mean(np.sum((fit - pos) ** 2, axis=2))))
    return tmpl, rms


def plate_track(
    mocap: MocapRecording,
    markers: tuple[str, ...] | list[str],
    *,
    max_gap_s: float = MAX_GAP_S,
    where: str = "",
) -> PlateTrack:
    """The reference point and orientation of the plate made of ``markers``.

    Parameters
    ----------
    mocap:
        The trial's mocap.
    markers:
        The plate's marker names (the manifest's ``mocap_markers``); their mean is the
        reference point.
    max_gap_s:
        Interior gaps up to this long are filled, longer ones excluded and reported.
    where:
        Context for error messages (e.g. ``"trial S01/T01 left"``).

    Raises
    ------
    InputError
        No markers given, a marker that is not in the file or has no sample in the whole
        recording, or no frame in which all the plate's markers are seen.
    """
    src = mocap.source or "mocap"
    ctx = f"'{src}' ({where})" if where else f"'{src}'"
    markers = tuple(markers)
    if not markers:
        raise InputError(
            f"{ctx}: no mocap markers for this leg; list the plate's markers in the"
            " manifest's mocap_markers column"
        )
    pos = np.stack([mocap.marker(m) for m in markers], axis=1)  # (frames, k, 3)
    seen_mk = np.isfinite(pos).all(axis=2)
    for j, m in enumerate(markers):
        if not seen_mk[:, j].any():
            raise InputError(
                f"{ctx}: marker {m!r} has no data in the whole recording; remove it from"
                " mocap_markers in the manifest or fix its name (the other markers of the plate"
                " then define the reference point)"
            )
    t = mocap_time_s(mocap)
    n, k = seen_mk.shape
    all_seen = seen_mk.all(axis=1)
    if not all_seen.any():
        raise InputError(
            f"{ctx}: the markers {list(markers)} are never all visible in one frame, so the"
            " plate's geometry is unknown; check mocap_markers (they must be one plate's)"
        )
    status = np.full(n, MISSING, dtype=np.int8)
    position = np.full((n, 3), np.nan)
    rotation = np.full((n, 3, 3), np.nan)
    status[all_seen] = SEEN
    position[all_seen] = pos[all_seen].mean(axis=1)
    rigidity = 0.0
    if k >= 3:
        tmpl, rigidity = _template(pos[all_seen])
        r, _ = kabsch(tmpl, pos[all_seen])
        rotation[all_seen] = r
        n_seen = seen_mk.sum(axis=1)
        partial = (n_seen >= 3) & ~all_seen
        if partial.any():
            idx = np.flatnonzero(partial)
            patterns, inverse = np.unique(seen_mk[idx], axis=0, return_inverse=True)
            for p, pat in enumerate(patterns):
                rows = idx[inverse.ravel() == p]
                r, tr = kabsch(tmpl[pat], pos[rows][:, pat])
                # the template is centred on the mean of all k markers: its centre maps
                # to t + R @ 0 = t
                position[rows] = tr
                rotation[rows] = r
                status[rows] = REBUILT
    else:
        tmpl = pos[np.flatnonzero(all_seen)[0]] - pos[np.flatnonzero(all_seen)[0]].mean(axis=0)
    long_gaps = _fill_gaps(t, position, rotation, status, max_gap_s * mocap.fs_hz, k >= 3)
    return PlateTrack(
        time_s=t,
        position_m=position,
        rotation=rotation,
        status=status,
        template_m=tmpl,
        long_gaps=long_gaps,
        markers=markers,
        fs_hz=mocap.fs_hz,
        up_axis=_AXES[mocap.up],
        rigidity_rms_m=rigidity,
        source=src,
    )


def _fill_gaps(
    t, position, rotation, status, max_frames, has_rotation
) -> tuple[tuple[int, int], ...]:
    """Fill short interior gaps in place; return the long ones."""
    valid = status != MISSING
    v_runs = runs(valid)
    long_gaps = []
    if v_runs.shape[0] < 2:
        return ()
    for (_, e0), (s1, _) in zip(v_runs[:-1], v_runs[1:], strict=True):
        gap = np.arange(e0, s1)
        if gap.size > max_frames:
            long_gaps.append((int(e0), int(s1 - 1)))
            continue
        before = np.arange(max(0, e0 - GAP_CONTEXT_FRAMES), e0)
        after = np.arange(s1, min(t.size, s1 + GAP_CONTEXT_FRAMES))
        before = before[valid[before]]
        after = after[valid[after]]
        ctx = np.concatenate([before, after])
        if ctx.size >= 4:
            position[gap] = CubicSpline(t[ctx], position[ctx], axis=0)(t[gap])
        else:
            for c in range(3):
                position[gap, c] = np.interp(t[gap], t[ctx], position[ctx, c])
        if has_rotation and np.isfinite(rotation[e0 - 1]).all() and np.isfinite(rotation[s1]).all():
            slerp = Slerp([t[e0 - 1], t[s1]], Rotation.from_matrix(rotation[[e0 - 1, s1]]))
            rotation[gap] = slerp(t[gap]).as_matrix()
        status[gap] = FILLED
    return tuple(long_gaps)


def captured(track: PlateTrack, t_start_s: np.ndarray, t_end_s: np.ndarray) -> np.ndarray:
    """Whether each interval lies wholly inside valid mocap (no missing frame in it).

    Parameters
    ----------
    t_start_s, t_end_s:
        ``(m,)`` interval ends on the mocap clock.

    Returns
    -------
    ``(m,)`` bool: every frame from the one at or before ``t_start_s`` to the one at or
    after ``t_end_s`` exists and is valid.
    """
    t0 = np.asarray(t_start_s, dtype=np.float64)
    t1 = np.asarray(t_end_s, dtype=np.float64)
    valid = track.valid
    # prefix sums of missing frames: an interval is clean when none lies in [j0, j1]
    miss = np.concatenate([[0], np.cumsum(~valid)])
    j0 = np.searchsorted(track.time_s, t0, side="right") - 1
    j1 = np.searchsorted(track.time_s, t1, side="left")
    inside = (j0 >= 0) & (j1 < track.n_frames) & (t1 >= t0)
    j0c = np.clip(j0, 0, track.n_frames - 1)
    j1c = np.clip(j1, 0, track.n_frames - 1)
    clean = (miss[j1c + 1] - miss[j0c]) == 0
    return inside & clean


def sample_track(track: PlateTrack, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reference point at arbitrary mocap times.

    A cubic spline through the valid frames of the run that holds each time (the plate
    moves smoothly between frames; linear interpolation would cut the corners of its
    path by up to a millimetre at 100 Hz).

    Parameters
    ----------
    t_s:
        ``(m,)`` mocap clock times.

    Returns
    -------
    (position_m, ok):
        ``(m, 3)`` positions (NaN where not ok) and ``(m,)`` bool: the time lies between
        two valid frames of one run.
    """
    t = np.asarray(t_s, dtype=np.float64)
    out = np.full((t.size, 3), np.nan)
    ok = captured(track, t, t)
    if not ok.any():
        return out, ok
    v_runs = runs(track.valid)
    run_of = (
        np.searchsorted(
            v_runs[:, 0], np.searchsorted(track.time_s, t, side="right") - 1, side="right"
        )
        - 1
    )
    for r in np.unique(run_of[ok]):
        s, e = v_runs[r]
        sel = ok & (run_of == r)
        if e - s >= 4:
            out[sel] = CubicSpline(track.time_s[s:e], track.position_m[s:e], axis=0)(t[sel])
        else:
            for c in range(3):
                out[sel, c] = np.interp(t[sel], track.time_s[s:e], track.position_m[s:e, c])
    return out, ok


class ReferenceStrides(NamedTuple):
    """Reference strides between pairs of mocap times (``(m,)`` arrays).

    ``length_m`` and ``length_horizontal_m`` (in the plane orthogonal to the up axis)
    are NaN where ``captured`` is False: not both ends and every frame between them
    valid.
    """

    length_m: np.ndarray
    length_horizontal_m: np.ndarray
    captured: np.ndarray


def reference_strides(
    track: PlateTrack, t_start_s: np.ndarray, t_end_s: np.ndarray
) -> ReferenceStrides:
    """The plate's displacement from ``t_start_s`` to ``t_end_s`` (mocap clock, ``(m,)``)."""
    t0 = np.asarray(t_start_s, dtype=np.float64)
    t1 = np.asarray(t_end_s, dtype=np.float64)
    cap = captured(track, t0, t1)
    p0, ok0 = sample_track(track, t0)
    p1, ok1 = sample_track(track, t1)
    cap &= ok0 & ok1
    d = p1 - p0
    return ReferenceStrides(
        np.where(cap, np.linalg.norm(d, axis=1), np.nan),
        np.where(cap, np.linalg.norm(horizontal(d, track.up_axis), axis=1), np.nan),
        cap,
    )
