"""Bad input raises goodbody.Error with the message the command line prints."""

import os
import stat

import pytest

import goodbody


def raised(f, *args, **kw) -> str:
    with pytest.raises(goodbody.Error) as e:
        f(*args, **kw)
    return str(e.value)


def test_a_wrong_method_name(cli):
    msg = raised(goodbody.train, (0.5, 0.5), (0.5, -0.5), "hill_climbing", 1)
    assert "invalid value 'hill_climbing' for '--method <METHOD>'" in msg
    assert msg == cli.error("train", "--l1", "0.5,0.5", "--l2", "0.5,-0.5", "--method", "hill_climbing", "--seed", "1")


def test_a_multi_objective_method_is_refused_as_the_cli_refuses_it(cli):
    msg = raised(goodbody.train, (0.5, 0.5), (0.5, -0.5), "borg_moea", 1)
    assert msg == cli.error("train", "--l1", "0.5,0.5", "--l2", "0.5,-0.5", "--method", "borg_moea", "--seed", "1")


def test_nan_coordinates_and_weights(cli):
    nan = float("nan")
    msg = raised(goodbody.design, (nan, 0.5), (0.5, -0.5))
    assert "is not a finite number" in msg
    assert msg == cli.error("design", "--l1", "nan,0.5", "--l2", "0.5,-0.5")
    msg = raised(goodbody.simulate, (0.5, 0.5), (0.5, -0.5), 0.1, nan)
    assert msg == cli.error("simulate", "--l1", "0.5,0.5", "--l2", "0.5,-0.5", "--w1", "0.1", "--w2", "nan")


def test_a_body_off_its_square(cli):
    msg = raised(goodbody.design, (0.7, 0.5), (0.5, -0.5))
    assert msg.startswith("invalid design (--l1/--l2)")
    assert msg == cli.error("design", "--l1", "0.7,0.5", "--l2", "0.5,-0.5")


def test_a_missing_database_and_campaign_file(cli, tmp_path):
    db = tmp_path / "nowhere.db"
    msg = raised(goodbody.open, db)
    assert msg == cli.error("status", "--db", db)
    assert not db.exists(), "a read-only open created the file"
    msg = raised(goodbody.run, tmp_path / "nowhere.toml", progress=False)
    assert msg == cli.error("run", tmp_path / "nowhere.toml")


def test_a_bad_campaign_file_names_its_key_line_and_column(cli, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[sweep]\nsensor_points = 3\nweight_points = 1\n')
    msg = raised(goodbody.run, bad, out=tmp_path / "out", progress=False)
    assert "sweep.weight_points" in msg and "line 4, column 17" in msg
    assert msg == cli.error("run", bad, "--out", tmp_path / "out")


def test_unknown_tables_kinds_and_groups(tmp_path, tiny):
    c = goodbody.run(tiny, out=tmp_path / "out", progress=False)
    assert "'trainings' is not one of" in raised(c.results, "trainings")
    assert "kind 'numpy' is not one of: pandas, polars, arrow" == raised(c.results, "training", kind="numpy")
    assert "'colour' is not one of" in raised(c.status, "colour")


def test_a_wrong_token_is_refused_as_the_cli_refuses_it(cli, coordinator):
    msg = raised(lambda: goodbody.open(coordinator.url, token="not-the-token").status())
    assert "Unauthenticated" in msg
    env = dict(os.environ, GOODBODY_TOKEN="not-the-token")
    assert msg == cli.error("status", "--coordinator", coordinator.url, env=env)
    # A token file readable by others is refused before anything is sent, as coordctl refuses it.
    loose = coordinator.dir / "loose-token"
    loose.write_text("x")
    os.chmod(loose, 0o644)
    msg = raised(goodbody.open, coordinator.url, token_file=loose)
    assert msg == cli.error("status", "--coordinator", coordinator.url, "--token-file", loose)
