"""The IMU's samples on the mocap clock: ``t_mocap = offset_s + i / fs_hz``.

``offset_s`` is the mocap time of the IMU's first sample (the manifest's
``mocap_offset_s``); ``fs_hz`` is the number of IMU samples per second of mocap time,
by default the rate the leg was processed with (nominal or calibrated).

Both can also be estimated from the recordings themselves by cross-correlating the
magnitude of the IMU's angular rate with the magnitude of the plate's angular rate
found in the mocap (:func:`pipeline.agreement.mocap_events.plate_angular_rate`). Both are
magnitudes of one rigid body's rotation, so they agree whatever the sensor's
orientation in its plate. Both are low-passed alike (second-order Butterworth, zero
phase, 8 Hz). The score of a candidate mapping is the Pearson correlation over the
valid mocap frames that it puts inside the IMU recording:

1. offset only: a grid over every offset that puts at least half of the valid mocap
   frames inside the IMU recording (one mocap frame apart), then a refinement to 0.5 ms;
2. offset and rate (``fit_rate=True``): from there, the rate too, by Nelder-Mead.

Steady walking is periodic, so a mapping shifted by one stride also correlates well. The
variability from stride to stride tells them apart. A start or stop seen by the mocap
tells them apart better. :attr:`Sync.peak` and :attr:`Sync.runner_up` (the best score
at least 0.3 s away) say how clear the choice was.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal

from ..stance import runs
from .mocap_events import plate_angular_rate
from .reference import PlateTrack

__all__ = ["ClockMap", "Sync", "cross_correlate", "LOWPASS_HZ"]

LOWPASS_HZ = 8.0
_MIN_FRACTION = 0.5
_RUNNER_UP_S = 0.3


@dataclass(frozen=True)
class ClockMap:
    """IMU sample index to mocap time.

    Attributes
    ----------
    offset_s:
        Mocap time of the IMU's first sample.
    fs_hz:
        IMU samples per second of mocap time.
    offset_source:
        ``"manifest"`` or ``"xcorr"``.
    fs_source:
        ``"leg"`` (the rate the leg was processed with) or ``"xcorr"``.
    """

    offset_s: float
    fs_hz: float
    offset_source: str = "manifest"
    fs_source: str = "leg"

    def to_mocap(self, i: np.ndarray) -> np.ndarray:
        """Mocap time (s) of IMU sample indices ``i`` (any shape, may be fractional)."""
        return self.offset_s + np.asarray(i, dtype=np.float64) / self.fs_hz

    def to_imu(self, t_s: np.ndarray) -> np.ndarray:
        """Fractional IMU sample index at mocap times ``t_s``."""
        return (np.asarray(t_s, dtype=np.float64) - self.offset_s) * self.fs_hz


@dataclass(frozen=True)
class Sync:
    """A cross-correlation estimate of the mapping.

    Attributes
    ----------
    offset_s, fs_hz:
        The best mapping.
    peak:
        Its correlation (1 is a perfect match).
    runner_up:
        The best correlation of an offset at least 0.3 s away (a stride's shift).
    n_frames:
        Mocap frames inside the IMU recording at the best mapping.
    """

    offset_s: float
    fs_hz: float
    peak: float
    runner_up: float
    n_frames: int

    @property
    def clear(self) -> bool:
        """A high peak well above any other: correlation at least 0.7, and the runner-up's
        mismatch ``1 - r`` at least 1.5 times the peak's."""
        return bool(self.peak >= 0.7 and (1.0 - self.runner_up) >= 1.5 * (1.0 - self.peak))


def _lowpass(x: np.ndarray, fs_hz: float) -> np.ndarray:
    sos = signal.butter(2, min(LOWPASS_HZ, 0.45 * fs_hz), fs=fs_hz, output="sos")
    return signal.sosfiltfilt(sos, x, padlen=min(9, x.size - 1))


def _mocap_rate_magnitude(track: PlateTrack) -> np.ndarray:
    w = np.linalg.norm(plate_angular_rate(track), axis=1)
    out = np.full(w.shape, np.nan)
    for s, e in runs(np.isfinite(w)):
        if e - s >= 10:
            out[s:e] = _lowpass(w[s:e], track.fs_hz)
    return out


def _score(
    imu: np.ndarray, fs_hz: float, t: np.ndarray, m: np.ndarray, offset: np.ndarray, min_frames: int
) -> tuple[np.ndarray, np.ndarray]:
    """Correlation at each offset (``(p,)``) and the frame count inside."""
    tau = (t[None, :] - offset[:, None]) * fs_hz  # fractional IMU samples, (p, f)
    inside = (tau >= 0) & (tau <= imu.size - 1)
    x = np.interp(tau, np.arange(imu.size), imu)
    cnt = inside.sum(axis=1)
    w = inside.astype(np.float64)
    c = np.maximum(cnt, 1)
    mx = (x * w).sum(axis=1) / c
    my = (m[None, :] * w).sum(axis=1) / c
    dx = (x - mx[:, None]) * w
    dy = (m[None, :] - my[:, None]) * w
    r = (dx * dy).sum(axis=1) / np.sqrt((dx**2).sum(axis=1) * (dy**2).sum(axis=1) + 1e-300)
    r[cnt < min_frames] = -np.inf
    return r, cnt


def cross_correlate(
    gyr_rad_s: np.ndarray,
    fs_hz: float,
    track: PlateTrack,
    *,
    around_s: float | None = None,
    window_s: float | None = None,
    fit_rate: bool = False,
    fixed_offset_s: float | None = None,
    max_rate_error: float = 0.01,
) -> Sync | None:
    """Estimate the mapping by cross-correlating angular-rate magnitudes.

    Parameters
    ----------
    gyr_rad_s:
        ``(n, 3)`` the leg's angular rate.
    fs_hz:
        The rate the leg was processed with (the starting guess of the rate).
    track:
        The leg's plate.
    around_s, window_s:
        Search only offsets within ``window_s`` of ``around_s`` (e.g. to check a
        manifest's offset); by default every offset with enough overlap.
    fit_rate:
        Estimate the rate too.
    fixed_offset_s:
        Keep this offset (e.g. the manifest's) and estimate the rate only, within
        ``max_rate_error`` (relative) of ``fs_hz``.

    Returns
    -------
    Sync, or ``None`` when the mocap has no plate orientation or too few frames overlap
    at any offset.
    """
    m = _mocap_rate_magnitude(track)
    ok = np.isfinite(m)
    if ok.sum() < 20:
        return None
    t = track.time_s[ok]
    m = m[ok]
    # thin to at most ~600 frames: the score is smooth at the filter's bandwidth
    step = max(1, int(np.ceil(t.size / 600)))
    t, m = t[::step], m[::step]
    imu = _lowpass(np.linalg.norm(np.asarray(gyr_rad_s, dtype=np.float64), axis=1), fs_hz)
    dur = (imu.size - 1) / fs_hz
    min_frames = max(10, int(_MIN_FRACTION * t.size)) if around_s is None else 10
    if fixed_offset_s is not None:
        return _fit_rate_only(imu, fs_hz, t, m, float(fixed_offset_s), step, max_rate_error)
    lo, hi = t[0] - dur, t[-1]
    if around_s is not None and window_s is not None:
        lo, hi = max(lo, around_s - window_s), min(hi, around_s + window_s)
    if hi <= lo:
        return None
    grid = np.arange(lo, hi + 0.5 / track.fs_hz, 1.0 / track.fs_hz)
    r = np.empty(grid.size)
    for a in range(0, grid.size, 256):
        r[a : a + 256], _ = _score(imu, fs_hz, t, m, grid[a : a + 256], min_frames)
    if not np.isfinite(r).any():
        return None
    best = float(grid[int(np.argmax(r))])
    far = np.abs(grid - best) >= _RUNNER_UP_S
    runner = float(np.max(r[far])) if far.any() and np.isfinite(r[far]).any() else -np.inf
    fine = best + np.arange(-15.0, 15.5, 0.5) * 1e-3
    rf, _ = _score(imu, fs_hz, t, m, fine, min_frames)
    best = float(fine[int(np.argmax(rf))])
    fs_best = float(fs_hz)
    if fit_rate:
        t_mid = 0.5 * (t[0] + t[-1])

        def cost(p):
            # parameterise by the offset at the middle of the mocap so the two decouple
            fs_c = fs_hz * (1.0 + 1e-3 * p[1])
            off = t_mid - (t_mid - best) * fs_hz / fs_c + 1e-3 * p[0]
            sc, _ = _score(imu, fs_c, t, m, np.array([off]), min_frames)
            return -sc[0] if np.isfinite(sc[0]) else 1.0

        res = optimize.minimize(
            cost,
            np.zeros(2),
            method="Nelder-Mead",
            options={
                "xatol": 1e-3,
                "fatol": 1e-7,
                "initial_simplex": np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 2.0]]),
            },
        )
        fs_best = float(fs_hz * (1.0 + 1e-3 * res.x[1]))
        best = float(t_mid - (t_mid - best) * fs_hz / fs_best + 1e-3 * res.x[0])
    peak, cnt = _score(imu, fs_best, t, m, np.array([best]), min_frames)
    return Sync(
        offset_s=best,
        fs_hz=fs_best,
        peak=float(peak[0]),
        runner_up=runner,
        n_frames=int(cnt[0]) * step,
    )


def _fit_rate_only(imu, fs_hz, t, m, offset, step, max_rate_error) -> Sync | None:
    rel = np.arange(-max_rate_error, max_rate_error + 1e-12, 5e-5)
    sc = np.array([_score(imu, fs_hz * (1 + e), t, m, np.array([offset]), 10)[0][0] for e in rel])
    if not np.isfinite(sc).any():
        return None
    i = int(np.argmax(sc))
    far = np.abs(rel - rel[i]) >= 2e-3
    runner = float(np.max(sc[far])) if far.any() and np.isfinite(sc[far]).any() else -np.inf
    res = optimize.minimize_scalar(
        lambda e: -_score(imu, fs_hz * (1 + e), t, m, np.array([offset]), 10)[0][0],
        bounds=(rel[max(i - 1, 0)], rel[min(i + 1, rel.size - 1)]),
        method="bounded",
        options={"xatol": 1e-7},
    )
    fs_best = float(fs_hz * (1 + res.x))
    peak, cnt = _score(imu, fs_best, t, m, np.array([offset]), 10)
    return Sync(
        offset_s=offset,
        fs_hz=fs_best,
        peak=float(peak[0]),
        runner_up=runner,
        n_frames=int(cnt[0]) * step,
    )
