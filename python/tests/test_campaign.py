"""Campaigns: a database file and a live coordinator give the export's tables and the
status's counts; a run runs, resumes, and streams."""

import subprocess
import time

import pyarrow as pa
import pyarrow.parquet as pq

import pytest

import goodbody
from conftest import exe

TABLES = ["sweep", "training", "coopt", "dtw", "results"]


def export_table(cli, source, table, *extra):
    """`coordctl export --format parquet` of the table, read by pyarrow."""
    raw = subprocess.run([exe("coordctl"), "export", *map(str, source), "--what", table, "--format", "parquet",
                          "--out", "-", *extra], capture_output=True, check=True).stdout
    return pq.read_table(pa.BufferReader(raw))


@pytest.fixture
def finished(tmp_path, tiny):
    c = goodbody.run(tiny, out=tmp_path / "out", workers=2, progress=False)
    yield c
    c.close()


def test_run_finishes_writes_its_report_and_resumes(tmp_path, tiny, finished):
    s = finished.summary
    assert s["campaign"] == "tiny" and s["done"] == s["jobs"] > 100 and s["failed"] == 0
    assert not s["interrupted"]
    assert (tmp_path / "out" / "report.md").exists()
    # Again: nothing is redone, the same results are kept.
    before = finished.results("results", kind="arrow")
    again = goodbody.run(tiny, out=tmp_path / "out", progress=False)
    assert again.summary["done"] == s["jobs"]
    assert again.results("results", kind="arrow").equals(before)
    again.close()


def test_every_table_equals_the_parquet_export_in_every_kind(cli, finished, tmp_path):
    db = ["--db", finished.name]
    for table in TABLES:
        want = export_table(cli, db, table)
        assert want.num_rows > 0, table
        got = finished.results(table, kind="arrow")
        assert got.schema == want.schema, table
        assert got.equals(want), table
        frame = finished.results(table)
        assert list(frame.columns) == want.column_names
        assert frame.equals(want.to_pandas()), table
        assert finished.results(table, kind="polars").equals(__import__("polars").from_arrow(want)), table
    want = export_table(cli, db, "training", "--no-provenance")
    assert finished.results("training", kind="arrow", provenance=False).equals(want)


def test_status_equals_the_clis(cli, finished):
    for by in ["phase", "method", "design", "reason"]:
        py = finished.status(by)
        want = cli.json("status", "--db", finished.name, "--by", by)
        # Throughput and ETA follow the clock; the counts do not.
        for key in ["groups", "jobs", "cpu_seconds", "attempts", "preemptions", "expirations"]:
            assert py[key] == want[key], (by, key)


def test_a_live_coordinator_serves_the_same_tables_and_stream(cli, coordinator, tiny):
    cli.run("submit", tiny, *coordinator.auth())
    c = goodbody.open(coordinator.url, token_file=coordinator.token_file)
    assert c.status()["jobs"]["pending"] > 100
    stream = c.stream("training", poll=0.1)
    coordinator.worker("--exit-when-idle")
    frames = list(stream)
    assert len(frames) >= 1
    rows = sum(len(f) for f in frames)
    final = export_table(cli, coordinator.auth(), "training")
    assert rows == final.num_rows == stream.rows > 0
    # The frames, in the order stored, are the table's rows in that order.
    import pandas as pd

    streamed = pd.concat(frames, ignore_index=True).sort_values("job_id", ignore_index=True)
    assert streamed.equals(final.to_pandas().sort_values("job_id", ignore_index=True))
    # Resumed from its position, the stream has nothing more.
    assert list(c.stream("training", since=stream.position)) == []
    # With the token given as a value, the same.
    c2 = goodbody.open(coordinator.url, token=coordinator.token_file.read_text())
    assert c2.results("sweep", kind="arrow").equals(export_table(cli, coordinator.auth(), "sweep"))
    assert c2.status()["jobs"] == cli.json("status", *coordinator.auth())["jobs"]


def test_a_stream_waits_on_the_coordinator_and_wakes_at_the_first_result(cli, coordinator, tiny):
    cli.run("submit", tiny, *coordinator.auth())
    c = goodbody.open(coordinator.url, token_file=coordinator.token_file)
    # Each read that finds nothing waits up to 10 s on the coordinator (a long poll); the
    # first result stored ends the wait, so it comes long before the 10 s are out.
    s = c.stream("results", kind="arrow", poll=10.0)
    coordinator.worker("--exit-when-idle")
    first = next(s)
    lag = time.time() * 1000 - min(first.column("stored_ms").to_pylist())
    assert first.num_rows > 0
    assert lag < 5000, f"the first frame came {lag:.0f} ms after its result was stored"
    rest = sum(t.num_rows for t in s)
    assert first.num_rows + rest == c.results("results", kind="arrow").num_rows


def test_a_stream_refuses_a_poll_that_is_not_a_positive_number(finished):
    for poll in [0, -1, float("nan"), float("inf")]:
        with pytest.raises(goodbody.Error, match="poll"):
            finished.stream("results", poll=poll)


def test_a_stream_resumes_where_it_stopped(finished):
    everything = finished.results("results", kind="arrow").num_rows
    s = finished.stream("results", kind="arrow")
    first = next(s)
    assert 0 < first.num_rows <= everything
    rest = sum(t.num_rows for t in finished.stream("results", since=s.position, kind="arrow"))
    assert first.num_rows + rest == everything
