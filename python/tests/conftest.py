"""Fixtures of goodbody's Python tests: the workspace's own coordctl, coordinator and
worker binaries (``GOODBODY_BIN_DIR``, which tests/cli/python.rs sets to the test build's
folder; else the newest of target/release and target/debug), run as real processes, so
that every check compares the package with the command line it stands for."""

import json
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _bin_dir() -> Path:
    given = os.environ.get("GOODBODY_BIN_DIR")
    if given:
        return Path(given)
    found = [ROOT / "target" / p for p in ("release", "debug") if (ROOT / "target" / p / "coordctl").exists()]
    if not found:
        pytest.exit("no coordctl binary: build the workspace (cargo build --workspace) or set GOODBODY_BIN_DIR", 2)
    return max(found, key=lambda d: (d / "coordctl").stat().st_mtime)


BIN = _bin_dir()


def exe(name: str) -> str:
    return str(BIN / name)


class Cli:
    """The coordctl binary."""

    def run(self, *args, check=True, env=None):
        p = subprocess.run([exe("coordctl"), *map(str, args)], capture_output=True, text=True, env=env)
        if check and p.returncode != 0:
            raise AssertionError(f"coordctl {' '.join(map(str, args))} failed: {p.stderr}")
        return p

    def json(self, *args):
        return json.loads(self.run("--json", *args).stdout)

    def error(self, *args, env=None) -> str:
        """The message a refused command prints, as goodbody raises it: after
        "coordctl: error: ", or clap's without its "error: " and help hint."""
        p = self.run(*args, check=False, env=env)
        assert p.returncode != 0, f"coordctl {args} was not refused"
        text = p.stderr.strip()
        if text.startswith("coordctl: error: "):
            return text[len("coordctl: error: "):]
        return text.split("\n\nFor more information")[0].strip().removeprefix("error: ")


@pytest.fixture(scope="session")
def cli() -> Cli:
    return Cli()


TINY = """\
# A campaign of a few seconds: every phase, on a 3-point sensor grid and a 5-point
# weight grid, short training and co-optimization budgets.
name = "tiny"
seed = 7

[sim]
preset = "reference"

[sweep]
sensor_points = 3
weight_points = 5

[training]
protocol = "reference"
methods = ["random_search", "de_rand_2_bin"]
seeds = 1
max_evals = 20
sensor_points = 3

[coopt]
variants = ["baseline"]
seeds = 2
max_evals = 40
dtw_stride = 50
"""


@pytest.fixture
def tiny(tmp_path) -> Path:
    f = tmp_path / "tiny.toml"
    f.write_text(TINY)
    return f


class Coordinator:
    """A real coordinator process on a free loopback port, with a token."""

    def __init__(self, dir: Path, extra=()):
        self.dir = dir
        self.db = dir / "coordinator.db"
        self.token_file = dir / "token"
        self.token_file.write_text("s3cret-token-for-the-python-tests")
        os.chmod(self.token_file, 0o600)
        self.proc = subprocess.Popen(
            [exe("coordinator"), "--db", str(self.db), "--listen", "127.0.0.1:0",
             "--token-file", str(self.token_file), "--lease-ttl", "2s", "--restart-grace", "1s", *extra],
            stdout=subprocess.PIPE, text=True, env=dict(os.environ, GOODBODY_LOG="warn"),
        )
        line = self.proc.stdout.readline()
        assert line.startswith("listening on "), line
        self.url = "http://" + line.strip()[len("listening on "):]
        self.workers = []

    def auth(self):
        return ["--coordinator", self.url, "--token-file", str(self.token_file)]

    def worker(self, *extra):
        w = subprocess.Popen(
            [exe("worker"), *self.auth(), "--threads", "1", "--checkpoint-every", "1s", *extra],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=dict(os.environ, GOODBODY_LOG="warn"),
        )
        self.workers.append(w)
        return w

    def stop(self):
        for p in [*self.workers, self.proc]:
            if p.poll() is None:
                p.kill()
            p.wait()


@pytest.fixture
def coordinator(tmp_path):
    c = Coordinator(tmp_path)
    yield c
    c.stop()
