"""Time stamps that jitter: the rate from the stamps and the samples really lost.

Closed-form synthetic stamps (a known rate; Gaussian, bounded and arrival-bunching jitter;
late-then-early pairs; real losses; duplicates), property tests (the inserted samples
are exactly the removed ones; the rate within its stated tolerance), the honesty of the
standard error, the real recordings (every pyshoe-vicon walk, the x-io short walk), and
bad input.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.errors import InputError
from pipeline.io import estimate_rate, find_gaps, read_imu, read_manifest
from pipeline.io.timing import find_lost_samples, index_steps
from tests.conftest import shared_file

PROPS = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
SLOW_PROPS = settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
CANON = "time_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s"

# --------------------------------------------------------------------------- stamps


def _kept(n: int, lost_runs: list[tuple[int, int]]) -> np.ndarray:
    """Sample indices kept when runs ``(start, length)`` of samples are lost."""
    keep = np.ones(n, bool)
    for s, m in lost_runs:
        keep[s : s + m] = False
    return np.flatnonzero(keep)


def _truth(k: np.ndarray) -> tuple[list[int], list[int]]:
    """Positions (in the kept series) and sizes of the gaps of kept sample indices."""
    inc = np.diff(k)
    at = np.flatnonzero(inc > 1)
    return (at + 1).tolist(), (inc[at] - 1).tolist()


def _fifo(n: int, fs: float, rng: np.random.Generator, latency_s: float = 0.007) -> np.ndarray:
    """Stamps taken on arrival through a first-in first-out link: each sample waits
    U(0, latency) and cannot overtake the one before (steps 0 to ~12 ms at 200 Hz)."""
    t = np.arange(n) / fs + rng.uniform(0.0, latency_s, n)
    return np.maximum.accumulate(t) + np.arange(n) * 1e-9


def _polled(n: int, fs: float, rng: np.random.Generator) -> np.ndarray:
    """A host that reads the buffer every U(1, 11) ms and stamps what it finds, 20 us
    apart: samples arrive in bunches."""
    g = np.arange(n) / fs + 1e-3
    polls = np.cumsum(rng.uniform(1e-3, 11e-3, int((g[-1] + 0.1) / 1e-3) + 10))
    j = np.searchsorted(polls, g)
    first = np.concatenate(([True], j[1:] != j[:-1]))
    start = np.flatnonzero(first)
    in_bunch = np.arange(n) - start[np.cumsum(first) - 1]
    return polls[j] + 2e-5 * in_bunch


def _line_rate(t: np.ndarray, k: np.ndarray | None = None) -> float:
    """Straight-line (least-squares) rate of stamps against their index."""
    k = np.arange(t.size, dtype=np.float64) if k is None else np.asarray(k, np.float64)
    kc, tc = k - k.mean(), t - t.mean()
    return float((kc * kc).sum() / (kc * tc).sum())


# --------------------------------------------------------------------------- closed form


def test_clean_stamps_exact_rate_no_gaps():
    fs = 398.3
    t = 12.5 + np.arange(4000) / fs
    est = estimate_rate(t)
    assert est.fs_hz == pytest.approx(fs, rel=1e-10)
    assert est.offset_s == pytest.approx(12.5, abs=1e-9)
    assert est.n_gaps == est.n_missing == est.n_duplicates == 0
    assert est.fs_se_hz < 1e-6
    assert find_lost_samples(t)[0].size == 0


def test_late_then_early_pair_is_jitter_not_a_gap():
    # one stamp 0.8 period late, the next on time: steps 1.8 and 0.2 periods (sum 2)
    fs = 200.0
    t = np.arange(1000) / fs
    t[430] += 0.8 / fs
    steps = np.diff(t) * fs
    assert steps[429] == pytest.approx(1.8) and steps[430] == pytest.approx(0.2)
    # the step-only rule takes it for a lost sample...
    assert int((index_steps(np.diff(t), float(np.median(np.diff(t)))) > 1).sum()) == 1
    # ...what follows says otherwise
    pos, miss = find_lost_samples(t)
    assert pos.size == 0 and miss.size == 0
    est = estimate_rate(t)
    assert est.n_gaps == 0
    assert est.fs_hz == pytest.approx(fs, rel=1e-6)


def test_two_period_step_with_normal_neighbours_is_a_lost_sample():
    fs = 200.0
    k = _kept(1000, [(500, 1)])
    t = k / fs
    pos, miss = find_lost_samples(t)
    assert pos.tolist() == [500] and miss.tolist() == [1]
    est = estimate_rate(t)
    assert (est.n_gaps, est.n_missing) == (1, 1)
    assert est.fs_hz == pytest.approx(fs, rel=1e-12)


def test_loss_next_to_late_stamp_and_at_the_ends():
    fs = 100.0
    k = _kept(300, [(1, 2), (150, 3), (297, 1)])
    t = k / fs
    t[100] += 0.7 / fs  # a late stamp away from the losses
    pos, miss = find_lost_samples(t)
    assert (pos.tolist(), miss.tolist()) == _truth(k)


def test_stall_that_the_host_catches_up_with_inserts_nothing():
    # 30 samples held back for 150 ms, then delivered 10 us apart: one step of 31
    # periods, then 29 of almost nothing
    fs = 200.0
    t = np.arange(2000) / fs
    t[800:830] = t[830] - np.arange(30, 0, -1) * 1e-5
    assert np.diff(t).max() * fs > 30
    assert find_lost_samples(t)[0].size == 0
    est = estimate_rate(t)
    assert est.n_missing == 0
    assert est.fs_hz == pytest.approx(fs, rel=1e-5)


def test_long_break_is_one_gap_at_its_step():
    # a link down for 10 s at 100 Hz: 999 samples at one step, nothing around it
    fs = 100.0
    k = _kept(3000, [(1200, 999)])
    t = k / fs + np.random.default_rng(3).normal(0, 0.05, k.size) / fs
    pos, miss = find_lost_samples(t)
    assert (pos.tolist(), miss.tolist()) == ([1200], [999])


def test_duplicates_are_dropped_and_counted():
    fs = 256.0
    k = _kept(3000, [(1000, 2)])
    t = k / fs
    t = np.insert(t, [10, 10, 2000], t[[10, 10, 2000]])
    est = estimate_rate(t)
    assert est.n_duplicates == 3 and est.n_used == k.size
    assert (est.n_gaps, est.n_missing) == (1, 2)
    assert est.fs_hz == pytest.approx(fs, rel=1e-12)


@pytest.mark.parametrize("model", ["fifo", "polled"])
def test_arrival_bunching_rate_is_the_line_fit(model):
    """Stamps that step between 0 and 12 ms or more around 5 ms: the rate is the straight
    line's (the step-only rule read each long step as lost samples: 240 Hz and more)."""
    rng = np.random.default_rng(7)
    fs = 200.007
    t = _fifo(20000, fs, rng) if model == "fifo" else _polled(20000, fs, rng)
    dt = np.diff(t)
    assert dt.min() < 1e-4 and dt.max() > 0.0115
    est = estimate_rate(t)
    assert est.n_missing == 0
    assert abs(est.fs_hz - _line_rate(t)) < 1e-3
    assert abs(est.fs_hz - fs) < 4 * est.fs_se_hz + 1e-6
    # the step-only rule, for the record
    inc = index_steps(dt, float(np.median(dt)))
    k = np.concatenate(([0], np.cumsum(inc)))
    assert _line_rate(t, k) > 1.15 * fs


def test_many_losses_under_bunching_jitter():
    # 150 single losses in 20 000 samples (0.75 %), arrival jitter of 1.4 periods: a
    # period averaged over the rows is 0.75 % off, the period's tilt correction is not
    rng = np.random.default_rng(100)
    fs = 200.0
    t_all = _fifo(20000, fs, rng)
    starts = rng.choice(np.arange(400, 19600), size=150, replace=False)
    k = _kept(20000, [(int(s), 1) for s in starts])
    t = t_all[k]
    pos, miss = find_lost_samples(t)
    assert int(miss.sum()) == sum(_truth(k)[1]) == 150
    est = estimate_rate(t)
    assert abs(est.fs_hz - fs) < 4 * est.fs_se_hz


# --------------------------------------------------------------------------- properties


@st.composite
def _clean_case(draw, max_n: int = 3000):
    """Stamps with bounded jitter, late-then-early pairs and losses, all known. (A late
    stamp is never the first or last: there, nothing after it can tell it from a loss.)"""
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(40, max_n))
    rng = np.random.default_rng(seed)
    fs = draw(st.sampled_from([100.0, 102.4, 200.0, 256.0, 400.0])) * (
        1 + draw(st.floats(-0.005, 0.005))
    )
    amp = draw(st.floats(0.0, 0.2))  # uniform jitter half-width, periods
    gaussian = draw(st.booleans())
    n_lost = draw(st.integers(0, max(n // 60, 1)))
    runs = []
    for _ in range(n_lost):
        runs.append((int(rng.integers(1, n - 5)), int(rng.integers(1, 5))))
    k = _kept(n, runs)
    if gaussian:
        e = np.clip(rng.normal(0.0, amp / 2, k.size), -amp, amp)
    else:
        e = rng.uniform(-amp, amp, k.size)
    t = draw(st.floats(-100, 100)) + (k + e) / fs
    # late stamps (then an early step) away from the losses: 2 rows from any gap
    truth_pos, _ = _truth(k)
    n_pairs = draw(st.integers(0, max(k.size // 80, 1)))
    late_max = 0.95 - 2 * amp
    free = np.ones(k.size, bool)
    free[[0, -1]] = False
    for p in truth_pos:
        free[max(p - 3, 0) : p + 3] = False
    rows = np.flatnonzero(free)
    if rows.size and late_max > 0.3:
        for r in rng.choice(rows, size=min(n_pairs, rows.size), replace=False):
            t[r] += rng.uniform(0.3, late_max) / fs
    return t, k, fs


def test_two_lost_in_a_short_recording_are_two():
    """Found by the property below (hypothesis, 2026-12-25): 38 stamps at about 100.4 Hz,
    jitter up to 0.36 periods, two samples lost after row 20, had been found as one: the
    level windows are 9 rows, and 17 of the 21 contrasts the period's refinement takes
    straddle the loss, so their mode read it as a drift (the period 1.8 % long). Under six
    windows the unrefined period is tried too and the better-fitting losses kept. (Only
    skipping the refinement there fixed this case but failed 12 of 1500 simulated
    recordings of 40-120 rows, against 0; the two starts together fail the same 7 of 4500
    as the refinement alone.)"""
    t = np.array(
        [0.00173568, 0.01043078, 0.02040322, 0.0309922, 0.03838562, 0.05176487, 0.0607174]
        + [0.07055545, 0.0784631, 0.09026504, 0.09886698, 0.11117359, 0.11848778]
        + [0.1290565, 0.140493, 0.15172315, 0.16121667, 0.17149759, 0.18033517]
        + [0.18970907, 0.20087704, 0.22967792, 0.24071138, 0.25036732, 0.25830168]
        + [0.26825191, 0.27831634, 0.28813678, 0.29919146, 0.30994788, 0.31848607]
        + [0.33000449, 0.34142254, 0.34942179, 0.35860072, 0.3689254, 0.37937965]
        + [0.3881391]
    )
    pos, miss = find_lost_samples(t)
    assert pos.tolist() == [21] and miss.tolist() == [2]


@PROPS
@given(case=_clean_case())
def test_property_inserted_samples_are_exactly_the_removed_ones(case):
    t, k, fs = case
    assert (np.diff(t) > 0).all()
    pos, miss = find_lost_samples(t)
    # Exact, except within the last TAIL rows: a loss there has too few rows after it to
    # read its level, and its count may be split over its step and the next ones (seen:
    # 4 lost 5 rows before the end, with jitter of 0.2 periods, found as 3 + 1 at the
    # next row); there the number lost must still be right, placed in the tail.
    tail = 10
    true_pos, true_miss = _truth(k)
    end = k.size - tail
    got = [(p, m) for p, m in zip(pos.tolist(), miss.tolist(), strict=True) if p < end]
    want = [(p, m) for p, m in zip(true_pos, true_miss, strict=True) if p < end]
    assert got == want
    assert int(miss[pos >= end].sum()) == sum(
        m for p, m in zip(true_pos, true_miss, strict=True) if p >= end
    )
    est = estimate_rate(t)
    assert est.n_missing == int(k[-1] - k[0] + 1 - k.size)
    # stated tolerance: 5 standard errors; and 2e-4 relative on 1000 samples or more
    # (where one SE is at most about 1.3e-5: jitter SD 0.115 period x sqrt(12) / n^1.5)
    assert abs(est.fs_hz - fs) <= 5 * est.fs_se_hz + 1e-9 * fs
    if k.size >= 1000:
        assert abs(est.fs_hz / fs - 1) < 2e-4


@st.composite
def _bunched_case(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = 8000
    fs = 200.0 * (1 + draw(st.floats(-0.005, 0.005)))
    polled = draw(st.booleans())
    t_all = _polled(n, fs, rng) if polled else _fifo(n, fs, rng)
    n_lost = draw(st.integers(0, 12))
    starts = rng.choice(np.arange(300, n - 300), size=n_lost, replace=False)
    k = _kept(n, [(int(s), int(rng.integers(1, 4))) for s in starts])
    return t_all[k], k, fs


@SLOW_PROPS
@given(case=_bunched_case())
def test_property_bunched_stamps_count_and_place_losses(case):
    """Arrival-bunching stamps (steps 0 to 12 ms and more around 5 ms) with losses 300
    rows or more from the ends: as many samples inserted as were lost, each within the
    comparison window of where it was lost; the rate within 5 SE of the truth."""
    t, k, fs = case
    pos, miss = find_lost_samples(t)
    true_pos, true_miss = _truth(k)
    assert int(miss.sum()) == sum(true_miss)
    est = estimate_rate(t)
    got = np.repeat(pos, miss)
    want = np.repeat(true_pos, true_miss)
    if want.size:
        assert np.abs(got[:, None] - want[None, :]).min(axis=1).max() <= est.window
    assert abs(est.fs_hz - fs) <= 5 * est.fs_se_hz


@PROPS
@given(case=_clean_case(max_n=600))
def test_property_reader_fills_exactly_the_lost_rows(tmp_path, case):
    """Through a canonical file: the inserted rows (row index -1) are exactly the lost
    samples, every other row is the file's."""
    t, k, fs = case
    lines = [CANON] + [
        f"{float(ti)!r},{float(ki) * 0.01!r},0,9.81,0,0,0" for ti, ki in zip(t, k, strict=True)
    ]
    path = tmp_path / "rec.csv"
    path.write_text("\n".join(lines) + "\n")
    rec = read_imu(path)
    n_full = int(k[-1] - k[0] + 1)
    assert rec.n_samples == n_full
    grid = k - k[0]
    inserted = np.setdiff1d(np.arange(n_full), grid)
    np.testing.assert_array_equal(np.flatnonzero(rec.rows() < 0), inserted)
    np.testing.assert_array_equal(rec.rows()[grid], np.arange(k.size))
    np.testing.assert_allclose(rec.acc_m_s2[:, 0], (np.arange(n_full) + k[0]) * 0.01, atol=1e-12)


# --------------------------------------------------------------------------- honesty


@pytest.mark.parametrize("model", ["gaussian", "pairs", "fifo", "polled"])
def test_standard_error_is_honest(model):
    """Over 40 recordings of each kind (10 000 samples, some with losses) the rate's
    error in standard errors has an SD near one and 95 % within two."""
    z = []
    for seed in range(40):
        rng = np.random.default_rng(1000 + seed)
        fs = 200.0 * (1 + rng.uniform(-0.005, 0.005))
        n = 10000
        if model == "gaussian":
            t = (np.arange(n) + np.clip(rng.normal(0, 0.1, n), -0.45, 0.45)) / fs
        elif model == "pairs":
            t = (np.arange(n) + rng.normal(0, 0.02, n)) / fs
            late = rng.choice(np.arange(1, n - 1), size=40, replace=False)
            t[late] += rng.uniform(0.3, 0.9, late.size) / fs
        elif model == "fifo":
            t = _fifo(n, fs, rng)
        else:
            t = _polled(n, fs, rng)
        if seed % 2:
            starts = rng.choice(np.arange(300, n - 300), size=10, replace=False)
            t = t[_kept(n, [(int(s), 1) for s in starts])]
        est = estimate_rate(t)
        z.append((est.fs_hz - fs) / est.fs_se_hz)
    z = np.asarray(z)
    assert 0.6 < z.std() < 1.5, z
    assert np.mean(np.abs(z) < 2) >= 0.85, z


# --------------------------------------------------------------------------- real files


def _pyshoe_walks():
    manifest = shared_file("pyshoe-vicon/manifest.csv")
    return [manifest.parent / p for p in pd.read_csv(manifest)["imu_path"]]


def test_pyshoe_readme_claim_no_sample_lost():
    """The README: now and then one stamp up to 4 ms late and the next early, no sample
    lost, a line fit gives 200.00 Hz. Checked here from the stamps alone: the index that
    a straight line implies, round((t - t0) fs), leaves the row count on single rows
    only (by one, and back), and never stays off."""
    for path in _pyshoe_walks():
        t = pd.read_csv(path)["time_s"].to_numpy()
        rows = np.arange(t.size)
        fs_line = _line_rate(t)
        t0 = t.mean() - rows.mean() / fs_line
        off = np.rint((t - t0) * fs_line).astype(int) - rows
        assert np.abs(off).max() <= 1, path.name
        assert not (off[1:] * off[:-1]).any(), path.name  # never two rows in a row
        assert abs(fs_line - 200.0) < 0.005, path.name
        late_ms = ((t - t0) * fs_line - rows).max() / fs_line * 1e3
        assert late_ms < 4.0, path.name


def test_pyshoe_no_sample_inserted_and_rate_is_the_line_fit():
    n_walks = 0
    for path in _pyshoe_walks():
        n_walks += 1
        t = pd.read_csv(path)["time_s"].to_numpy()
        rec = read_imu(path, fs_nominal_hz=200.0)
        assert rec.report.gaps == (), path.name
        assert rec.n_samples == t.size and (rec.rows() >= 0).all(), path.name
        est = estimate_rate(t)
        assert est.n_missing == 0, path.name
        assert abs(est.fs_hz - _line_rate(t)) < 0.01, path.name
        assert est.fs_se_hz < 0.001, path.name
    assert n_walks == 10


def test_pyshoe_the_late_stamp_that_was_taken_for_a_gap():
    # 2017-11-22-11-36-45, row 430: 2.75 ms late (steps 7.78 then 2.15 ms); the
    # step-only rule inserted a sample there
    path = shared_file("pyshoe-vicon/2017-11-22-11-36-45.csv")
    t = pd.read_csv(path)["time_s"].to_numpy()
    dt = np.diff(t)
    assert dt[429] == pytest.approx(7.778e-3, abs=1e-6) and dt[430] == pytest.approx(
        2.148e-3, abs=1e-6
    )
    assert np.flatnonzero(index_steps(dt, float(np.median(dt))) > 1).tolist() == [429]
    assert find_gaps(t)[0].size == 0


def test_pyshoe_manifest_reads_without_gaps():
    study = read_manifest(shared_file("pyshoe-vicon/manifest.csv"))
    for trial in study.trials:
        for leg in trial.legs:
            assert leg.report.gaps == (), trial.trial


def test_xio_short_walk_rate_unchanged_within_its_standard_error():
    rec = read_imu(shared_file("xio-gait-tracking/short_walk.csv"), fs_nominal_hz=400.0)
    t = rec.time_s[rec.rows() >= 0]
    est = estimate_rate(t)
    # 398.3127262 Hz with the step-only rule (165 gaps, 244 samples), measured before
    assert (est.n_gaps, est.n_missing) == (165, 244)
    assert 1e-6 < est.fs_se_hz < 1e-3
    assert abs(est.fs_hz - 398.3127262) < est.fs_se_hz
    # the straight (least-squares) line on the same indices: within 3 SE (the stamps'
    # residuals are skewed, so the Huber and least-squares lines differ by about 2 SE)
    assert abs(est.fs_hz - _line_rate(t, np.flatnonzero(rec.rows() >= 0))) < 3 * est.fs_se_hz


# --------------------------------------------------------------------------- counters, bad input


def test_sample_counter_is_authoritative(tmp_path):
    # stamps that stay one period late from row 50 on (a host clock step), counter
    # continuous: nothing inserted; counter that skips while the stamps do not: filled
    lines = ["sample," + CANON]
    for i in range(100):
        t = i / 100.0 + (0.01 if i >= 50 else 0.0)
        s = i + (1 if i >= 80 else 0)
        lines.append(f"{s},{t!r},0,0,9.81,0,0,0")
    path = tmp_path / "both.csv"
    path.write_text("\n".join(lines) + "\n")
    rec = read_imu(path)
    assert rec.report.gaps == ((80, 1),)
    t = np.array([float(x.split(",")[1]) for x in lines[1:]])
    assert find_lost_samples(t)[0].tolist() == [50]  # what the stamps alone would say
    # estimate_rate takes a counter as given: a late stamp and a counter that skips
    s = np.arange(200) + (np.arange(200) >= 120)
    t = s / 50.0
    t[60] += 0.9 / 50.0
    est = estimate_rate(t, sample=s)
    assert (est.n_gaps, est.n_missing) == (1, 1)
    assert est.fs_hz == pytest.approx(50.0, rel=1e-9)


def test_bad_stamps_keep_their_clear_messages(tmp_path):
    with pytest.raises(
        InputError, match=r"sample 2 .* is earlier than the one before.*sort the rows"
    ):
        estimate_rate(np.array([0.0, 0.1, 0.05, 0.2]))
    with pytest.raises(InputError, match=r"need at least two distinct stamps"):
        estimate_rate(np.full(50, 3.0))
    with pytest.raises(InputError, match=r"sample counter has 3 values for 4 stamps"):
        estimate_rate(np.array([0.0, 0.1, 0.2, 0.3]), sample=np.arange(3))
    with pytest.raises(InputError, match=r"counter must increase"):
        estimate_rate(np.array([0.0, 0.1, 0.2, 0.3]), sample=np.array([0, 1, 1, 2]))
    # a host that stamps bunches with the same stamp: refused by the reader, naming the row
    lines = [CANON] + [f"{(i // 3) * 0.015!r},{i},0,9.81,0,0,0" for i in range(30)]
    path = tmp_path / "bunched.csv"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(
        InputError, match=r"line 3: .*repeats the row before \(line 2\) with other values"
    ):
        read_imu(path)
    # stamps that go back
    lines = [CANON] + [f"{t!r},0,0,9.81,0,0,0" for t in (0.0, 0.01, 0.02, 0.015, 0.03)]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(
        InputError, match=r"line 5: time stamp .*0\.015 goes back from 0\.02 at line 4"
    ):
        read_imu(path)
