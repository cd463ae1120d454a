#!/usr/bin/env python3
"""Computes a real CFD velocity snapshot of a Kármán vortex street behind a
circular cylinder with the lattice Boltzmann solver lbmpy, and writes it as a
.npy grid that flowmc loads (scenes/karman_cfd.toml, scenes/karman_cfd_co.toml).

Solver
    lbmpy 2.0 (https://pypi.org/project/lbmpy/, pycodegen / FAU Erlangen), which
    generates and compiles C kernels through pystencils 2.0 (gcc, OpenMP).
    Pinned: lbmpy==2.0, pystencils==2.0, sympy==1.14.0, numpy==2.4.6 (the
    versions this was run with; pip pulls pystencils and sympy in with lbmpy).
    Install once, from the repository root (.venv-cfd/ is gitignored):

        python3 -m venv .venv-cfd && .venv-cfd/bin/pip install lbmpy==2.0 pystencils==2.0 sympy==1.14.0 numpy==2.4.6

    and run, from the repository root:

        .venv-cfd/bin/python scripts/make_cfd_snapshot.py [--out A.npy] [--out-b B.npy] [--json P.json]

    The solver does the whole simulation with its own API: the D2Q9 TRT
    collision and pull streaming (LatticeBoltzmannStep), the boundary
    conditions (UBB, ExtrapolationOutflow, FreeSlip, NoSlip) and the
    velocity moments. This script only sets it up, runs it, probes the wake,
    extracts the velocity and writes the files.

Physical setup (lengths in cylinder diameters D, velocities in the inflow
speed U, time t* = t U / D)
    domain       [0, 20] x [0, 8]  (x along the flow), nodes 401 x 161
                 (W x H), node spacing D/20; lattice = 401 x 161 cells,
                 the cell centres are the nodes (x = i/20, y = j/20)
    cylinder     centre (4, 4), diameter 1 (20 lattice cells; staircase
                 no-slip by halfway bounce-back, NoSlip)
    inflow       uniform u = U, v = 0 at x = 0 (velocity bounce-back, UBB);
                 U = 0.05 lattice units (Mach 0.087)
    outflow      x = 20: ExtrapolationOutflow (Geier et al. 2015, eq. F.2)
    side walls   y = 0 and y = 8: free slip (FreeSlip), blockage D/H = 1/8
    Reynolds     Re = U D / nu = 100 (nu = 0.01 lattice units, TRT with
                 omega+ = 1/(3 nu + 1/2) = 1.887, omega- from the magic
                 number 3/16), compressible equilibrium
    start        u = U everywhere outside the cylinder, density 1, plus a
                 small transverse bump v = 0.1 U exp(-r^2/D^2) at (5, 4.5)
                 that breaks the up-down symmetry so shedding starts early
    run          120000 time steps (t* = 300, 400 steps per t* unit); the
                 first snapshot is at step 120000, the second ("_b") half a
                 measured shedding period later
    Strouhal     from upward zero crossings of the transverse velocity v at
                 the wake probe (7, 4) over t* in [200, 300]; periodicity is
                 checked by the spread of the periods and of the peak
                 amplitudes. Measured here: St = 0.1852 (period 5.401 D/U =
                 2160.4 steps, 17 periods, relative spread of the periods 1e-6,
                 of the peak v 3e-5: fully periodic; the v amplitude at the
                 probe, 0.627 U, was already reached in t* in [100, 200]). The
                 unconfined value at Re 100 is ~0.165; the 1/8 blockage (free-slip
                 side walls) raises it. The .json sidecar holds the
                 values of a run.

Output
    karman_cfd.npy    float32 little-endian, shape (161, 401, 2) = (H, W, 2),
                      components (u, v) / U; arr[j, i] is the node at
                      x = i/20, y = j/20 (row 0 at y = 0, not flipped);
                      nodes inside the cylinder are exactly 0, no NaN
    karman_cfd_b.npy  the same, half a shedding period later
    karman_cfd.json   the parameters, snapshot steps and times, measured St
    Defaults are scenes/data/ next to this script's repository; override with
    --out, --out-b (empty string: skip it) and --json.

Determinism
    The kernels are element-wise (no reductions; OpenMP only splits the
    loop), so a rerun on the same machine and versions gives the same bytes
    (checked here: four runs, with and without the kernel cache, give the
    same sha256 for all three files). The JSON holds no timings for that
    reason. OMP_NUM_THREADS=1 gives the same bytes too.

Runtime here (2 cores shared with a cargo build, x86-64, gcc): 55 s from a
cold kernel cache (15 s of it generating and compiling the kernels, which
pystencils caches in ~/.cache/pystencils), 35 s with the cache (48 s with
OMP_NUM_THREADS=1); about 0.25 ms a time step (~250 MLUPS) on 64561 cells.
"""

import argparse
import json
import os
import sys
import time
from importlib.metadata import version

import numpy as np

# OpenMP threads that spin at the kernels' barriers slow the run by 10x and
# more when the cores are shared (a compile beside it); sleeping ones do not.
# Set before the compiled kernels load libgomp. Results do not depend on it.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# --- parameters (lattice units unless noted) -------------------------------
W, H = 401, 161            # nodes = lattice cells, x and y
D = 20                     # cylinder diameter in cells
CX, CY = 80, 80            # cylinder centre, node indices (x = 4 D, y = 4 D)
U = 0.05                   # inflow speed
RE = 100.0
NU = U * D / RE
OMEGA = 1.0 / (3.0 * NU + 0.5)
STEPS = 120000             # time of the first snapshot
CHUNK = 20                 # probe interval in steps
PROBE = (CX + 3 * D, CY)   # wake probe node, (7 D, 4 D)
ST_WINDOW = 40000          # last steps used for the Strouhal number (100 D/U)
STEPS_PER_TSTAR = D / U    # 400


def parse_args():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    data = os.path.join(root, "scenes", "data")
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default=os.path.join(data, "karman_cfd.npy"))
    p.add_argument("--out-b", default=os.path.join(data, "karman_cfd_b.npy"),
                   help="second snapshot half a shedding period later ('' to skip)")
    p.add_argument("--json", default=os.path.join(data, "karman_cfd.json"))
    p.add_argument("--steps", type=int, default=STEPS, help="time step of the first snapshot")
    return p.parse_args()


def build():
    from lbmpy import LBMConfig, LBStencil, Method, Stencil
    from lbmpy.boundaries import UBB, ExtrapolationOutflow, FreeSlip, NoSlip
    from lbmpy.lbstep import LatticeBoltzmannStep
    from lbmpy.relaxationrates import relaxation_rate_from_magic_number
    from pystencils import CreateKernelConfig, Target
    from pystencils.slicing import slice_from_direction

    stencil = LBStencil(Stencil.D2Q9)
    lbm_config = LBMConfig(stencil=stencil, method=Method.TRT, compressible=True,
                           relaxation_rates=[OMEGA, relaxation_rate_from_magic_number(OMEGA)])
    config = CreateKernelConfig(target=Target.CPU)
    config.cpu.openmp.enable = True
    step = LatticeBoltzmannStep(domain_size=(W, H), lbm_config=lbm_config, config=config, name="karman")

    # Boundaries go into the ghost layer around the W x H cells.
    bh = step.boundary_handling
    bh.set_boundary(UBB((U, 0.0)), slice_from_direction("W", 2))
    bh.set_boundary(ExtrapolationOutflow((1, 0), step.method), slice_from_direction("E", 2))
    bh.set_boundary(FreeSlip(stencil, (0, 1)), slice_from_direction("S", 2))
    bh.set_boundary(FreeSlip(stencil, (0, -1)), slice_from_direction("N", 2))

    # The mask callback gets cell midpoints: inner cell i has x = i + 0.5.
    def cylinder(x, y, *_):
        return (x - 0.5 - CX) ** 2 + (y - 0.5 - CY) ** 2 < (D / 2) ** 2

    bh.set_boundary(NoSlip("cylinder"), mask_callback=cylinder)

    # Initial state: uniform flow (zero inside the cylinder) plus a small
    # transverse bump behind it; PDFs in equilibrium with it.
    dh = step.data_handling
    i, j = np.meshgrid(np.arange(-1, W + 1), np.arange(-1, H + 1), indexing="ij")
    solid = (i - CX) ** 2 + (j - CY) ** 2 < (D / 2) ** 2
    bump = 0.1 * U * np.exp(-((i - CX - D) ** 2 + (j - CY - D / 2) ** 2) / D ** 2)
    for b in dh.iterate(ghost_layers=True):
        vel = b[step.velocity_data_name]
        assert vel.shape[:2] == (W + 2, H + 2), vel.shape
        vel[..., 0] = np.where(solid, 0.0, U)
        vel[..., 1] = np.where(solid, 0.0, bump)
    step.set_pdf_fields_from_macroscopic_values()
    return step


def velocity(step):
    """(H, W, 2) float32 of (u, v) / U, row j = y, zero inside the cylinder."""
    v = step.velocity[:, :]                       # masked (W, H, 2), masked = not fluid
    assert v.shape == (W, H, 2), v.shape
    arr = np.ma.filled(v, 0.0) / U
    arr = np.ascontiguousarray(arr.transpose(1, 0, 2)).astype("<f4")
    i, j = np.meshgrid(np.arange(W), np.arange(H))
    solid = (i - CX) ** 2 + (j - CY) ** 2 < (D / 2) ** 2
    assert np.all(arr[solid] == 0.0) and np.all(np.isfinite(arr))
    assert np.all(arr[~solid, 0] ** 2 + arr[~solid, 1] ** 2 > 0.0)
    return arr


def upward_crossings(t, s):
    s = s - s.mean()
    k = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
    return t[k] + (t[k + 1] - t[k]) * (-s[k]) / (s[k + 1] - s[k])


def main():
    args = parse_args()
    t_start = time.time()
    step = build()
    t_built = time.time()

    # One lbmpy time loop (stream-collide kernel, boundary sweeps, ghost-layer
    # sync), run CHUNK steps at a time; its post-run computes the velocity.
    loop = step.get_time_loop()

    def advance(n):
        loop.run(n)
        step.time_steps_run += n

    n_chunks = args.steps // CHUNK
    times = np.zeros(n_chunks)
    probe = np.zeros(n_chunks)
    for n in range(n_chunks):
        advance(CHUNK)
        times[n] = step.time_steps_run
        u = step.velocity[PROBE[0], PROBE[1]]
        probe[n] = float(u[1]) / U
        if not np.isfinite(probe[n]):
            sys.exit(f"diverged at step {step.time_steps_run}")
    rest = args.steps - step.time_steps_run
    if rest:
        advance(rest)
    snap_a = velocity(step)
    step_a = step.time_steps_run

    # Strouhal number and periodicity over the last ST_WINDOW steps.
    win = times > times[-1] - ST_WINDOW
    tw, sw = times[win], probe[win]
    cross = upward_crossings(tw, sw)
    if len(cross) < 3:
        sys.exit("no periodic shedding in the analysis window")
    periods = np.diff(cross)
    period = float(periods.mean())                # steps
    st = D / (U * period)
    peaks = [sw[(tw >= a) & (tw < b)].max() for a, b in zip(cross[:-1], cross[1:])]
    early = times > times[-1] - 2 * ST_WINDOW
    early &= times <= times[-1] - ST_WINDOW
    amp_early = float(np.abs(probe[early] - probe[early].mean()).max()) if early.any() else float("nan")

    step_b = None
    if args.out_b:
        advance(int(round(period / 2)))
        snap_b = velocity(step)
        step_b = step.time_steps_run

    for path in [args.out, args.out_b, args.json]:
        if path:
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    np.save(args.out, snap_a)
    if args.out_b:
        np.save(args.out_b, snap_b)

    t_end = time.time()
    dx = 1.0 / D
    meta = {
        "description": "Karman vortex street behind a circular cylinder, lattice Boltzmann (D2Q9 TRT), "
                       "velocity snapshot(s) written by scripts/make_cfd_snapshot.py",
        "solver": "lbmpy",
        "solver_version": version("lbmpy"),
        "pystencils_version": version("pystencils"),
        "sympy_version": version("sympy"),
        "numpy_version": version("numpy"),
        "method": "D2Q9 TRT (magic number 3/16), compressible equilibrium, pull stream-collide",
        "units": "lengths in cylinder diameters D, velocities in the inflow speed U, time t* = t U / D",
        "array": "float32 little-endian, shape (H, W, 2) = (161, 401, 2), (u, v) / U, "
                 "arr[j, i] at x = i * dx, y = j * dx (row 0 at y = 0); 0 inside the cylinder",
        "grid": {"W": W, "H": H, "dx": dx},
        "domain": [0.0, 0.0, (W - 1) * dx, (H - 1) * dx],
        "cylinder": {"center": [CX * dx, CY * dx], "diameter": 1.0, "diameter_cells": D},
        "inflow": {"u": 1.0, "v": 0.0, "u_lattice": U},
        "boundaries": {"x=0": "UBB uniform inflow", "x=20": "ExtrapolationOutflow",
                       "y=0, y=8": "FreeSlip", "cylinder": "NoSlip (halfway bounce-back, staircase)"},
        "Re": RE,
        "nu_lattice": NU,
        "omega": OMEGA,
        "initial": "u = U outside the cylinder, rho = 1, plus v = 0.1 U exp(-r^2/D^2) at (5, 4.5)",
        "steps_per_tstar": STEPS_PER_TSTAR,
        "snapshots": [{"file": os.path.basename(args.out), "step": step_a, "t_star": step_a / STEPS_PER_TSTAR}]
        + ([{"file": os.path.basename(args.out_b), "step": step_b, "t_star": step_b / STEPS_PER_TSTAR,
             "phase_after_first": (step_b - step_a) / period}] if step_b else []),
        "strouhal": {
            "St": round(st, 5),
            "period_steps": round(period, 2),
            "period_tstar": round(period / STEPS_PER_TSTAR, 4),
            "periods_in_window": len(periods),
            "period_rel_spread": round(float(periods.std() / period), 6),
            "probe": [PROBE[0] * dx, PROBE[1] * dx],
            "probe_v_amplitude": round(float(np.mean(peaks) - sw.mean()), 5),
            "probe_v_amplitude_rel_spread": round(float(np.std(peaks) / (np.mean(peaks) - sw.mean())), 6),
            "probe_v_maxdev_previous_window": round(amp_early, 5),
            "window_tstar": [float(tw[0] / STEPS_PER_TSTAR), float(tw[-1] / STEPS_PER_TSTAR)],
            "method": "upward zero crossings of the transverse velocity v at the probe",
        },
    }
    if args.json:
        with open(args.json, "w") as f:
            json.dump(meta, f, indent=2)
            f.write("\n")
    print(json.dumps(meta["strouhal"], indent=2))
    print(f"snapshots at steps {step_a}" + (f" and {step_b}" if step_b else "")
          + f"; kernels built in {t_built - t_start:.1f} s, total {t_end - t_start:.1f} s")


if __name__ == "__main__":
    main()
