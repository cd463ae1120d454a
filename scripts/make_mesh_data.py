#!/usr/bin/env python3
"""Writes tests/data/mesh/: small mesh files written by the tools users have
(meshio and VTK's own XML writers, both from PyPI), read back by
tests/it/mesh.rs. Every file carries the same linear field

    U = (x + 2y + 0.5, 3x - y, 0)      (point data "U")

which both barycentric (triangles) and bilinear (quads) interpolation
reproduce exactly, so the test can compare samples with the formula. A
second array "vorticity-like" (3 components) is there so that picking by
name is needed where a file has two vector arrays. Cell data files carry
the constant (1, -2, 0) per cell.

    python3 -m venv /tmp/pyv && /tmp/pyv/bin/pip install meshio vtk numpy
    /tmp/pyv/bin/python scripts/make_mesh_data.py

Tested with meshio 5.3.5 and VTK 9.7.2.
"""
import os
import numpy as np
import meshio
import vtk
from vtk.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray

OUT = os.path.join(os.path.dirname(__file__), "..", "tests", "data", "mesh")


def field(p):
    x, y = p[:, 0], p[:, 1]
    return np.stack([x + 2 * y + 0.5, 3 * x - y, 0 * x], axis=1)


def lattice(nx, ny, x0=-1.0, x1=2.0, y0=0.5, y1=2.5, jitter=0.2):
    """A jittered nx x ny lattice: points and quad connectivity."""
    xs = np.linspace(x0, x1, nx)
    ys = np.linspace(y0, y1, ny)
    X, Y = np.meshgrid(xs, ys)
    rng = np.random.default_rng(7)
    hx, hy = (x1 - x0) / (nx - 1), (y1 - y0) / (ny - 1)
    J = rng.uniform(-jitter, jitter, size=(ny, nx, 2))
    J[0, :, :] = J[-1, :, :] = J[:, 0, :] = J[:, -1, :] = 0
    X = X + J[..., 0] * hx
    Y = Y + J[..., 1] * hy
    pts = np.stack([X.ravel(), Y.ravel(), np.zeros(nx * ny)], axis=1)
    quads = []
    for j in range(ny - 1):
        for i in range(nx - 1):
            a = j * nx + i
            quads.append([a, a + 1, a + nx + 1, a + nx])
    return pts, np.array(quads)


def meshio_files():
    pts, quads = lattice(9, 7)
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    U = field(pts)
    W = np.stack([pts[:, 1], -pts[:, 0], np.ones(len(pts))], axis=1)
    tri = meshio.Mesh(pts, [("triangle", tris)], point_data={"U": U})
    meshio.write(os.path.join(OUT, "meshio_tri_ascii.vtu"), tri, binary=False)
    meshio.write(os.path.join(OUT, "meshio_tri_zlib.vtu"), tri, binary=True, compression="zlib")
    meshio.write(os.path.join(OUT, "meshio_tri_raw.vtu"), tri, binary=True, compression=None)
    # Mixed triangles and quads, two vector arrays.
    half = len(quads) // 2
    mixed = meshio.Mesh(
        pts,
        [("quad", quads[:half]), ("triangle", tris[half:len(quads)]), ("triangle", tris[len(quads) + half :])],
        point_data={"U": U, "W": W},
    )
    meshio.write(os.path.join(OUT, "meshio_mixed_two_arrays.vtu"), mixed, binary=True)
    # Quadratic triangles (mid-edge nodes), as P2 finite elements are written.
    edges = {}
    p2 = list(pts)
    t6 = []
    for t in tris:
        mids = []
        for a, b in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])]:
            key = (min(a, b), max(a, b))
            if key not in edges:
                edges[key] = len(p2)
                p2.append(0.5 * (pts[a] + pts[b]))
            mids.append(edges[key])
        t6.append(list(t) + mids)
    p2 = np.array(p2)
    quad6 = meshio.Mesh(p2, [("triangle6", np.array(t6))], point_data={"U": field(p2)})
    meshio.write(os.path.join(OUT, "meshio_triangle6.vtu"), quad6, binary=True)
    # Cell data only: a constant.
    cd = meshio.Mesh(pts, [("quad", quads)], cell_data={"U": [np.tile([1.0, -2.0, 0.0], (len(quads), 1))]})
    meshio.write(os.path.join(OUT, "meshio_quad_cell_data.vtu"), cd, binary=False)
    # Legacy .vtk from meshio (format 5.1, OFFSETS/CONNECTIVITY), ascii and binary.
    meshio.write(os.path.join(OUT, "meshio_tri_legacy_ascii.vtk"), tri, binary=False)
    meshio.write(os.path.join(OUT, "meshio_mixed_legacy_binary.vtk"), mixed, binary=True)
    # A mesh with a hole: the quads of the middle cell left out.
    keep = [k for k in range(len(quads)) if k != 3 * 8 + 4]
    hole = meshio.Mesh(pts, [("quad", quads[keep])], point_data={"U": U})
    meshio.write(os.path.join(OUT, "meshio_hole.vtu"), hole, binary=True)


def vtk_points(pts):
    p = vtk.vtkPoints()
    p.SetData(numpy_to_vtk(np.ascontiguousarray(pts, dtype=np.float64), deep=True))
    return p


def vtk_array(name, a):
    arr = numpy_to_vtk(np.ascontiguousarray(a, dtype=np.float32), deep=True)
    arr.SetName(name)
    return arr


def write_xml(writer, data, name, mode, compress=False, header64=False):
    writer.SetFileName(os.path.join(OUT, name))
    writer.SetInputData(data)
    {"ascii": writer.SetDataModeToAscii, "binary": writer.SetDataModeToBinary,
     "appended": writer.SetDataModeToAppended}[mode]()
    if mode == "appended":
        writer.SetEncodeAppendedData(False)
    if compress:
        writer.SetCompressorTypeToZLib()
    else:
        writer.SetCompressorTypeToNone()
    if header64:
        writer.SetHeaderTypeToUInt64()
    assert writer.Write() == 1, name


def legacy(writer, data, name, binary, version=None):
    writer.SetFileName(os.path.join(OUT, name))
    writer.SetInputData(data)
    if binary:
        writer.SetFileTypeToBinary()
    else:
        writer.SetFileTypeToASCII()
    if version is not None:
        writer.SetFileVersion(version)
    assert writer.Write() == 1, name


def vtk_files():
    pts, quads = lattice(9, 7)
    ug = vtk.vtkUnstructuredGrid()
    ug.SetPoints(vtk_points(pts))
    ca = vtk.vtkCellArray()
    for q in quads:
        ca.InsertNextCell(4, [int(i) for i in q])
    ug.SetCells(vtk.VTK_QUAD, ca)
    ug.GetPointData().AddArray(vtk_array("U", field(pts)))
    ug.GetPointData().SetActiveVectors("U")
    for mode, comp, h64, name in [
        ("ascii", False, False, "vtk_quad_ascii.vtu"),
        ("binary", True, False, "vtk_quad_binary_zlib.vtu"),
        ("appended", False, True, "vtk_quad_appended_raw64.vtu"),
        ("appended", True, False, "vtk_quad_appended_zlib.vtu"),
    ]:
        write_xml(vtk.vtkXMLUnstructuredGridWriter(), ug, name, mode, comp, h64)
    # Legacy writers: classic CELLS (4.2) and OFFSETS/CONNECTIVITY (5.1).
    legacy(vtk.vtkUnstructuredGridWriter(), ug, "vtk_quad_legacy42_binary.vtk", True, 42)
    legacy(vtk.vtkUnstructuredGridWriter(), ug, "vtk_quad_legacy51_ascii.vtk", False)
    # A stretched rectilinear grid (geometric spacing, as near a wall).
    xs = -1.0 + 3.0 * (1.15 ** np.arange(12) - 1) / (1.15 ** 11 - 1)
    ys = np.array([0.5, 0.55, 0.65, 0.9, 1.4, 2.5])
    rg = vtk.vtkRectilinearGrid()
    rg.SetDimensions(len(xs), len(ys), 1)
    rg.SetXCoordinates(numpy_to_vtk(xs))
    rg.SetYCoordinates(numpy_to_vtk(ys))
    rg.SetZCoordinates(numpy_to_vtk(np.array([0.0])))
    X, Y = np.meshgrid(xs, ys)
    rp = np.stack([X.ravel(), Y.ravel(), 0 * X.ravel()], axis=1)
    rg.GetPointData().AddArray(vtk_array("U", field(rp)))
    write_xml(vtk.vtkXMLRectilinearGridWriter(), rg, "vtk_stretched.vtr", "appended", True)
    legacy(vtk.vtkRectilinearGridWriter(), rg, "vtk_stretched_legacy.vtk", True)
    # A curvilinear (polar) grid: an annulus sector.
    nr, nt = 6, 14
    r = np.linspace(1.0, 2.0, nr)
    t = np.linspace(0.1, 2.6, nt)
    T, R = np.meshgrid(t, r)
    cp = np.stack([(R * np.cos(T)).ravel(), (R * np.sin(T)).ravel(), np.zeros(nr * nt)], axis=1)
    sg = vtk.vtkStructuredGrid()
    sg.SetDimensions(nt, nr, 1)
    sg.SetPoints(vtk_points(cp))
    sg.GetPointData().AddArray(vtk_array("U", field(cp)))
    write_xml(vtk.vtkXMLStructuredGridWriter(), sg, "vtk_annulus.vts", "binary", False)
    legacy(vtk.vtkStructuredGridWriter(), sg, "vtk_annulus_legacy.vtk", False, 42)
    # Multiblock: the left and right halves of the quad mesh as two blocks.
    mb = vtk.vtkMultiBlockDataSet()
    for b, sel in enumerate([quads[:, 0] % 9 < 4, quads[:, 0] % 9 >= 4]):
        g = vtk.vtkUnstructuredGrid()
        g.SetPoints(vtk_points(pts))
        ca = vtk.vtkCellArray()
        for q in quads[sel]:
            ca.InsertNextCell(4, [int(i) for i in q])
        g.SetCells(vtk.VTK_QUAD, ca)
        g.GetPointData().AddArray(vtk_array("U", field(pts)))
        mb.SetBlock(b, g)
    w = vtk.vtkXMLMultiBlockDataWriter()
    w.SetFileName(os.path.join(OUT, "vtk_blocks.vtm"))
    w.SetInputData(mb)
    w.SetDataModeToBinary()
    assert w.Write() == 1
    # PolyData polygons, big-endian.
    pd = vtk.vtkPolyData()
    pd.SetPoints(vtk_points(pts))
    polys = vtk.vtkCellArray()
    for q in quads:
        polys.InsertNextCell(4, [int(i) for i in q])
    pd.SetPolys(polys)
    pd.GetPointData().AddArray(vtk_array("U", field(pts)))
    w = vtk.vtkXMLPolyDataWriter()
    w.SetByteOrderToBigEndian()
    write_xml(w, pd, "vtk_polys_bigendian.vtp", "appended", False)
    legacy(vtk.vtkPolyDataWriter(), pd, "vtk_polys_legacy.vtk", True)
    # One cell thick: hexahedra between z = 0 and z = 0.1 (OpenFOAM's 2D cases).
    hp = np.concatenate([pts, pts + [0, 0, 0.1]])
    hx = vtk.vtkUnstructuredGrid()
    hx.SetPoints(vtk_points(hp))
    ca = vtk.vtkCellArray()
    n = len(pts)
    for q in quads:
        ca.InsertNextCell(8, [int(i) for i in q] + [int(i) + n for i in q])
    hx.SetCells(vtk.VTK_HEXAHEDRON, ca)
    hx.GetPointData().AddArray(vtk_array("U", field(hp)))
    write_xml(vtk.vtkXMLUnstructuredGridWriter(), hx, "vtk_hex_one_layer.vtu", "binary", True)


if __name__ == "__main__":
    os.makedirs(OUT, exist_ok=True)
    meshio_files()
    vtk_files()
    for f in sorted(os.listdir(OUT)):
        print(f, os.path.getsize(os.path.join(OUT, f)))
