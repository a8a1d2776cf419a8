"""The science through Python equals the command line's, bit for bit."""

import csv
import math
import os

import numpy as np
import pytest

import goodbody

BASELINE = ((0.5, 0.5), (0.5, -0.5))


def test_the_baseline_design_gives_the_papers_counts():
    d = goodbody.design(*BASELINE)
    assert d["g"] == [12811, 146, 336, 1322, 26]
    assert d["steps"] == 10000
    assert d["isa"] in ("avx512", "avx2", "baseline")
    assert 0 < d["m_l"] < 1 and 0 < d["m_ci"] < 1


def test_design_equals_the_cli_on_every_engine_and_thread_count(cli):
    for engine, threads in [("fast", 1), ("fast", 2), ("reference", None)]:
        py = goodbody.design((0.25, 0.5), (-0.5, 0.0), engine=engine, weights=11, threads=threads)
        assert py == cli.json("design", "--l1", "0.25,0.5", "--l2", "-0.5,0", "--engine", engine, "--weights", "11")


def test_a_design_off_the_grid_and_a_preset_are_the_clis(cli):
    py = goodbody.design((0.1, 0.2), (0.3, -0.4), preset="prose", weights=5)
    assert py == cli.json("design", "--l1", "0.1,0.2", "--l2", "0.3,-0.4", "--preset", "prose", "--weights", "5")
    assert py["design"] is None


def test_simulate_gives_every_state_the_cli_traces(cli, tmp_path):
    trace = tmp_path / "trace.csv"
    report = cli.json("simulate", "--l1", "0.5,0.5", "--l2", "0.5,-0.5", "--w1", "0.3", "--w2", "-0.7", "--trace", trace)
    envs = goodbody.simulate((0.5, 0.5), (0.5, -0.5), 0.3, -0.7)
    assert len(envs) == 4
    rows = list(csv.DictReader(trace.open()))
    for k, env in enumerate(envs):
        mine = [r for r in rows if int(r["env"]) == k]
        assert len(env["x"]) == len(mine) > 0
        for key, column in [("t", "t"), ("x", "x"), ("y", "y"), ("heading", "a"), ("s1", "s1"), ("s2", "s2")]:
            assert env[key].dtype == np.float64
            # The CSV prints each float by its shortest exact form: parsing it back is
            # the same bits.
            assert np.array_equal(env[key], np.array([float(r[column]) for r in mine])), (k, key)
        assert env["score"] == report["scores"][k]
        assert env["success"] == report["success"][k]
        assert env["steps_executed"] == report["steps_executed"][k]
        # The score is the closest the body came to the light (at the origin).
        assert math.isclose(env["score"], float(np.min(np.hypot(env["x"], env["y"]))), rel_tol=1e-12)


def test_training_runs_equal_the_clis_json(cli):
    for method, seed in [("de_rand_2_bin", 1), ("separable_nes", 3), ("generating_set_search", 2), ("random_search", 4)]:
        py = goodbody.train((0.5, 0.0), (0.0, -0.5), method, seed, max_evals=200)
        assert py == cli.json("train", "--l1", "0.5,0", "--l2", "0,-0.5", "--method", method, "--seed", str(seed), "--max-evals", "200")
        assert py["method"] == method and py["evaluations"] <= 200 + 64


def test_the_prose_protocol_and_flags_pass_through(cli):
    py = goodbody.train((0.5, 0.5), (0.5, -0.5), "random_search", 1, protocol="prose", max_steps=30, no_stop_at_success=True, batch=1)
    assert py == cli.json("train", "--l1", "0.5,0.5", "--l2", "0.5,-0.5", "--method", "random_search", "--seed", "1",
                          "--protocol", "prose", "--max-steps", "30", "--no-stop-at-success", "--batch", "1")


def test_a_coopt_run_equals_the_clis_json(cli):
    py = goodbody.coopt("coopt", 2, max_evals=60, dtw_stride=50)
    assert py == cli.json("coopt", "--variant", "coopt", "--seed", "2", "--max-evals", "60", "--dtw-stride", "50")
    assert py["evaluations"] >= 60 and py["dtw"]


def test_numpy_floats_are_passed_exactly(cli):
    x = np.float64(0.1) + np.float64(0.2)  # 0.30000000000000004
    py = goodbody.design((0.5, x), (0.5, -0.5), weights=3)
    assert py["l1"] == [0.5, float(x)]
    assert py == cli.json("design", "--l1", f"0.5,{float(x)!r}", "--l2", "0.5,-0.5", "--weights", "3")


def test_the_package_under_test_is_the_installed_one():
    # tests/cli/python.rs runs this suite against the wheel `pip install ./python` built;
    # an editable install (maturin develop) says so in its path.
    import pathlib

    native = pathlib.Path(goodbody._native.__file__)
    assert native.name.startswith("_native") and native.exists()
    if os.environ.get("GOODBODY_EXPECT_WHEEL") == "1":
        assert "site-packages" in native.parts, native
