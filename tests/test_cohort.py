"""gaitcal cohort: one fit per subject in this process or on a real Dask LocalCluster;
the same numbers either way, after a worker is lost mid-run, and after an interrupted run
is resumed; a subject with bad data is recorded with its error and the others finish."""

from __future__ import annotations

import json
import os
import shutil
import signal
from pathlib import Path

import pandas as pd
import pytest

from calib.cli import main
from calib.cohort import SUMMARY_COLUMNS, CohortSpec, run_cohort, worker_env

SPEC = CohortSpec({"mocap": 1.0}, zupt="pivot")
BAD = "C003"
#: the persistent XLA cache only saves compile time; results never depend on it
CACHE = os.environ.get("GAITCAL_TEST_JAX_CACHE", str(Path.home() / ".cache" / "gaitcal" / "jax"))


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    """Three shank-mounted wearers, two short walks each; one IMU file of C003 is junk."""
    from pipeline.sim import simulate_study, write_sim_study

    sim = simulate_study(
        "cohort", seed=3, n_subjects=3, n_trials=2, mount="shank", walk_length_m=3.0
    )
    manifest = write_sim_study(sim, tmp_path_factory.mktemp("study"))
    rows = pd.read_csv(manifest)
    bad = rows[(rows["subject"] == BAD) & (rows["side"] == "right")]["imu_path"].iloc[-1]
    (manifest.parent / bad).write_text("acc_x_g,acc_y_g\nnot,numbers\n", encoding="utf-8")
    return manifest


@pytest.fixture(scope="module")
def in_process(study, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("in_process")
    run_cohort(study, SPEC, out, progress=False, jax_cache=CACHE)
    return out


def records(out: Path) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in sorted((out / "subjects").glob("*.json"))}


def assert_same_numbers(a: dict[str, dict], b: dict[str, dict]) -> None:
    assert sorted(a) == sorted(b)
    for s in a:
        ra, rb = a[s], b[s]
        assert ra["status"] == rb["status"], s
        if ra["status"] != "ok":
            continue
        assert [(p["kind"], p["owner"], p["side"]) for p in ra["params"]] == [
            (p["kind"], p["owner"], p["side"]) for p in rb["params"]
        ]
        for pa, pb in zip(ra["params"], rb["params"], strict=True):
            assert pa["value"] == pytest.approx(pb["value"], abs=1e-9, rel=0), (s, pa)
            assert (pa["se"] is None) == (pb["se"] is None), (s, pa, pb)
            if pa["se"] is not None:
                assert pa["se"] == pytest.approx(pb["se"], abs=1e-9, rel=0), (s, pa)
        assert ra["n_strides"] == rb["n_strides"]
        for when in ("before", "after"):
            for side, e in ra[when].items():
                for k, v in e.items():
                    assert v == pytest.approx(rb[when][side][k], abs=1e-9, rel=0), (s, when, k)


@pytest.mark.slow
def test_bad_subject_is_recorded_and_the_others_finish(in_process, study):
    recs = records(in_process)
    assert sorted(recs) == ["C001", "C002", "C003"]
    assert "C003_T02_right" in recs[BAD]["status"]  # the message names the bad file
    assert recs["C001"]["status"] == "ok"  # the others are fitted all the same
    summary = pd.read_csv(in_process / "summary.csv")
    assert list(summary.columns) == SUMMARY_COLUMNS
    assert len(summary) == 6  # a row per subject and leg, the bad subject included
    assert (summary.loc[summary["subject"] == BAD, "status"] != "ok").all()
    ok = summary[summary["status"] == "ok"]
    assert ok[["stationary_threshold_m_s2", "fs_effective_hz", "scale"]].notna().all().all()
    assert (summary["mount"] == "shank").all() and (ok["zupt"] == "pivot").all()
    assert (ok["n_strides"] > 0).all()
    for _, row in summary.iterrows():  # the edge of a leg's threshold, as its record has it
        judged = [
            e for e in recs[row["subject"]].get("edges", []) if e["side"] in (row["side"], "both")
        ]
        want = (judged[0]["steep_side"] or "none") if judged else "not judged"
        assert row["threshold_edge"] == (want if row["status"] == "ok" else "not judged")
    assert ok["device"].tolist() == [
        f"BR{s[1:]}-{side[0].upper()}" for s, side in zip(ok["subject"], ok["side"], strict=True)
    ]
    pd.testing.assert_frame_equal(
        pd.read_parquet(in_process / "summary.parquet"),
        summary,
        check_dtype=False,
        atol=1e-12,
        rtol=0,
    )


@pytest.mark.slow
def test_local_cluster_loses_a_worker_mid_run_and_gives_the_same_numbers(
    in_process, study, tmp_path
):
    from distributed import Client, LocalCluster

    out = tmp_path / "cluster"
    killed: dict = {}
    with (
        LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            env=worker_env(CACHE),
            dashboard_address=":0",
        ) as cluster,
        Client(cluster) as client,
    ):
        pids = client.run(os.getpid)

        order = []

        def kill_a_busy_worker(record):
            order.append(record["subject"])
            if killed:
                return
            busy = [w for w, keys in client.processing().items() if keys]
            assert busy, "no task in flight when the first result landed"
            killed["pid"] = pids[busy[0]]
            os.kill(killed["pid"], signal.SIGKILL)

        run_cohort(study, SPEC, out, client=client, progress=False, on_result=kill_a_busy_worker)
    assert killed, "no worker was killed"
    recs = records(out)
    assert sorted(recs) == ["C001", "C002", "C003"]  # every subject has its result
    # the work in flight on the killed worker was done again by a live one
    later = [int(recs[s]["host"].rsplit(":", 1)[1]) for s in order[1:]]
    assert len(later) == 2 and killed["pid"] not in later
    assert all("internal error" not in r["status"] for r in recs.values())
    assert_same_numbers(records(in_process), recs)


@pytest.mark.slow
def test_interrupted_run_resumes_skips_finished_subjects_and_matches(in_process, study, tmp_path):
    out = tmp_path / "resumed"

    def interrupt(record):
        raise KeyboardInterrupt  # as Ctrl-C right after the first subject was written

    with pytest.raises(KeyboardInterrupt):
        run_cohort(study, SPEC, out, progress=False, jax_cache=CACHE, on_result=interrupt)
    first = records(out)
    assert len(first) == 1
    (done,) = first
    before = (out / "subjects" / f"{done}.json").read_bytes()
    (out / "subjects" / ".C002.json.tmp.part").write_text("{half a file")  # a crash's leftover
    seen = []
    table = run_cohort(
        study,
        SPEC,
        out,
        progress=False,
        jax_cache=CACHE,
        on_result=lambda r: seen.append(r["subject"]),
    )
    assert sorted(seen) == sorted({"C001", "C002", "C003"} - {done})  # finished one skipped
    assert (out / "subjects" / f"{done}.json").read_bytes() == before
    assert_same_numbers(records(in_process), records(out))
    ref = pd.read_csv(in_process / "summary.csv").drop(columns="fit_s")
    got = table.drop(columns="fit_s")
    pd.testing.assert_frame_equal(
        got.reset_index(drop=True), ref, check_dtype=False, atol=1e-9, rtol=0
    )
    # a third run has nothing left to do
    again = []
    run_cohort(study, SPEC, out, progress=False, jax_cache=CACHE, on_result=again.append)
    assert again == []


@pytest.mark.slow
def test_other_settings_in_the_same_folder_are_refused(in_process, study, tmp_path, capsys):
    out = tmp_path / "copy"
    shutil.copytree(in_process, out)
    rc = main(["cohort", str(study), "--out", str(out), "--shared-threshold", "--quiet"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "other settings" in err and "--force" in err and len(err.strip().splitlines()) == 1


def test_bad_input_exits_2(tmp_path, capsys):
    assert main(["cohort", str(tmp_path / "none.csv"), "--out", str(tmp_path / "o")]) == 2
    assert "no such file" in capsys.readouterr().err
    (tmp_path / "m.csv").write_text("subject,trial\nA,1\n")
    assert main(["cohort", str(tmp_path / "m.csv"), "--out", str(tmp_path / "o2")]) == 2
    assert (
        main(
            [
                "cohort",
                str(tmp_path / "m.csv"),
                "--objective",
                "nope",
                "--out",
                str(tmp_path / "o3"),
            ]
        )
        == 2
    )
    assert "unknown objective" in capsys.readouterr().err
    assert not (tmp_path / "o2").exists() and not (tmp_path / "o3").exists()


@pytest.mark.slow
def test_a_record_from_before_the_edge_check_reads_not_judged(in_process, study, tmp_path):
    """A subject record written before the edge check (no "edges") is summarised as
    "not judged", never as "none"."""
    from calib.cohort import _split_manifest, summary_frame

    out = tmp_path / "old"
    shutil.copytree(in_process, out)
    rec_path = out / "subjects" / "C001.json"
    rec = json.loads(rec_path.read_text())
    assert rec["status"] == "ok" and "edges" in rec
    del rec["edges"]
    rec_path.write_text(json.dumps(rec))
    subjects, _, rows = _split_manifest(study, out)
    table = summary_frame(out, subjects, rows)
    assert (table.loc[table["subject"] == "C001", "threshold_edge"] == "not judged").all()
    new = pd.read_csv(in_process / "summary.csv")
    others = table["subject"] != "C001"
    assert table.loc[others, "threshold_edge"].tolist() == (
        new.loc[new["subject"] != "C001", "threshold_edge"].tolist()
    )


def test_unreadable_files_in_out_exit_2_naming_them(study, tmp_path, capsys, monkeypatch):
    """A cohort.json in --out that is not JSON: one line naming the file and the fix (it
    was a JSONDecodeError traceback, exit 1); a subject's result that is not JSON: named on
    the console and refitted."""
    out = tmp_path / "settings"
    out.mkdir()
    (out / "cohort.json").write_text("{not json", encoding="utf-8")
    assert main(["cohort", str(study), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(
        f"gaitcal cohort: error: '{out / 'cohort.json'}': not readable as a cohort run's"
        " settings (Expecting property name"
    )
    assert (
        err.endswith("; choose another --out or pass --force to refit\n") and err.count("\n") == 1
    )
    # every subject has a result file, all empty: each is named and refitted (issue 20:
    # a corrupt result is refitted, not trusted and not fatal); the fit is stubbed here
    import calib.cohort as cohort

    calls = []

    def task(manifest, subject, spec_json):
        calls.append(subject)
        return {"schema": cohort.SCHEMA, "subject": subject, "status": "stub: not fitted"}

    monkeypatch.setattr(cohort, "subject_task", task)
    out = tmp_path / "record"
    (out / "subjects").mkdir(parents=True)
    for s in ("C001", "C002", "C003"):
        (out / "subjects" / f"{s}.json").write_text("", encoding="utf-8")
    assert main(["cohort", str(study), "--out", str(out), "--quiet"]) == 2  # none calibrated
    err = capsys.readouterr().err
    for s in ("C001", "C002", "C003"):
        assert f"subject {s}: '{out / 'subjects' / f'{s}.json'}' is not a readable result" in err
    assert calls == ["C001", "C002", "C003"]
    assert "Traceback" not in err


def test_a_scheduler_address_that_does_not_parse_exits_2(study, tmp_path, capsys):
    out = tmp_path / "o"
    assert (
        main(["cohort", str(study), "--scheduler", "nonsense", "--out", str(out), "--quiet"]) == 2
    )
    err = capsys.readouterr().err
    assert err == (
        "gaitcal cohort: error: --scheduler nonsense: no Dask scheduler answers there (missing"
        " port number in address 'nonsense'); check the address, or start one with dask"
        " scheduler\n"
    )


@pytest.mark.slow
def test_cohort_figure(in_process, tmp_path):
    """summary.png (gaitcal cohort): one row per calibrated subject, the failed one named."""
    from calib.cohort_results import plot_cohort
    from pipeline.plots import save

    summary = pd.read_csv(in_process / "summary.csv")
    fig = plot_cohort(summary)
    ok = list(dict.fromkeys(summary.loc[summary["status"] == "ok", "subject"]))
    failed = sorted(set(summary["subject"]) - set(ok))
    assert BAD in failed and "C001" in ok
    assert [t.get_text() for t in fig.axes[0].get_yticklabels()] == ok
    assert f"not calibrated: {', '.join(failed)}" in fig._suptitle.get_text()
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert {"left before", "left after", "right before", "right after"} <= set(labels)
    save(fig, tmp_path / "summary.png")
    assert (tmp_path / "summary.png").stat().st_size > 0
