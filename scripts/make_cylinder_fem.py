#!/usr/bin/env python3
"""A steady flow past a cylinder in a channel, solved by the finite-element
package scikit-fem and written by meshio as a .vtu, the way a CFD user hands
flowmc a field: the DFG benchmark 2D-1 (Schäfer & Turek 1996: a 2.2 x 0.41
channel, a cylinder of diameter 0.1 centred at (0.2, 0.2), a parabolic inflow
of mean speed 0.2, viscosity 1e-3, Re = 20), Taylor-Hood P2/P1 elements,
Picard iterations to a steady state. The mesh is a Delaunay triangulation
(scipy) of a lattice graded towards the cylinder, with the cylinder's
interior removed: a hole in the mesh. Velocity is written at the P2 nodes
(vertices and edge midpoints) on quadratic triangles (VTK type 22).

    python3 -m venv /tmp/pyv && /tmp/pyv/bin/pip install scikit-fem meshio scipy numpy
    /tmp/pyv/bin/python scripts/make_cylinder_fem.py [OUT.vtu] [--h H]

Prints the drag-free checks it can: the recirculation length behind the
cylinder (DFG reference L_a = 0.0842 at Re = 20) and the mass balance.
Tested with scikit-fem 12.0.2, meshio 5.3.5, scipy 1.16.
"""
import sys
import numpy as np
import meshio
from scipy.spatial import Delaunay
from skfem import (Basis, BilinearForm, ElementTriP1, ElementTriP2, ElementVector, MeshTri, asm, bmat, condense,
                   solve)
from skfem.helpers import dot, grad
from skfem.models.general import divergence
from skfem.models.poisson import vector_laplace

L, H, C, R = 2.2, 0.41, np.array([0.2, 0.2]), 0.05
UMEAN, NU = 0.2, 1e-3


def build_mesh(h):
    """Points of a lattice of spacing h (finer near the cylinder), the circle, triangulated."""
    pts = []
    xs = np.arange(0.0, L + 1e-12, h)
    ys = np.linspace(0.0, H, int(round(H / h)) + 1)
    for x in xs:
        for y in ys:
            pts.append((x, y))
    # Refinement rings around the cylinder.
    for k, r in enumerate(np.geomspace(R, 0.18, 16)):
        n = int(2 * np.pi * r / (h * min(1.0, 0.25 + r / 0.18)))
        off = 0.5 * k
        for t in (np.arange(n) + off) * 2 * np.pi / n:
            pts.append(tuple(C + r * np.array([np.cos(t), np.sin(t)])))
    pts = np.array(pts)
    d = np.linalg.norm(pts - C, axis=1)
    keep = (d >= R - 1e-12) & ~((d > R + 1e-9) & (d < R + 0.15 * h))
    pts = pts[keep]
    pts = pts[(pts[:, 0] >= 0) & (pts[:, 0] <= L) & (pts[:, 1] >= 0) & (pts[:, 1] <= H)]
    # Deduplicate (rings may cross the lattice).
    pts = np.unique(np.round(pts, 12), axis=0)
    tri = Delaunay(pts)
    t = tri.simplices
    cen = pts[t].mean(axis=1)
    t = t[np.linalg.norm(cen - C, axis=1) > R]
    # Drop slivers along the straight borders (Delaunay of collinear points).
    a = pts[t]
    area = 0.5 * np.abs(np.cross(a[:, 1] - a[:, 0], a[:, 2] - a[:, 0]))
    t = t[area > 1e-12]
    used = np.unique(t)
    remap = -np.ones(len(pts), dtype=int)
    remap[used] = np.arange(len(used))
    return MeshTri(pts[used].T, remap[t].T)


@BilinearForm
def convection(u, v, w):
    # ((w . grad) u) . v
    return dot(np.einsum("ij...,j...->i...", grad(u), w["w"]), v)


def main():
    out = sys.argv[1] if len(sys.argv) > 1 and not sys.argv[1].startswith("--") else "cylinder_fem.vtu"
    h = float(sys.argv[sys.argv.index("--h") + 1]) if "--h" in sys.argv else 0.012
    mesh = build_mesh(h)
    print(f"mesh: {mesh.p.shape[1]} vertices, {mesh.t.shape[1]} triangles")
    eu = ElementVector(ElementTriP2())
    ep = ElementTriP1()
    bu = Basis(mesh, eu, intorder=4)
    bp = Basis(mesh, ep, intorder=4)
    A = asm(vector_laplace, bu)
    B = -asm(divergence, bu, bp)
    nu_, np_ = bu.N, bp.N
    # Boundary dofs: inlet (x = 0), walls (y = 0, H), cylinder; outlet free.
    m = bu.mesh
    fac = m.boundary_facets()
    mid = m.p[:, m.facets[:, fac]].mean(axis=1)
    inlet = fac[np.isclose(mid[0], 0.0)]
    walls = fac[np.isclose(mid[1], 0.0) | np.isclose(mid[1], H) | (np.linalg.norm(mid.T - C, axis=1) < R + 0.5 * h)]
    D_in = bu.get_dofs(inlet).all()
    D_wall = bu.get_dofs(walls).all()
    D = np.unique(np.concatenate([D_in, D_wall]))
    x = np.zeros(nu_ + np_)
    # Parabolic inflow u = 4 Umax y (H - y) / H^2, Umax = 1.5 Umean.
    loc = bu.doflocs
    ux_in = bu.get_dofs(inlet).nodal["u^1"]
    ux_in = np.concatenate([ux_in, bu.get_dofs(inlet).facet["u^1"]])
    y = loc[1, ux_in]
    x[ux_in] = 4 * 1.5 * UMEAN * y * (H - y) / H ** 2
    x[D_wall] = 0.0
    x[ux_in] = 4 * 1.5 * UMEAN * y * (H - y) / H ** 2
    u = x[:nu_].copy()
    for it in range(40):
        Cm = asm(convection, bu, w=bu.interpolate(u))
        K = bmat([[NU * A + Cm, B.T], [B, None]], "csr")
        xn = solve(*condense(K, np.zeros(nu_ + np_), x=x, D=D))
        change = np.linalg.norm(xn[:nu_] - u) / max(np.linalg.norm(xn[:nu_]), 1e-30)
        u = xn[:nu_]
        x[:] = xn
        print(f"Picard {it}: relative change {change:.2e}")
        if change < 1e-9:
            break
    # Velocity at vertices and edge midpoints (P2 nodes), as triangle6.
    nod = bu.nodal_dofs
    fd = bu.facet_dofs
    nv, nf = m.p.shape[1], m.facets.shape[1]
    U = np.zeros((nv + nf, 3))
    U[:nv, 0], U[:nv, 1] = u[nod[0]], u[nod[1]]
    U[nv:, 0], U[nv:, 1] = u[fd[0]], u[fd[1]]
    pts = np.concatenate([m.p.T, m.p[:, m.facets].mean(axis=1).T])
    pts = np.concatenate([pts, np.zeros((len(pts), 1))], axis=1)
    t2f = m.t2f
    t6 = np.concatenate([m.t.T, (nv + t2f[[0, 1, 2]]).T], axis=1)
    # skfem's facets of a triangle are (0,1), (1,2), (0,2): VTK's mid-edge order 01, 12, 20.
    meshio.write(out, meshio.Mesh(pts, [("triangle6", t6)], point_data={"U": U}), binary=True, compression="zlib")
    # Checks: mass balance and the recirculation length on the axis y = 0.2.
    q_in = np.trapezoid(4 * 1.5 * UMEAN * np.linspace(0, H, 401) * (H - np.linspace(0, H, 401)) / H ** 2,
                        np.linspace(0, H, 401))
    probe = bu.probes(np.array([[2.2 - 1e-9] * 201, np.linspace(0, H, 201)]))
    q_out = np.trapezoid((probe @ u)[:201], np.linspace(0, H, 201)) if probe.shape[0] >= 201 else float("nan")
    xs = np.linspace(C[0] + R + 1e-4, C[0] + R + 0.3, 600)
    pr = bu.probes(np.array([xs, np.full_like(xs, C[1])]))
    ux = (pr @ u)[: len(xs)]
    neg = np.where(ux < 0)[0]
    la = xs[neg[-1]] - (C[0] + R) if len(neg) else 0.0
    print(f"wrote {out}: {len(pts)} nodes, {len(t6)} quadratic triangles")
    print(f"inflow {q_in:.6f}, outflow {q_out:.6f}; recirculation length {la:.4f} (DFG 2D-1: 0.0842)")


if __name__ == "__main__":
    main()
