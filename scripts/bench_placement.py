#!/usr/bin/env python3
"""Placement benchmark: flowmc's evenly-spaced streamlines against VTK's
vtkEvenlySpacedStreamlines2D, on the same 512 x 512 grid fields.

Both tools get the same node grid (node (0, 0) at (xmin, ymin), node
(511, 511) at (xmax, ymax), bilinear interpolation), the same separation
d_sep (given as a fraction F of the domain width, used in world units
F * width), the same stopping distance 0.5 * d_sep, RK4 with step d_sep / 5
(arc length) and the same seed-start rule (the domain centre). Their lines
are then scored with the same code:

  * every polyline is resampled at spacing d_sep / 20 and put in a cKDTree;
  * the cell centres of a probe grid of spacing d_sep / 8 over the domain,
    minus those within 1.5 * d_sep of a critical point (those listed with
    the field, and the grid cells where both components change sign), are
    queried;
  * the distance to the nearest line, divided by d_sep, is reported as
    mean / std / max ("gap"), with the line count and total line length;
  * the crowded share and the 16 x 16 tile-density CV are flowmc's
    placement-report metrics (src/streamlines/report.rs), computed here on
    both tools' lines; "tile CV 12–20" is the CV's mean over 12 to 20 tiles
    per side (at coarse d_sep the 16 x 16 figure aliases with the line
    spacing: a tile row holds one line or two).

Fields: the textbook double_gyre, center_saddle and four_centers, and the
hard flows of issue 12: hopf (a limit cycle), spiral_foci, and the Karman
vortex_street in the lab and the co-moving frame (vortex_street_co), the
same formulas as flowmc's built-ins; and the CFD snapshot of a Karman
street (karman_cfd, karman_cfd_co: scenes/data/karman_cfd.npy from
scripts/make_cfd_snapshot.py, 401 x 161 nodes as computed, the co-moving
frame with the mean over the nodes removed, probes inside the cylinder
left out, critical points taken from the grid cells where both
components change sign).

Timings: flowmc is the placement time that `flowmc streamlines SCENE.toml
-o out.json` prints (its grid already loaded), VTK is `Update()` alone (its
vtkImageData already in memory);
best of --repeats (3) each.

Rows:
  flowmc      separatrices = false (the same job as VTK), gap filling at
              flowmc's default
  vtk         vtkEvenlySpacedStreamlines2D
  info rows (at F = 0.02 only, for information):
  flowmc+sep  separatrices = true (flowmc's default)
  flowmc-gap0 separatrices = false and gap_fill = 0 (no final sweep, which
              VTK does not have either)

Usage (from the repository root, after `cargo build --release`):

    .venv-bench/bin/python scripts/bench_placement.py --json bench.json

Needs numpy, scipy and vtk (pip). Writes its grids, scenes and line files to
a temporary folder (or --workdir).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

N = 512  # nodes per side
REPO = Path(__file__).resolve().parent.parent


# ---------------------------------------------------------------- fields


def double_gyre(x, y):
    a = 0.1
    return (-math.pi * a * np.sin(math.pi * x) * np.cos(math.pi * y),
            math.pi * a * np.cos(math.pi * x) * np.sin(math.pi * y))


def center_saddle(x, y):
    return y, x * x - 0.09


def four_centers(x, y):
    return (np.sin(math.pi * x) * np.cos(math.pi * y),
            -np.cos(math.pi * x) * np.sin(math.pi * y))


def hopf(x, y):
    r2 = x * x + y * y
    return 0.5 * x - y - x * r2, x + 0.5 * y - y * r2


def spiral_foci(x, y):
    u = np.zeros_like(x)
    v = np.zeros_like(x)
    for cx, cy, strength, swirl in ((-0.5, 0.5, 1.0, 3.0), (0.5, -0.5, 0.3, 0.5), (0.5, 0.5, -1.0, 0.3),
                                    (-0.5, -0.5, -0.5, 2.0)):
        dx, dy = x - cx, y - cy
        r2 = dx * dx + dy * dy + 0.05 ** 2
        u += (dx * strength - dy * swirl) / r2
        v += (dy * strength + dx * swirl) / r2
    return u, v


def vortex_street(x, y, subtract_mean=False):
    """flowmc's `vortex_street` (U 1, gamma 1, a 1, h 0.281, core 0.1, 41 periods)."""
    u = np.ones_like(x)
    v = np.zeros_like(x)
    for k in range(-20, 21):
        for cx, cy, g in ((float(k), 0.1405, -1.0), (k + 0.5, -0.1405, 1.0)):
            dx, dy = x - cx, y - cy
            r2 = np.maximum(dx * dx + dy * dy, 1e-300)
            f = g / (2 * math.pi * r2) * (1 - np.exp(-r2 / 0.01))
            u += -dy * f
            v += dx * f
    if subtract_mean:
        u, v = u - u.mean(), v - v.mean()
    return u, v


def cfd(name):
    """A committed CFD snapshot (scripts/make_cfd_snapshot.py): the lbmpy
    Karman street behind a cylinder, (H, W, 2) over [0, 20] x [0, 8]."""
    return np.load(REPO / "scenes" / "data" / name)


def cfd_co():
    g = cfd("karman_cfd.npy").astype(np.float64)
    return (g - g.reshape(-1, 2).mean(axis=0)).astype(np.float32)


def cylinder(x, y):
    """Probes inside the cylinder (zero velocity: no line reaches them)."""
    return np.hypot(x - 4.0, y - 4.0) < 0.5


FIELDS = {
    "hopf": dict(f=hopf, domain=(-1.5, -1.5, 1.5, 1.5), critical=[(0.0, 0.0)]),
    "spiral_foci": dict(
        f=spiral_foci, domain=(-1.0, -1.0, 1.0, 1.0),
        critical=[(-0.5, 0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, -0.5)]),
    "vortex_street": dict(f=vortex_street, domain=(0.0, -1.0, 4.0, 1.0), critical=[]),
    "vortex_street_co": dict(
        f=lambda x, y: vortex_street(x, y, subtract_mean=True), domain=(0.0, -1.0, 4.0, 1.0), critical=[]),
    "double_gyre": dict(
        f=double_gyre, domain=(0.0, 0.0, 2.0, 1.0),
        critical=[(0.5, 0.5), (1.5, 0.5), (1.0, 0.0), (1.0, 1.0), (0.0, 0.0), (2.0, 0.0), (0.0, 1.0), (2.0, 1.0)]),
    "center_saddle": dict(
        f=center_saddle, domain=(-1.0, -1.0, 1.0, 1.0),
        critical=[(-0.3, 0.0), (0.3, 0.0)]),
    "four_centers": dict(
        f=four_centers, domain=(-1.0, -1.0, 1.0, 1.0),
        critical=[(i / 2, j / 2) for i in range(-2, 3) for j in range(-2, 3)]),
    # The CFD snapshot of issue 12, lab and co-moving frame (the mean
    # velocity over the nodes removed); critical points from the grid.
    "karman_cfd": dict(grid=lambda: cfd("karman_cfd.npy"), domain=(0.0, 0.0, 20.0, 8.0), critical="grid",
                       mask=cylinder),
    "karman_cfd_co": dict(grid=cfd_co, domain=(0.0, 0.0, 20.0, 8.0), critical="grid", mask=cylinder),
}


def grid_critical(grid, domain):
    """Centres of the cells where both components change sign (a bilinear
    zero may lie there), for leaving probes near critical points out. Node
    values below 1e-10 of the cell's largest component count as zero, as in
    flowmc's topology (sin 2π is not 0)."""
    h, w, _ = grid.shape
    xmin, ymin, xmax, ymax = domain
    u, v = grid[..., 0].astype(np.float64), grid[..., 1].astype(np.float64)

    def corners(c):
        """The four node values of every cell, stacked on a new first axis."""
        return np.stack([c[:-1, :-1], c[:-1, 1:], c[1:, :-1], c[1:, 1:]])

    zero = 1e-10 * np.maximum(np.abs(corners(u)).max(axis=0), np.abs(corners(v)).max(axis=0))

    def changes(c):
        m = corners(c)
        return (m.min(axis=0) <= zero) & (m.max(axis=0) >= -zero)

    live = corners(np.hypot(u, v)).min(axis=0) > 0
    return [(xmin + (i + 0.5) * (xmax - xmin) / (w - 1), ymin + (j + 0.5) * (ymax - ymin) / (h - 1))
            for j, i in zip(*np.nonzero(changes(u) & changes(v) & live))]


def sample(name):
    """The (H, W, 2) float32 grid, row 0 = ymin, x fastest."""
    spec = FIELDS[name]
    if "grid" in spec:
        return spec["grid"]()
    xmin, ymin, xmax, ymax = spec["domain"]
    xs = np.linspace(xmin, xmax, N)
    ys = np.linspace(ymin, ymax, N)
    x, y = np.meshgrid(xs, ys)  # x[j, i] = xs[i], y[j, i] = ys[j]
    u, v = spec["f"](x, y)
    return np.stack([u, v], axis=-1).astype(np.float32)


# ---------------------------------------------------------------- metrics


def resample(points, ds):
    """Points along a polyline at arc-length spacing ds (ends included)."""
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 2:
        return p
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    if total <= 0:
        return p[:1]
    t = np.append(np.arange(0.0, total, ds), total)
    return np.column_stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])])


def polyline_length(points):
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def evenness(lines, domain, d_sep, critical, mask=None):
    """Gap statistics (÷ d_sep) of the nearest-line distance over the probes
    (without those near critical points or where `mask` says no line can be)."""
    xmin, ymin, xmax, ymax = domain
    pts = [resample(l, d_sep / 20.0) for l in lines if len(l) >= 1]
    pts = [p for p in pts if len(p)]
    h = d_sep / 8.0
    nx = max(1, int(round((xmax - xmin) / h)))
    ny = max(1, int(round((ymax - ymin) / h)))
    px = xmin + (np.arange(nx) + 0.5) * (xmax - xmin) / nx
    py = ymin + (np.arange(ny) + 0.5) * (ymax - ymin) / ny
    gx, gy = np.meshgrid(px, py)
    probes = np.column_stack([gx.ravel(), gy.ravel()])
    keep = np.ones(len(probes), dtype=bool)
    for c in critical:
        keep &= np.hypot(probes[:, 0] - c[0], probes[:, 1] - c[1]) > 1.5 * d_sep
    if mask is not None:
        keep &= ~mask(probes[:, 0], probes[:, 1])
    probes = probes[keep]
    if not pts:
        return dict(gap_mean=float("nan"), gap_std=float("nan"), gap_max=float("nan"), probes=int(len(probes)))
    tree = cKDTree(np.concatenate(pts))
    dist, _ = tree.query(probes, workers=-1)
    r = dist / d_sep
    out = dict(gap_mean=float(r.mean()), gap_std=float(r.std()), gap_max=float(r.max()), probes=int(len(probes)))
    out.update(crowding(lines, domain, d_sep))
    return out


def crowding(lines, domain, d_sep):
    """flowmc's report metrics (src/streamlines/report.rs): the share of line
    length closer than 0.4 d_sep to another line or to a part of itself more
    than 3 d_sep away along it, leaving out the last d_sep at each end; and
    the coefficient of variation of line length over 16 x 16 tiles."""
    step = d_sep / 10.0
    samples, owner, arc = [], [], []
    for k, l in enumerate(lines):
        p = resample(l, step)
        if len(p) < 2:
            continue
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        samples.append(p)
        owner.append(np.full(len(p), k))
        arc.append(np.column_stack([s, np.full(len(p), s[-1])]))
    if not samples:
        return dict(crowded_share=float("nan"), tile_cv=float("nan"), spacing_p5=float("nan"),
                    spacing_median=float("nan"))
    P, O, A = np.concatenate(samples), np.concatenate(owner), np.concatenate(arc)
    closed = np.array([np.allclose(l[0], l[-1]) and len(l) > 2 for l in lines])
    tree = cKDTree(P)
    counted = crowded = 0
    for i, nbrs in enumerate(tree.query_ball_point(P, 0.4 * d_sep, workers=-1)):
        s, total = A[i]
        if not closed[O[i]] and (s < d_sep or s > total - d_sep):
            continue
        counted += 1
        for j in nbrs:
            if O[j] != O[i]:
                crowded += 1
                break
            ds = abs(A[j, 0] - s)
            if closed[O[i]]:
                ds = min(ds, total - ds)
            if ds > 3.0 * d_sep:
                crowded += 1
                break
    # Spacing to the next line: from samples every d_sep / 2 away from line
    # ends, the distance to the nearest sample of another line (capped at 2).
    spacing = []
    for i in range(0, len(P), 5):
        s, total = A[i]
        if not closed[O[i]] and (s < d_sep or s > total - d_sep):
            continue
        dist, idx = tree.query(P[i], k=256, distance_upper_bound=2.0 * d_sep)
        other = [d for d, j in zip(dist, idx) if np.isfinite(d) and O[j] != O[i]]
        spacing.append(min(other) / d_sep if other else 2.0)
    spacing = np.sort(np.array(spacing)) if spacing else np.array([float("nan")])
    xmin, ymin, xmax, ymax = domain
    def tile_cv(n):
        h, _, _ = np.histogram2d(P[:, 0], P[:, 1], bins=n, range=[[xmin, xmax], [ymin, ymax]])
        return float(h.std() / h.mean()) if h.mean() > 0 else float("nan")

    # The 16 x 16 CV aliases with the line spacing where only a few lines
    # cross a tile row: its mean over 12 to 20 tiles per side, for reading it.
    band = [tile_cv(n) for n in range(12, 21)]
    return dict(crowded_share=crowded / max(counted, 1), tile_cv=tile_cv(16),
                tile_cv_band=float(np.mean(band)), tile_cv_band_range=[float(min(band)), float(max(band))],
                spacing_p5=float(spacing[len(spacing) // 20]), spacing_median=float(spacing[len(spacing) // 2]))


# ---------------------------------------------------------------- flowmc


def flowmc_run(binary, workdir, name, frac, separatrices=False, gap_fill=None, repeats=3):
    """Best-of-`repeats` placement time flowmc reports ("placement X s": the
    grid already loaded, as VTK's Update() gets its vtkImageData in memory;
    process start, file loading and JSON writing excluded), and its lines."""
    spec = FIELDS[name]
    tag = f"{name}_{frac:g}" + ("_sep" if separatrices else "") + ("" if gap_fill is None else f"_gap{gap_fill:g}")
    scene = workdir / f"{tag}.toml"
    out = workdir / f"{tag}.json"
    text = (f'[field]\nfile = "{name}.npy"\ndomain = [{", ".join(repr(v) for v in spec["domain"])}]\n'
            f"[streamlines]\nd_sep = {frac!r}\nseparatrices = {'true' if separatrices else 'false'}\n")
    if gap_fill is not None:
        text += f"gap_fill = {gap_fill!r}\n"
    scene.write_text(text)
    cmd = [str(binary), "streamlines", str(scene), "--d-sep", repr(frac), "-o", str(out)]
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True)
        t = time.perf_counter() - t0
        if p.returncode != 0:
            raise RuntimeError(f"flowmc failed (exit {p.returncode}): {' '.join(cmd)}\n{p.stderr.strip()}")
        m = re.search(r"placement ([0-9.]+) s", p.stdout)
        best = min(best, float(m.group(1)) if m else t)
    data = json.loads(out.read_text())
    lines = [l["points"] for l in data["lines"]]
    return best, lines, data.get("domain")


# ---------------------------------------------------------------- VTK


class VtkLog:
    """Collects VTK's warnings and errors instead of printing them."""

    def __init__(self, vtk):
        self.win = vtk.vtkStringOutputWindow()
        vtk.vtkOutputWindow.SetInstance(self.win)
        self.seen = 0

    def take(self):
        """What VTK said since the last call."""
        text = self.win.GetOutput() or ""
        new, self.seen = text[self.seen:], len(text)
        return new.strip()


def vtk_image(vtk, numpy_support, name, grid):
    xmin, ymin, xmax, ymax = FIELDS[name]["domain"]
    ny, nx, _ = grid.shape
    img = vtk.vtkImageData()
    img.SetDimensions(nx, ny, 1)
    img.SetOrigin(xmin, ymin, 0.0)
    img.SetSpacing((xmax - xmin) / (nx - 1), (ymax - ymin) / (ny - 1), 1.0)
    vec = np.zeros((nx * ny, 3), dtype=np.float32)
    vec[:, :2] = grid.reshape(-1, 2)  # x fastest, then y: VTK's point order
    arr = numpy_support.numpy_to_vtk(vec, deep=True)
    arr.SetName("velocity")
    img.GetPointData().SetVectors(arr)
    return img


def vtk_params(name, frac, grid, start=None):
    xmin, ymin, xmax, ymax = FIELDS[name]["domain"]
    d_sep = frac * (xmax - xmin)
    step = d_sep / 5.0
    speed = np.hypot(grid[..., 0], grid[..., 1])
    diag = math.hypot(xmax - xmin, ymax - ymin)
    return dict(
        IntegratorType="RungeKutta4",
        IntegrationStepUnit="LENGTH_UNIT (1)",
        InitialIntegrationStep=step,
        SeparatingDistance=d_sep,
        SeparatingDistanceRatio=0.5,
        ClosedLoopMaximumDistance=step,
        LoopAngle=math.radians(20.0),
        MinimumNumberOfLoopPoints=4,
        # flowmc's own critical-speed threshold: 1e-4 of the median speed.
        TerminalSpeed=float(np.median(speed)) * 1e-4,
        # the filter caps each direction at the domain diagonal internally
        # (MaximumPropagation); allow enough steps for that.
        MaximumNumberOfSteps=int(math.ceil(2.0 * diag / step)) + 10,
        ComputeVorticity=False,
        StartPosition=list(start) if start is not None else [(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0],
    )


def vtk_run(vtk, numpy_support, log, img, params, repeats=3):
    f = vtk.vtkEvenlySpacedStreamlines2D()
    f.SetInputData(img)
    f.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_POINTS, "velocity")
    f.SetIntegratorTypeToRungeKutta4()
    f.SetIntegrationStepUnit(vtk.vtkStreamTracer.LENGTH_UNIT)
    f.SetInitialIntegrationStep(params["InitialIntegrationStep"])
    f.SetSeparatingDistance(params["SeparatingDistance"] * params.get("SeparatingDistanceNudge", 1.0))
    f.SetSeparatingDistanceRatio(params["SeparatingDistanceRatio"])
    f.SetClosedLoopMaximumDistance(params["ClosedLoopMaximumDistance"])
    f.SetLoopAngle(params["LoopAngle"])
    f.SetMinimumNumberOfLoopPoints(params["MinimumNumberOfLoopPoints"])
    f.SetTerminalSpeed(params["TerminalSpeed"])
    f.SetMaximumNumberOfSteps(params["MaximumNumberOfSteps"])
    f.SetComputeVorticity(params["ComputeVorticity"])
    f.SetStartPosition(*params["StartPosition"])
    best = math.inf
    for _ in range(repeats):
        f.Modified()
        t0 = time.perf_counter()
        f.Update()
        best = min(best, time.perf_counter() - t0)
    out = f.GetOutput()
    messages = log.take()
    lines = []
    seeds = []
    if out.GetNumberOfPoints() and out.GetNumberOfLines():
        pts = numpy_support.vtk_to_numpy(out.GetPoints().GetData())[:, :2].astype(np.float64)
        ca = out.GetLines()
        offsets = numpy_support.vtk_to_numpy(ca.GetOffsetsArray())
        conn = numpy_support.vtk_to_numpy(ca.GetConnectivityArray())
        sid = out.GetCellData().GetArray("SeedIds")
        # GetLines() holds only the line cells, and polydata orders cells
        # verts, lines, polys, strips: with no verts the line cell k is cell k.
        nverts = out.GetNumberOfVerts()
        for k in range(len(offsets) - 1):
            ids = conn[offsets[k]:offsets[k + 1]]
            lines.append(pts[ids])
            seeds.append(int(sid.GetValue(nverts + k)) if sid is not None else k)
    return best, lines, seeds, messages


def vtk_join(lines, seeds):
    """vtkStreamTracer emits one polyline per direction; group them by seed."""
    by_seed = {}
    for l, s in zip(lines, seeds):
        by_seed.setdefault(s, []).append(l)
    return by_seed


def vtk_worker(args):
    """Child-process mode: one VTK placement, written to an .npz (a crash in
    VTK then costs this process only)."""
    import vtk
    from vtk.util import numpy_support

    log = VtkLog(vtk)
    params = json.loads(args.vtk_worker[0])
    out = Path(args.vtk_worker[1])
    grid = np.load(params.pop("grid_file"))
    img = vtk_image(vtk, numpy_support, params.pop("field"), grid)
    t, lines, seeds, msgs = vtk_run(vtk, numpy_support, log, img, params, repeats=args.repeats)
    flat = np.concatenate(lines) if lines else np.zeros((0, 2))
    counts = np.array([len(l) for l in lines], dtype=np.int64)
    np.savez(out, time=t, points=flat, counts=counts, seeds=np.array(seeds, dtype=np.int64),
             messages=np.array(msgs), version=np.array(vtk.vtkVersion.GetVTKVersion()))


def vtk_child(workdir, name, params, repeats):
    """Runs vtk_worker in a fresh Python; returns (time, lines, seeds, messages, error)."""
    p = dict(params, field=name, grid_file=str(workdir / f"{name}.npy"))
    out = workdir / "vtk_out.npz"
    if out.exists():
        out.unlink()
    cmd = [sys.executable, str(Path(__file__).resolve()), "--repeats", str(repeats),
           "--vtk-worker", json.dumps(p), str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or not out.exists():
        why = f"signal {-r.returncode}" if r.returncode < 0 else f"exit {r.returncode}"
        if r.returncode == -11:
            why = "SIGSEGV"
        tail = (r.stderr.strip().splitlines() or [""])[-1][:300]
        return None, [], [], "", f"{why}{': ' + tail if tail and r.returncode > 0 else ''}"
    z = np.load(out)
    counts = z["counts"]
    ends = np.cumsum(counts)
    lines = [z["points"][e - c:e] for c, e in zip(counts, ends)]
    return float(z["time"]), lines, [int(s) for s in z["seeds"]], str(z["messages"]), None


# ---------------------------------------------------------------- main


def row(field, frac, tool, t, lines, d_sep, domain, critical, count=None, extra=None):
    ev = evenness(lines, domain, d_sep, critical, FIELDS[field].get("mask"))
    r = dict(field=field, d_sep_frac=frac, d_sep=d_sep, tool=tool, time_s=t,
             lines=count if count is not None else len(lines),
             length=sum(polyline_length(l) for l in lines), ratio=None, note="", **ev)
    if extra:
        r.update(extra)
    return r


def fmt(v, spec):
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def markdown(rows):
    out = ["| field | d_sep | tool | time s | flowmc/VTK | lines | length | gap mean | gap std | gap max | crowded % "
           "| tile CV | tile CV 12–20 | spacing p5 | spacing median | note |",
           "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"]
    for r in rows:
        out.append(f"| {r['field']} | {r['d_sep_frac']:g} ({r['d_sep']:g}) | {r['tool']} | {fmt(r['time_s'], '.3f')} | "
                   f"{fmt(r['ratio'], '.2f')} | {r['lines']} | {r['length']:.1f} | {fmt(r['gap_mean'], '.3f')} | "
                   f"{fmt(r['gap_std'], '.3f')} | {fmt(r['gap_max'], '.3f')} | "
                   f"{fmt(100 * r.get('crowded_share', float('nan')), '.2f')} | {fmt(r.get('tile_cv'), '.3f')} | "
                   f"{fmt(r.get('tile_cv_band'), '.3f')} | {fmt(r.get('spacing_p5'), '.3f')} | {fmt(r.get('spacing_median'), '.3f')} | {r['note']} |")
    return "\n".join(out)


# VTK's superposed grid (cells of size d_sep from floor(min/d_sep) to
# ceil(max/d_sep)) indexes a point by floor(x / d_sep) with no bounds check
# on the point's own cell; where a domain bound is a whole multiple of d_sep
# (as here), a point on the upper bound, or a seed up to d_sep/1000 past it
# (which its bounds test allows), falls one cell past the end, and Update()
# crashes (SIGSEGV) on some of these fields. A d_sep smaller by 1e-9
# (relative) gives the grid a spare cell and avoided every crash here. It is not neutral, though: VTK seeds new lines at
# exactly d_sep from a line point and accepts a seed only if no point is
# closer than d_sep, so rounding decides each seed; the exact-d_sep run is
# therefore also reported (note column, JSON) where it did not crash.
NUDGE = 1.0 - 1e-9


def vtk_rows(workdir, name, frac, grid, repeats):
    """The reference VTK row (and, if it placed nothing, one from an
    off-centre start), plus whether the exact d_sep crashed."""
    spec = FIELDS[name]
    domain = spec["domain"]
    d_sep = frac * (domain[2] - domain[0])
    rows = []
    exact = vtk_params(name, frac, grid)
    _, lx, sx, _, err_exact = vtk_child(workdir, name, exact, 1)
    exact_stats = None
    if not err_exact:
        g = vtk_join(lx, sx)
        exact_stats = evenness(lx, domain, d_sep, spec["critical"], spec.get("mask"))
        exact_stats["lines"] = sum(1 for v in g.values() if sum(polyline_length(l) for l in v) > 0)
    params = dict(exact, SeparatingDistanceNudge=NUDGE)
    tries = [("vtk", params)]
    xmin, ymin, xmax, ymax = domain
    off = [xmin + 0.37 * (xmax - xmin), ymin + 0.41 * (ymax - ymin), 0.0]
    for k, (tool, prm) in enumerate(tries):
        t, lines, seeds, msgs, err = vtk_child(workdir, name, prm, repeats)
        groups = vtk_join(lines, seeds)
        nseeds = sum(1 for g in groups.values() if sum(polyline_length(l) for l in g) > 0)
        r = row(name, frac, tool, t, lines, d_sep, domain, spec["critical"], count=nseeds,
                extra=dict(vtk_cells=len(lines), vtk_params=prm, vtk_messages=msgs[:2000], vtk_error=err,
                           vtk_exact_d_sep_error=err_exact, vtk_exact_d_sep=exact_stats))
        notes = []
        if err:
            notes.append(f"VTK failed: {err}")
        if k == 0:
            if err_exact:
                notes.append(f"exact d_sep: {err_exact}")
            elif exact_stats["lines"] == 0:
                notes.append("exact d_sep: 0 lines")
            else:
                e = exact_stats
                notes.append(f"exact d_sep: {e['lines']} lines, gap mean/max {fmt(e['gap_mean'], '.3f')}/"
                             f"{fmt(e['gap_max'], '.3f')}")
        if k == 0 and not err and nseeds < 2:
            notes.append("start at the centre placed nothing" + (" (a critical point)" if
                         any(abs(c[0] - prm['StartPosition'][0]) < 1e-12 and abs(c[1] - prm['StartPosition'][1]) < 1e-12
                             for c in spec["critical"]) else ""))
            tries.append(("vtk@off", dict(params, StartPosition=off)))
        if err and k == len(tries) - 1 and len(tries) < 3:
            # Both the nudged and the exact d_sep crashed (or the nudged one
            # did): one more try with a larger nudge.
            tries.append(("vtk@1e-6", dict(prm, SeparatingDistanceNudge=1.0 - 1e-6)))
        if tool == "vtk@off":
            notes.append(f"start ({off[0]:g}, {off[1]:g})")
        if tool == "vtk@1e-6":
            notes.append("SeparatingDistance = d_sep·(1−1e-6)")
        if msgs:
            notes.append("VTK warned (see JSON)")
        r["note"] = "; ".join(notes)
        rows.append(r)
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, help="also write the rows as JSON here")
    ap.add_argument("--flowmc", type=Path, default=REPO / "target" / "release" / "flowmc",
                    help="the flowmc binary (default: target/release/flowmc)")
    ap.add_argument("--workdir", type=Path, help="keep grids, scenes and line files here (default: a temp folder)")
    ap.add_argument("--fields", nargs="+", default=list(FIELDS), choices=list(FIELDS))
    ap.add_argument("--d-sep", nargs="+", type=float, default=[0.01, 0.02, 0.04], dest="fracs",
                    help="separations as fractions of the domain width")
    ap.add_argument("--repeats", type=int, default=3, help="best of this many runs (default 3)")
    ap.add_argument("--no-info", action="store_true", help="skip the flowmc+sep and flowmc-gap0 rows")
    ap.add_argument("--vtk-worker", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.vtk_worker:
        return vtk_worker(args)

    if not args.flowmc.exists():
        sys.exit(f"{args.flowmc}: not found; run `cargo build --release` first")
    import vtk

    tmp = None
    if args.workdir:
        workdir = args.workdir
        workdir.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="bench_placement_")
        workdir = Path(tmp.name)

    rows = []
    t_start = time.perf_counter()
    for name in args.fields:
        spec = FIELDS[name]
        domain = spec["domain"]
        width = domain[2] - domain[0]
        grid = sample(name)
        # The critical points listed, and those of the grid (the saddles of
        # the vortex streets and between the spiral foci are not listed).
        listed = [] if spec["critical"] == "grid" else list(spec["critical"])
        spec["critical"] = listed + grid_critical(grid, domain)
        np.save(workdir / f"{name}.npy", grid)
        for frac in args.fracs:
            d_sep = frac * width
            print(f"[{time.perf_counter() - t_start:6.1f} s] {name} d_sep={frac:g}", file=sys.stderr, flush=True)
            tf, lf, dom = flowmc_run(args.flowmc, workdir, name, frac, repeats=args.repeats)
            rf = row(name, frac, "flowmc", tf, lf, d_sep, domain, spec["critical"])
            if dom is not None and any(abs(a - b) > 1e-9 for a, b in zip(dom, domain)):
                rf["note"] = f"flowmc reports domain {dom}"
            vrows = vtk_rows(workdir, name, frac, grid, args.repeats)
            ref = next((r for r in vrows if r["time_s"] is not None and r["lines"] >= 2), None)
            if ref is not None:
                rf["ratio"] = tf / ref["time_s"]
                if ref["tool"] != "vtk":
                    rf["note"] = "; ".join(x for x in (rf["note"], f"ratio vs {ref['tool']}") if x)
            rows += [rf] + vrows
            if not args.no_info and abs(frac - 0.02) < 1e-12:
                for tool, kw in (("flowmc+sep", dict(separatrices=True)), ("flowmc-gap0", dict(gap_fill=0.0))):
                    ti, li, _ = flowmc_run(args.flowmc, workdir, name, frac, repeats=args.repeats, **kw)
                    ri = row(name, frac, tool, ti, li, d_sep, domain, spec["critical"])
                    if ref is not None:
                        ri["ratio"] = ti / ref["time_s"]
                    ri["note"] = "info: " + ("separatrices on" if "separatrices" in kw else "gap_fill = 0")
                    rows.append(ri)
    total = time.perf_counter() - t_start

    print(markdown(rows))
    print()
    print(f"VTK rows ran with SeparatingDistance = d_sep·(1−1e-9) (see NUDGE in the script); "
          f"the note gives the run with d_sep exactly.")
    print(f"VTK {vtk.vtkVersion.GetVTKVersion()}, numpy {np.__version__}, {os.cpu_count()} CPUs, "
          f"{N}x{N} grids (the CFD snapshots: their own 401x161), best of {args.repeats}; total {total:.0f} s. flowmc time: placement as it reports (grid already in memory, like VTK's input); "
          f"VTK time: Update() only. Lines: flowmc's JSON lines; VTK's seeds (it emits one polyline per "
          f"direction). Length in world units; d_sep as a fraction of the width (world units in brackets); "
          f"gaps: nearest-line distance ÷ d_sep over probes of spacing d_sep/8, 1.5·d_sep clear of "
          f"critical points.")
    if args.json:
        meta = dict(vtk_version=vtk.vtkVersion.GetVTKVersion(), numpy=np.__version__, grid=[N, N],
                    repeats=args.repeats, cpus=os.cpu_count(), total_s=total, flowmc=str(args.flowmc),
                    vtk_d_sep_factor=NUDGE)
        args.json.write_text(json.dumps(dict(meta=meta, rows=rows), indent=2))
    if tmp:
        tmp.cleanup()


if __name__ == "__main__":
    main()
