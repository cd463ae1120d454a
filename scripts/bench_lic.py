#!/usr/bin/env python3
"""flowmc's LIC against rlic, side by side in one run.

rlic (a Rust NumPy extension, one thread) is the fastest LIC a user can
pip-install. Both convolve white noise along the paper's strip-scene field
(u = y, v = x^2 - a^2, a = 0.3, on [-1, 1]^2) with a box kernel of 2L + 1
taps, one iteration, at 512^2 (L = 20) and 1024^2 (L = 30). Reported: the
best of --repeat runs of rlic.convolve, of flowmc's LIC pass (GPU time from
its stats) and of the whole `flowmc render` process.

    pip install rlic==0.5.6 numpy
    cargo build --release
    python3 scripts/bench_lic.py [--flowmc target/release/flowmc] [--repeat 3] [--json]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def rlic_time(n, L, repeat):
    import rlic

    xs = np.linspace(-1 + 1 / n, 1 - 1 / n, n)
    x, y = np.meshgrid(xs, xs[::-1])
    u = y.astype(np.float64)
    v = (x * x - 0.09).astype(np.float64)
    rng = np.random.default_rng(1)
    texture = rng.random((n, n))
    kernel = np.ones(2 * L + 1)
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        rlic.convolve(texture, u, v, kernel=kernel)
        best = min(best, time.perf_counter() - t)
    return best


def flowmc_time(exe, n, L, repeat):
    with tempfile.TemporaryDirectory() as d:
        scene = os.path.join(d, "lic.toml")
        with open(scene, "w") as f:
            f.write(
                '[field]\nanalytic = "center_saddle"\na = 0.3\n'
                f'[render]\nmethod = "lic"\nsize = [{n}, {n}]\n'
                f'[lic]\nlength = {L}\nkernel = "box"\n'
            )
        best_gpu, best_total = float("inf"), float("inf")
        for _ in range(repeat):
            stats = os.path.join(d, "s.json")
            t = time.perf_counter()
            subprocess.run([exe, "render", scene, "-q", "-o", os.path.join(d, "o.png"), "--stats", stats], check=True,
                           stdout=subprocess.DEVNULL)
            best_total = min(best_total, time.perf_counter() - t)
            with open(stats) as f:
                s = json.load(f)
            best_gpu = min(best_gpu, s["gpu_s"])
        return best_gpu, best_total, s["device"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flowmc", default="target/release/flowmc")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    rows = []
    for n, L in [(512, 20), (1024, 30)]:
        r = rlic_time(n, L, a.repeat)
        gpu, total, device = flowmc_time(a.flowmc, n, L, a.repeat)
        rows.append({"size": n, "L": L, "rlic_s": r, "flowmc_lic_pass_s": gpu, "flowmc_process_s": total,
                     "pass_speedup": r / gpu, "process_speedup": r / total, "device": device})
    if a.json:
        json.dump(rows, sys.stdout, indent=2)
        print()
        return
    print("size  L   rlic s  flowmc pass s  flowmc process s  pass / rlic  process / rlic")
    for r in rows:
        print(f"{r['size']:<5} {r['L']:<3} {r['rlic_s']:7.3f} {r['flowmc_lic_pass_s']:14.3f} {r['flowmc_process_s']:17.3f}"
              f" {r['pass_speedup']:11.2f}x {r['process_speedup']:13.2f}x")
    print(f"device: {rows[0]['device']}; best of {a.repeat} runs each (speedups > 1: flowmc faster)")


if __name__ == "__main__":
    main()
