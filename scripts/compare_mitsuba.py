#!/usr/bin/env python3
"""Render a flowmc strip scene with flowmc (--method pt) and with Mitsuba 3 on
the same geometry (flowmc export-mitsuba), and compare them against a
high-spp Mitsuba reference:

  mean brightness difference, each renderer's RMSE at equal spp, both wall
  times, and the time flowmc needs to reach Mitsuba's RMSE at that spp
  (measured: flowmc runs again at the spp its error at equal spp suggests,
  and at more until its RMSE against the same reference is at most
  Mitsuba's).

Needs the pip packages `mitsuba` (3.9.1) and `numpy`; it installs nothing.
ci/setup --test makes a virtual environment with both:
  /opt/flowmc-mitsuba/bin/python scripts/compare_mitsuba.py scenes/strips.toml
Mitsuba's llvm_ad_rgb variant needs an LLVM newer than Debian 12's 15
(Dr.Jit 1.5 aborts with LLVM 15: "LLVM ERROR: Cannot select ... fminimum");
Debian's libllvm19 works, and ci/setup --test installs it. Without it the script
says so and falls back to scalar_rgb.

Times: Mitsuba's is its scene load + render + develop inside this process
(the JIT compile of llvm_ad_rgb included); flowmc's is its whole process
(field, placement, build, render, write). Exit status: 0 done, 2 bad
arguments or a missing package, 1 a renderer failed.
"""

import argparse
import glob
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time

NEEDS = "pip install mitsuba==3.9.1 numpy"


def fail(msg, code=1):
    print(f"compare_mitsuba: error: {msg}", file=sys.stderr)
    sys.exit(code)


def newest_llvm():
    """The newest libLLVM >= 16 on the system (Dr.Jit needs >= 16 to render)."""
    best = None
    for path in glob.glob("/usr/lib/*/libLLVM*.so*") + glob.glob("/usr/lib/llvm-*/lib/libLLVM*.so*"):
        m = re.search(r"libLLVM[-.](?:so\.)?(\d+)", os.path.basename(path))
        if m and int(m.group(1)) >= 16 and (best is None or int(m.group(1)) > best[0]):
            best = (int(m.group(1)), path)
    return best[1] if best else None


def llvm_works(scene_xml):
    """Renders one sample per pixel of the scene with llvm_ad_rgb in a child
    process (an LLVM abort takes the process down)."""
    code = (
        "import mitsuba as mi; mi.set_variant('llvm_ad_rgb');"
        f"s = mi.load_file({scene_xml!r}, spp=1); import numpy as np; np.array(mi.render(s, spp=1))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    return r.returncode == 0, (r.stderr.strip().splitlines() or [""])[-1]


def run(cmd):
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    dt = time.perf_counter() - t
    if r.returncode != 0:
        fail(f"{' '.join(cmd)} exited {r.returncode}: {r.stderr.strip()}")
    return dt, r.stdout


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", help="a flowmc scene (.toml)")
    ap.add_argument("--size", default="512x512", help="WxH (default 512x512)")
    ap.add_argument("--spp", type=int, default=256, help="samples per pixel of both renders (default 256)")
    ap.add_argument("--ref-spp", type=int, default=4096, help="the Mitsuba reference's spp (default 4096)")
    ap.add_argument("--seed", type=int, default=1, help="the scene seed (line heights; flowmc's samples)")
    ap.add_argument("--flowmc", default=os.environ.get("FLOWMC", "target/release/flowmc"), help="the flowmc binary")
    ap.add_argument("--variant", choices=["auto", "llvm_ad_rgb", "scalar_rgb"], default="auto")
    ap.add_argument("--workdir", help="where the renders go (default: a temporary directory)")
    ap.add_argument("--no-equal-error", action="store_true", help="skip the run at Mitsuba's RMSE")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--reference", help="an EXR: the reference is read from it where it exists (made with the same "
                    "scene, size and --ref-spp), else rendered and written there")
    ap.add_argument("--check-scene", help="also render this (deliberately changed) scene with flowmc and report "
                    "its mean and RMSE against the same reference under 'check' (tests show the comparison fails)")
    a = ap.parse_args()
    if not re.fullmatch(r"\d+x\d+", a.size):
        fail(f"--size {a.size}: expected WxH", 2)
    if a.spp < 1 or a.ref_spp < a.spp:
        fail("--spp must be >= 1 and --ref-spp >= --spp", 2)
    if not os.access(a.flowmc, os.X_OK):
        fail(f"{a.flowmc}: no flowmc binary (cargo build --release, or --flowmc PATH)", 2)
    work = a.workdir or tempfile.mkdtemp(prefix="flowmc-mitsuba-")
    os.makedirs(work, exist_ok=True)
    notes = []

    # The variant, before mitsuba is imported (Dr.Jit reads DRJIT_LIBLLVM_PATH once).
    llvm = newest_llvm()
    if llvm and "DRJIT_LIBLLVM_PATH" not in os.environ:
        os.environ["DRJIT_LIBLLVM_PATH"] = llvm
    try:
        import numpy as np
        import mitsuba as mi
    except ImportError as e:
        fail(f"{e.name} is not installed in {sys.executable}: this script needs `{NEEDS}` "
             "(ci/setup --test makes /opt/flowmc-mitsuba with them)", 2)

    mdir = os.path.join(work, "mitsuba")
    _, out = run([a.flowmc, "export-mitsuba", a.scene, "-o", mdir, "--size", a.size, "--spp", str(a.spp),
                  "--seed", str(a.seed)])
    scene_xml = os.path.join(mdir, "scene.xml")

    variant = a.variant
    if variant in ("auto", "llvm_ad_rgb"):
        ok, why = llvm_works(scene_xml) if llvm else (False, "no libLLVM >= 16 found")
        if ok:
            variant = "llvm_ad_rgb"
        elif a.variant == "llvm_ad_rgb":
            fail(f"llvm_ad_rgb does not run here ({why}); it needs Debian's libllvm19 "
                 "(Dr.Jit 1.5 aborts with LLVM 15: 'LLVM ERROR: Cannot select ... fminimum')")
        else:
            variant = "scalar_rgb"
            notes.append(f"llvm_ad_rgb unavailable ({why}): it needs Debian's libllvm19 (Dr.Jit 1.5 aborts with "
                         "LLVM 15, 'LLVM ERROR: Cannot select ... fminimum'); using scalar_rgb")
    mi.set_variant(variant)

    def mitsuba(spp, seed):
        t = time.perf_counter()
        scene = mi.load_file(scene_xml, spp=spp, seed=seed)
        img = np.array(mi.render(scene, spp=spp, seed=seed), dtype=np.float64)
        return time.perf_counter() - t, img[..., 0]

    def flowmc(spp, name, scene=a.scene):
        exr = os.path.join(work, f"{name}.exr")
        stats = os.path.join(work, f"{name}.json")
        dt, _ = run([a.flowmc, "render", scene, "--method", "pt", "--size", a.size, "--spp", str(spp),
                     "--seed", str(a.seed), "-o", exr, "--stats", stats, "-q"])
        img = np.array(mi.Bitmap(exr), dtype=np.float64)
        img = img[..., 0] if img.ndim == 3 else img
        with open(stats) as f:
            return dt, img, json.load(f)

    if a.reference and os.path.exists(a.reference):
        ref_s, ref = None, np.array(mi.Bitmap(a.reference), dtype=np.float64)[..., 0]
        notes.append(f"reference read from {a.reference}")
    else:
        ref_s, ref = mitsuba(a.ref_spp, 1000)
        if a.reference:
            mi.util.write_bitmap(a.reference, np.repeat(ref[..., None], 3, axis=2).astype(np.float32))
    mi_s, mi_img = mitsuba(a.spp, 0)
    fl_s, fl_img, fl_stats = flowmc(a.spp, "flowmc")

    def rmse(x):
        return float(np.sqrt(np.mean((x - ref) ** 2)))

    # The reference's own noise is in both RMSEs. Mitsuba's squared error at
    # spp against it is e²(1 + r), r = spp / ref_spp, with e² its error
    # against the truth; the reference's share e² r is taken out of both.
    mi_rmse, fl_rmse = rmse(mi_img), rmse(fl_img)
    r_spp = a.spp / a.ref_spp
    ref_var = mi_rmse ** 2 * r_spp / (1 + r_spp)
    mi_true = math.sqrt(max(mi_rmse ** 2 - ref_var, 0.0))
    fl_true = math.sqrt(max(fl_rmse ** 2 - ref_var, 0.0))
    mean_ref = float(ref.mean())
    r = {
        "scene": a.scene,
        "size": a.size,
        "spp": a.spp,
        "ref_spp": a.ref_spp,
        "variant": variant,
        "triangles": fl_stats.get("pt", {}).get("triangles"),
        "mean_reference": mean_ref,
        "mean_flowmc": float(fl_img.mean()),
        "mean_mitsuba": float(mi_img.mean()),
        "mean_diff_flowmc": float(fl_img.mean()) / mean_ref - 1,
        "mean_diff_mitsuba": float(mi_img.mean()) / mean_ref - 1,
        "rmse_flowmc": fl_rmse,
        "rmse_mitsuba": mi_rmse,
        "rmse_ratio": fl_rmse / mi_rmse,
        "rmse_flowmc_noise_free_ref": fl_true,
        "rmse_mitsuba_noise_free_ref": mi_true,
        "time_flowmc_s": fl_s,
        "time_mitsuba_s": mi_s,
        "time_reference_s": ref_s,
        "flowmc_render_s": fl_stats.get("render_s"),
        "flowmc_rays_per_s": fl_stats.get("pt", {}).get("rays_per_s"),
        "notes": notes,
    }
    if a.check_scene:
        _, ck, _ = flowmc(a.spp, "flowmc_check", a.check_scene)
        r["check"] = {"scene": a.check_scene, "mean_diff": float(ck.mean()) / mean_ref - 1, "rmse": rmse(ck)}
    if not a.no_equal_error:
        # Mitsuba's RMSE at spp, both measured against the same reference:
        # flowmc from the spp its error at spp suggests (as if RMSE fell as
        # 1/sqrt(spp)), more until it gets there (at most four runs).
        target = mi_rmse
        need = max(1, math.ceil(a.spp * (max(fl_true, 1e-9) / max(mi_true, 1e-9)) ** 2))
        tries = []
        for _ in range(4):
            eq_s, eq_img, eq_stats = flowmc(need, f"flowmc_{need}spp")
            e = rmse(eq_img)
            tries.append({"spp": need, "time_s": eq_s, "render_s": eq_stats.get("render_s"), "rmse": e})
            if e <= target:
                break
            need = math.ceil(need * max(1.2, (e / target) ** 2))
        r.update({
            "equal_error_target_rmse": target,
            "equal_error_runs": tries,
            "equal_error_reached": tries[-1]["rmse"] <= target,
            "equal_error_spp": tries[-1]["spp"],
            "equal_error_time_s": tries[-1]["time_s"],
            "equal_error_rmse": tries[-1]["rmse"],
            "equal_error_time_ratio": tries[-1]["time_s"] / mi_s,
        })
    if a.json:
        print(json.dumps(r, indent=2))
        return
    for n in notes:
        print(f"note: {n}")
    print(f"{a.scene} at {a.size}, {r['triangles']} triangles; Mitsuba {variant}; reference {a.ref_spp} spp")
    print(f"mean: reference {mean_ref:.5f}, flowmc {r['mean_flowmc']:.5f} ({100 * r['mean_diff_flowmc']:+.2f} %), "
          f"Mitsuba {r['mean_mitsuba']:.5f} ({100 * r['mean_diff_mitsuba']:+.2f} %)")
    print(f"RMSE at {a.spp} spp: flowmc {fl_rmse:.5f}, Mitsuba {mi_rmse:.5f} (ratio {r['rmse_ratio']:.3f}; "
          f"without the reference's noise {fl_true:.5f} vs {mi_true:.5f})")
    print(f"time at {a.spp} spp: flowmc {fl_s:.2f} s (whole process), Mitsuba {mi_s:.2f} s")
    if "equal_error_spp" in r:
        reached = "" if r["equal_error_reached"] else " (NOT reached in four runs)"
        print(f"flowmc at Mitsuba's {a.spp}-spp RMSE {r['equal_error_target_rmse']:.5f}: {r['equal_error_spp']} spp "
              f"in {r['equal_error_time_s']:.2f} s (RMSE {r['equal_error_rmse']:.5f}){reached}, "
              f"{r['equal_error_time_ratio']:.2f}x Mitsuba's time")


if __name__ == "__main__":
    main()
