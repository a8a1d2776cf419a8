"""Ctrl-C (a real SIGINT) stops a long call at once with KeyboardInterrupt, and stops a
campaign run as it stops `coordctl run`: running it again resumes and gives the results
an undisturbed run gives."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import goodbody

ROOT = Path(__file__).resolve().parents[2]


def python(script: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_ctrl_c_stops_a_call_that_would_take_hours():
    # Ten million random-search evaluations on the prose preset's 100,000-step
    # trajectories, never stopping at success: hours of work (the prose protocol's own
    # 10,000 took 1.5 s on an AVX-512 Zen 5, too little to interrupt for sure).
    p = python(
        "import goodbody\n"
        "try:\n"
        "    goodbody.train((0.5, 0.5), (0.5, -0.5), 'random_search', 1, protocol='prose',\n"
        "                   no_stop_at_success=True, max_evals=10_000_000)\n"
        "    print('finished')\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted')\n"
    )
    time.sleep(2.0)
    assert p.poll() is None, p.communicate()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert out.strip() == "interrupted", err


def test_ctrl_c_stops_a_run_which_then_resumes_to_the_undisturbed_results(tmp_path):
    quick = ROOT / "campaigns" / "quick.toml"
    out = tmp_path / "interrupted"
    p = python(
        "import goodbody\n"
        "try:\n"
        f"    goodbody.run({str(quick)!r}, out={str(out)!r}, workers=2, progress=False)\n"
        "    print('finished')\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted')\n"
    )
    db = out / "campaign.db"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if db.exists():
            try:
                with goodbody.open(db) as c:
                    if c.status()["jobs"]["done"] >= 20:
                        break
            except goodbody.Error:
                pass
        time.sleep(0.1)
    p.send_signal(signal.SIGINT)
    stdout, err = p.communicate(timeout=120)
    assert stdout.strip() == "interrupted", err
    with goodbody.open(db) as c:
        jobs = c.status()["jobs"]
        assert jobs["leased"] == 0, "an interrupted run hands its jobs back"
        assert 0 < jobs["done"] < sum(jobs[k] for k in ("pending", "done", "failed"))
    resumed = goodbody.run(quick, out=out, workers=2, progress=False)
    assert not resumed.summary["interrupted"] and resumed.summary["failed"] == 0
    calm = goodbody.run(quick, out=tmp_path / "undisturbed", workers=1, progress=False)
    # Without the provenance columns (workers, hosts, timings), the same rows in the
    # same (job) order, bit for bit.
    for table in ["sweep", "training", "coopt", "dtw"]:
        a = resumed.results(table, kind="arrow", provenance=False)
        b = calm.results(table, kind="arrow", provenance=False)
        assert a.num_rows == b.num_rows > 0, table
        assert a.equals(b), table
    resumed.close()
    calm.close()
