"""The design sweep as a careful numba user would write it: goodbody's yardstick (issue 33).

    python numba_sweep.py --coordctl target/release/coordctl [--pairs 5] [--threads 2]
                          [--isa avx512] [--l1 0.5,0.5 --l2 0.5,-0.5]

Sweeps every policy of one design (121 x 121 weights, four environments, 10,000 Euler
steps of dt 0.05, a trajectory stopped at its first state within 0.075 of the light or
at a NaN) with `@njit(parallel=True)` over the policies, and times it against
`coordctl design` on the same design, in turn (numba, coordctl, numba, ...), so that the
ratio of each pair is taken while the machine runs at one speed. The JIT's compile time
is excluded: a first call on a one-step, one-weight grid compiles the same
specialisation. Prints each pair's wall seconds, the ratio, the median ratio, and both
sides' g counts (numba takes the platform's libm sine and cosine, goodbody its own, so
a few chaotic policies may differ; section 1 of model.md).

The model is written from model.md section 1 directly; nothing here is goodbody's code.
Needs numba (`pip install numba`); it is not part of goodbody's install.
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import time

import numpy as np

DT = 0.05
STEPS = 10_000
RADIUS = 0.075


def parse_pair(text: str) -> tuple[float, float]:
    x, y = text.split(",")
    return float(x), float(y)


def build(threads: int):
    os.environ.setdefault("NUMBA_NUM_THREADS", str(threads))
    import numba
    from numba import njit, prange

    @njit(cache=False)
    def trajectory(l1x, l1y, l2x, l2y, w1, w2, x, y, a, dt, steps, radius):
        best = math.sqrt(x * x + y * y)
        if best < radius:
            return True
        for _ in range(steps):
            c = math.cos(a)
            s = math.sin(a)
            p1x = x + c * l1x - s * l1y
            p1y = y + s * l1x + c * l1y
            p2x = x + c * l2x - s * l2y
            p2y = y + s * l2x + c * l2y
            s1 = 1.0 / (p1x * p1x + p1y * p1y)
            s2 = 1.0 / (p2x * p2x + p2y * p2y)
            m1 = w1 * s2
            m2 = w2 * s1
            v = (m1 + m2) * 0.5
            x = x + v * c * dt
            y = y + v * s * dt
            a = a + (m2 - m1) * dt
            d = math.sqrt(x * x + y * y)
            if d < best:
                best = d
            if best < radius:
                return True
            if d != d:
                return False
        return False

    @njit(parallel=True, cache=False)
    def sweep(l1x, l1y, l2x, l2y, weights, starts, dt, steps, radius):
        n = weights.shape[0]
        overlap = np.zeros(n * n, dtype=np.int64)
        for p in prange(n * n):
            w1 = weights[p // n]
            w2 = weights[p % n]
            solved = 0
            for k in range(starts.shape[0]):
                if trajectory(l1x, l1y, l2x, l2y, w1, w2, starts[k, 0], starts[k, 1], 0.0, dt, steps, radius):
                    solved += 1
            overlap[p] = solved
        return overlap

    numba.set_num_threads(threads)
    # Policies differ a hundredfold in cost: hand them out in small chunks.
    numba.set_parallel_chunksize(16)
    return sweep


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--coordctl", required=True, help="goodbody's coordctl binary")
    ap.add_argument("--pairs", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--isa", help="passed to coordctl design --isa (default: its own choice)")
    ap.add_argument("--l1", type=parse_pair, default=(0.5, 0.5))
    ap.add_argument("--l2", type=parse_pair, default=(0.5, -0.5))
    args = ap.parse_args()
    if args.pairs < 1 or args.threads < 1:
        ap.error("--pairs and --threads must be positive")

    sweep = build(args.threads)
    (l1x, l1y), (l2x, l2y) = args.l1, args.l2
    n = 121
    weights = np.array([(2 * i - (n - 1)) / (n - 1) for i in range(n)])
    half = 4.0 / math.sqrt(2.0)
    starts = np.array([[half, half], [half, -half], [-half, -half], [-half, half]])
    sweep(l1x, l1y, l2x, l2y, weights[:1], starts, DT, 1, RADIUS)  # compiles

    cmd = [args.coordctl, "design", f"--l1={l1x},{l1y}", f"--l2={l2x},{l2y}", "--json"]
    if args.isa:
        cmd += ["--isa", args.isa]
    env = dict(os.environ, RAYON_NUM_THREADS=str(args.threads))
    ratios = []
    for i in range(args.pairs):
        t = time.perf_counter()
        overlap = sweep(l1x, l1y, l2x, l2y, weights, starts, DT, STEPS, RADIUS)
        numba_s = time.perf_counter() - t
        t = time.perf_counter()
        out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env).stdout
        ours_s = time.perf_counter() - t
        ours = json.loads(out)
        g = [int((overlap == k).sum()) for k in range(5)]
        ratios.append(numba_s / ours_s)
        print(
            f"pair={i + 1} numba_s={numba_s:.3f} coordctl_s={ours_s:.3f} ratio={numba_s / ours_s:.2f} "
            f"numba_g={g} goodbody_g={ours['g']} isa={ours.get('isa', '-')}"
        )
    print(f"median ratio (numba wall / coordctl design wall) = {statistics.median(ratios):.2f} over {len(ratios)} pairs")


if __name__ == "__main__":
    main()
