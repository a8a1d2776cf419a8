"""Benchmarks of goodbody's campaign reads from Python (BENCHMARKS.md, "From Python").

    python results.py load SOURCE [--table training] [--repeat 5] [--token-file F]
        Times Campaign.results(TABLE) from a database file or a coordinator's URL in
        every kind (arrow, pandas, polars), interleaved, and prints the medians.

    python results.py stream CAMPAIGN.toml --bin-dir DIR [--workers 2] [--poll 1.0]
        Starts DIR's coordinator on a fresh database with a token, submits the campaign
        with DIR's coordctl, starts its workers, and follows the results with
        Campaign.stream until the campaign is done: per result, the lag from its storing
        time (the `stored_ms` column) to its arrival in Python as a frame.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import goodbody


def load(args) -> None:
    kw = {"token_file": args.token_file} if args.token_file else {}
    c = goodbody.open(args.source, **kw)
    times = {k: [] for k in goodbody.KINDS}
    rows = None
    for _ in range(args.repeat):
        for kind in goodbody.KINDS:
            t = time.perf_counter()
            frame = c.results(args.table, kind=kind)
            times[kind].append(time.perf_counter() - t)
            rows = len(frame) if kind != "arrow" else frame.num_rows
    for kind, ts in times.items():
        print(f"{args.table} from {args.source}: {rows} rows as {kind}: median {statistics.median(ts):.3f} s "
              f"(min {min(ts):.3f}, max {max(ts):.3f}, {len(ts)} runs)")


def stream(args) -> None:
    bin_dir = Path(args.bin_dir)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        token = d / "token"
        token.write_text("a-benchmark-token-of-some-length")
        os.chmod(token, 0o600)
        env = dict(os.environ, GOODBODY_LOG="warn")
        coord = subprocess.Popen([bin_dir / "coordinator", "--db", d / "c.db", "--listen", "127.0.0.1:0",
                                  "--token-file", token], stdout=subprocess.PIPE, text=True, env=env)
        try:
            url = "http://" + coord.stdout.readline().strip().removeprefix("listening on ")
            auth = ["--coordinator", url, "--token-file", str(token)]
            subprocess.run([bin_dir / "coordctl", "submit", args.campaign, *auth], check=True, capture_output=True)
            c = goodbody.open(url, token_file=token)
            s = c.stream("results", kind="arrow", poll=args.poll)
            t0 = time.time()
            workers = [subprocess.Popen([bin_dir / "worker", *auth, "--threads", "1", "--exit-when-idle"],
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
                       for _ in range(args.workers)]
            lags, frames = [], 0
            for frame in s:
                now = time.time() * 1000
                frames += 1
                lags += [now - ms for ms in frame.column("stored_ms").to_pylist()]
            took = time.time() - t0
            for w in workers:
                w.wait()
        finally:
            coord.kill()
            coord.wait()
    lags.sort()
    q = lambda p: lags[min(len(lags) - 1, round(p * (len(lags) - 1)))]
    print(f"{args.campaign}: {len(lags)} results in {frames} frames over {took:.1f} s, {args.workers} workers, "
          f"poll {args.poll} s: lag from storing to the frame p50 {q(0.5):.0f} ms, p99 {q(0.99):.0f} ms, "
          f"max {lags[-1]:.0f} ms")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="what", required=True)
    l = sub.add_parser("load")
    l.add_argument("source")
    l.add_argument("--table", default="training")
    l.add_argument("--repeat", type=int, default=5)
    l.add_argument("--token-file")
    s = sub.add_parser("stream")
    s.add_argument("campaign")
    s.add_argument("--bin-dir", required=True)
    s.add_argument("--workers", type=int, default=2)
    s.add_argument("--poll", type=float, default=1.0)
    args = p.parse_args()
    {"load": load, "stream": stream}[args.what](args)


if __name__ == "__main__":
    sys.exit(main())
