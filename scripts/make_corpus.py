#!/usr/bin/env python3
"""Writes tests/corpus/: malformed inputs of every kind flowmc reads, and
tests/corpus/cases.toml, which says for each how `flowmc` is run on it and
what its one-line error must say (tests/it/corpus.rs runs them all: exit 2, one
line naming the file, no panic, no output file left).

The grids start from scripts/make_sample_data.py's double gyre on a small
16 x 8 lattice, written by its own writers, then broken: truncated, garbled,
oversized headers, NaN / Inf / all-zero data. Python 3 standard library only:

    python3 scripts/make_corpus.py
"""

import json
import math
import os
import struct
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import make_sample_data as msd  # noqa: E402

OUT = os.path.join(HERE, "..", "tests", "corpus")
msd.NX, msd.NY = 16, 8
msd.DX = (msd.XMAX - msd.XMIN) / (msd.NX - 1)
msd.DY = (msd.YMAX - msd.YMIN) / (msd.NY - 1)

CASES = []


def case(name, expect, args=None, data=None, text=None, names=None, note=""):
    """One corpus entry: writes the file (bytes or text) and its case."""
    path = os.path.join(OUT, name)
    if data is not None:
        with open(path, "wb") as f:
            f.write(data)
    if text is not None:
        with open(path, "w") as f:
            f.write(text)
    CASES.append({"file": name, "expect": expect, "args": args, "names": names or name, "note": note})


def written(writer, field=None, suffix=""):
    tmp = os.path.join(OUT, ".tmp" + suffix)
    writer(tmp, field if field is not None else msd.nodes())
    with open(tmp, "rb") as f:
        b = f.read()
    os.remove(tmp)
    return b


def good(writer):
    return written(writer)


def with_values(writer, fn):
    return written(writer, [fn(i, uv) for i, uv in enumerate(msd.nodes())])


def replace(b, old, new):
    assert old.encode() in b, old
    return b.replace(old.encode(), new.encode(), 1)


def garble(b, at, n=16):
    b = bytearray(b)
    for k in range(n):
        b[(at + 37 * k) % len(b)] ^= 0x5A
    return bytes(b)


def vtu(points, cells, types, vectors, cell_vectors=None):
    """An ASCII VTK XML UnstructuredGrid (the format's own layout)."""
    fmt = lambda v: " ".join(repr(float(x)) if isinstance(x, float) else str(x) for x in v)
    conn = [i for c in cells for i in c]
    offs, at = [], 0
    for c in cells:
        at += len(c)
        offs.append(at)
    pd = f'<PointData><DataArray type="Float64" Name="U" NumberOfComponents="3" format="ascii">{fmt([x for v in vectors for x in v])}</DataArray></PointData>' if vectors else ""
    cd = f'<CellData><DataArray type="Float64" Name="U" NumberOfComponents="3" format="ascii">{fmt([x for v in cell_vectors for x in v])}</DataArray></CellData>' if cell_vectors else ""
    return (
        '<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian">\n'
        f'<UnstructuredGrid><Piece NumberOfPoints="{len(points)}" NumberOfCells="{len(cells)}">\n'
        f'<Points><DataArray type="Float64" NumberOfComponents="3" format="ascii">{fmt([x for p in points for x in p])}</DataArray></Points>\n'
        f'<Cells><DataArray type="Int64" Name="connectivity" format="ascii">{fmt(conn)}</DataArray>\n'
        f'<DataArray type="Int64" Name="offsets" format="ascii">{fmt(offs)}</DataArray>\n'
        f'<DataArray type="UInt8" Name="types" format="ascii">{fmt(types)}</DataArray></Cells>\n'
        f'{pd}{cd}\n</Piece></UnstructuredGrid>\n</VTKFile>\n'
    )


def quad_mesh(n=4):
    """An n x n lattice of unit quads over [0, n]^2, a rotation field."""
    pts = [(float(i), float(j), 0.0) for j in range(n + 1) for i in range(n + 1)]
    cells = [[j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i]
             for j in range(n) for i in range(n)]
    vecs = [(-(p[1] - n / 2), p[0] - n / 2, 0.0) for p in pts]
    return pts, cells, [9] * len(cells), vecs


def mesh_cases():
    pts, cells, types, vecs = quad_mesh()
    case("mesh_truncated.vtu", "", text=vtu(pts, cells, types, vecs)[:900])
    case("mesh_garbled.vtu", "XML", text=vtu(pts, cells, types, vecs).replace("</Points>", "</Pts>"))
    bad = [c[:] for c in cells]
    bad[3][2] = 99
    case("mesh_connectivity_out_of_range.vtu", "not an index below 25", text=vtu(pts, bad, types, vecs))
    nanp = list(pts)
    nanp[6] = (float("nan"), 1.0, 0.0)
    case("mesh_nan_point.vtu", "not finite", text=vtu(nanp, cells, types, vecs).replace("nan", "NaN"))
    nanv = list(vecs)
    nanv[7] = (float("nan"), 0.0, 0.0)
    case("mesh_nan_vector.vtu", "not finite", text=vtu(pts, cells, types, nanv).replace("nan", "NaN"))
    flat = [(p[0], 0.0, 0.0) for p in pts]
    case("mesh_zero_area.vtu", "zero area", text=vtu(flat, cells, types, vecs))
    case("mesh_covers_nothing.vtu", "no 2D cells", text=vtu(pts, [c[:2] for c in cells], [3] * len(cells), vecs))
    case("mesh_unknown_cell_type.vtu", "VTK cell type 99", text=vtu(pts, cells, [99] + types[1:], vecs))
    case("mesh_all_zero.vtu", "zero everywhere", text=vtu(pts, cells, types, [(0.0, 0.0, 0.0)] * len(pts)))
    case("mesh_no_vectors.vtu", "no vector data", text=vtu(pts, cells, types, None))
    huge = vtu(pts, cells, types, vecs).replace('NumberOfPoints="25"', 'NumberOfPoints="1000000000000"')
    case("mesh_huge_count.vtu", "", text=huge)
    # Tetrahedra: a 3D mesh needs a slice.
    tet_pts = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 1.0, 1.0)]
    case("mesh_3d.vtu", "of 3D cells only", text=vtu(tet_pts, [[0, 1, 2, 3], [1, 2, 3, 4]], [10, 10], [(1.0, 0.0, 0.0)] * 5))
    # The mesh lies in no axis plane.
    tilt = [(p[0], p[1], 0.1 * p[0]) for p in pts]
    case("mesh_not_planar.vtu", "not planar", text=vtu(tilt, cells, types, vecs))
    # Multiblock: a missing block, and an index that names itself (bounded nesting).
    case("mesh_missing_block.vtm", "cannot read", names="no_such_block.vtu",
         text='<?xml version="1.0"?>\n<VTKFile type="vtkMultiBlockDataSet" version="1.0">\n<vtkMultiBlockDataSet>\n'
              '<DataSet index="0" file="no_such_block.vtu"/>\n</vtkMultiBlockDataSet>\n</VTKFile>\n')
    case("mesh_self.vtm", "nest more than 8 deep",
         text='<?xml version="1.0"?>\n<VTKFile type="vtkMultiBlockDataSet" version="1.0">\n<vtkMultiBlockDataSet>\n'
              '<DataSet index="0" file="mesh_self.vtm"/>\n</vtkMultiBlockDataSet>\n</VTKFile>\n')
    # Rectilinear coordinates that turn back.
    case("mesh_rectilinear_not_monotonic.vtr", "not strictly increasing",
         text='<?xml version="1.0"?>\n<VTKFile type="RectilinearGrid" version="1.0">\n<RectilinearGrid WholeExtent="0 2 0 1 0 0">\n'
              '<Piece Extent="0 2 0 1 0 0"><Coordinates>'
              '<DataArray type="Float64" format="ascii">0 2 1</DataArray>'
              '<DataArray type="Float64" format="ascii">0 1</DataArray>'
              '<DataArray type="Float64" format="ascii">0</DataArray></Coordinates>'
              '<PointData><DataArray type="Float64" Name="U" NumberOfComponents="2" format="ascii">1 0 1 0 1 0 1 0 1 0 1 0</DataArray></PointData>'
              '</Piece></RectilinearGrid>\n</VTKFile>\n')
    # Legacy UNSTRUCTURED_GRID: a cell past the points, and CELL_TYPES missing.
    leg = ("# vtk DataFile Version 4.2\nbad mesh\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 4 float\n"
           "0 0 0 1 0 0 1 1 0 0 1 0\nCELLS 1 5\n4 0 1 2 {last}\nCELL_TYPES 1\n9\n"
           "POINT_DATA 4\nVECTORS U float\n1 0 0 1 0 0 1 0 0 1 0 0\n")
    case("mesh_legacy_connectivity.vtk", "past the 4 points", text=leg.format(last=7))
    case("mesh_legacy_truncated.vtk", "", text=leg.format(last=3)[:110])


def netcdf_cases():
    """From the files of scripts/make_netcdf_data.py (written by netCDF4-python)."""
    data = os.path.join(HERE, "..", "tests", "data", "netcdf")
    with open(os.path.join(data, "ocean_nc4.nc"), "rb") as f:
        nc4 = f.read()
    with open(os.path.join(data, "classic_cdf1.nc"), "rb") as f:
        cdf = f.read()
    case("nc_truncated.nc", "", data=nc4[: len(nc4) // 2])
    case("nc_garbage.nc", "not a readable NetCDF file", data=b"CDF\x01" + bytes(range(256)) * 4)
    case("nc_classic_truncated.nc", "", data=cdf[: len(cdf) - 100])
    # The classic file with its variable u renamed a: no velocity pair.
    renamed = cdf.replace(b"\x00\x00\x00\x01u\x00\x00\x00", b"\x00\x00\x00\x01a\x00\x00\x00", 1)
    assert renamed != cdf
    case("nc_no_velocity.nc", "no velocity variables", data=renamed)


def main():
    os.makedirs(OUT, exist_ok=True)
    for f in os.listdir(OUT):
        os.remove(os.path.join(OUT, f))
    nan = lambda i, uv: (float("nan"), uv[1]) if i == 5 else uv  # noqa: E731
    inf = lambda i, uv: (float("inf"), uv[1]) if i == 9 else uv  # noqa: E731
    zero = lambda i, uv: (0.0, 0.0)  # noqa: E731

    # NumPy .npy
    npy = good(msd.write_npy)
    case("npy_truncated.npy", "", data=npy[: len(npy) // 2])
    case("npy_bad_magic.npy", "", data=b"\x93NUMPX" + npy[6:])
    case("npy_huge_shape.npy", "", data=replace(npy, "(8, 16, 2)", "(1000000, 1000000, 2)"))
    case("npy_complex.npy", "", data=replace(npy, "'<f4'", "'<c8'"))
    case("npy_zero_shape.npy", "", data=replace(npy, "(8, 16, 2)", "(0, 0, 2)   "))
    case("npy_nan.npy", "NaN", data=with_values(msd.write_npy, nan))
    case("npy_inf.npy", "", data=with_values(msd.write_npy, inf))
    case("npy_all_zero.npy", "zero", data=with_values(msd.write_npy, zero))
    case("npy_garbled_header.npy", "", data=garble(npy, 12, 8))

    # VTK legacy
    vtk = good(msd.write_vtk)
    case("vtk_truncated.vtk", "", data=vtk[: len(vtk) * 2 // 3])
    case("vtk_garbled.vtk", "", data=garble(vtk, 40, 6))
    case("vtk_huge_dims.vtk", "", data=replace(vtk, "DIMENSIONS 16 8 1", "DIMENSIONS 1000000 1000000 1"))
    case("vtk_zero_dims.vtk", "", data=replace(vtk, "DIMENSIONS 16 8 1", "DIMENSIONS 0 0 1"))
    case("vtk_nan.vtk", "NaN", data=with_values(msd.write_vtk, nan))
    case("vtk_all_zero.vtk", "zero", data=with_values(msd.write_vtk, zero))
    case("vtk_not_vtk.vtk", "", text="hello, I am not a VTK file\n")

    # VTK XML ImageData
    vti = good(msd.write_vti)
    case("vti_truncated.vti", "", data=vti[: len(vti) // 3])
    case("vti_not_xml.vti", "", data=b"\x00\x01binary junk" + vti[200:400])
    case("vti_huge_extent.vti", "", data=vti.replace(b"0 15 0 7 0 0", b"0 999999 0 999999 0 0"))
    case("vti_garbled_xml.vti", "", data=replace(vti, '<PointData>', '<PointData'))
    case("vti_inf.vti", "", data=with_values(msd.write_vti, inf))
    case("vti_all_zero.vti", "zero", data=with_values(msd.write_vti, zero))

    # AmiraMesh
    am = good(msd.write_am)
    case("am_truncated.am", "", data=am[: len(am) - 200])
    case("am_bad_header.am", "", data=replace(am, "# AmiraMesh", "# AmiraMush"))
    case("am_huge_lattice.am", "", data=replace(am, "define Lattice 16 8", "define Lattice 1000000 1000000"))
    case("am_zero_lattice.am", "", data=replace(am, "define Lattice 16 8", "define Lattice 0 0"))
    case("am_nan.am", "NaN", data=with_values(msd.write_am, nan))
    case("am_all_zero.am", "zero", data=with_values(msd.write_am, zero))
    # A 2 x 1e9 bounding box at d_sep 0.02 of its width asks for ~1e13 steps.
    case("am_tall_bbox.am", "integration steps", data=replace(am, "BoundingBox 0.0 2.0 0.0 1.0", "BoundingBox 0.0 2.0 0.0 1e9"))

    # NRRD
    nrrd = good(msd.write_nrrd)
    case("nrrd_truncated.nrrd", "", data=nrrd[: len(nrrd) - 40])
    case("nrrd_huge_sizes.nrrd", "", data=replace(nrrd, "sizes: 2 16 8", "sizes: 2 1000000 1000000"))
    case("nrrd_bad_encoding.nrrd", "", data=replace(nrrd, "encoding: gzip", "encoding: rot13"))
    case("nrrd_bad_magic.nrrd", "", data=replace(nrrd, "NRRD0004", "NRRX0004"))
    case(
        "nrrd_missing_data.nhdr",
        "",
        text="NRRD0004\ntype: float\ndimension: 3\nsizes: 2 16 8\nencoding: raw\nendian: little\n"
        "data file: no_such_file.raw\n\n",
        names="no_such_file.raw",
    )

    # Scene files
    sc = "[field]\nanalytic = \"center_saddle\"\n"
    case("scene_unknown_field_key.toml", "unknown key 'strenght'", text=sc + "strenght = 2\n")
    case("scene_unknown_analytic.toml", "no_such_field", text="[field]\nanalytic = \"no_such_field\"\n")
    case("scene_unknown_section.toml", "unknown field `rendr`", text=sc + "[rendr]\nspp = 4\n")
    case("scene_unknown_streamlines_key.toml", "unknown field `dsep`", text=sc + "[streamlines]\ndsep = 0.1\n")
    case("scene_unknown_render_key.toml", "unknown field `sp`", text=sc + "[render]\nsp = 4\n")
    case("scene_unknown_wos_key.toml", "unknown field `epsilom`", text=sc + "[wos]\nepsilom = 0.1\n")
    case("scene_unknown_pt_key.toml", "unknown field `albedo`", text=sc + "[pt]\nalbedo = 0.1\n")
    case("scene_unknown_lic_key.toml", "unknown field `lenght`", text=sc + "[lic]\nlenght = 10\n")
    case("scene_mistyped_spp.toml", '(spp = "many")', text=sc + "[render]\nspp = \"many\"\n")
    case("scene_mistyped_pt.toml", '(alpha = "rough")', text=sc + "[pt]\nalpha = \"rough\"\n")
    case("scene_size_zero.toml", "size", text=sc + "[render]\nsize = [0, 0]\n", args=["render", "{file}", "-o", "{out}"])
    case("scene_spp_zero.toml", "spp = 0", text=sc + "[render]\nspp = 0\nmethod = \"wos\"\n", args=["render", "{file}", "-o", "{out}"])
    case("scene_size_huge.toml", "size", text=sc + "[render]\nsize = [100000, 100000]\n", args=["render", "{file}", "-o", "{out}"])
    case("scene_toml_syntax.toml", "line 3", text=sc + "[render\n")
    case("scene_bad_colormap.toml", "unknown colormap 'jet'", text=sc + "[render]\ncolor = \"speed\"\ncolormap = \"jet\"\n")
    case("scene_bad_color_range.toml", "color_range", text=sc + "[render]\ncolor = \"speed\"\ncolor_range = [2, 1]\n")
    case("scene_color_range_nan.toml", "color_range", text=sc + "[render]\ncolor = \"speed\"\ncolor_range = [nan, 1]\n")
    case("scene_bad_seeds.toml", "seeds[0]", text=sc + "[streamlines]\nseeds = [[0.1]]\n")
    case("scene_seeds_outside.toml", "outside the domain", text=sc + "[streamlines]\nseeds = [[100.0, 0.0]]\n")
    case("scene_bad_periodic.toml", "[field] periodic: expected", text=sc + "periodic = \"yes\"\n")
    case(
        "scene_periodic_cut.toml",
        "does not repeat along x",
        text='[field]\nexpr = ["sin(x)", "cos(y)"]\ndomain = [0, 0, 5, 6.283185307179586]\nperiodic = [true, false]\n',
    )
    case("scene_colorbar_no_color.toml", "--color speed|vorticity", text=sc + "[render]\ncolorbar = \"append\"\n")
    case("scene_missing_data.toml", "no_such_grid.npy", text="[field]\nfile = \"no_such_grid.npy\"\n", names="no_such_grid.npy")
    case("scene_nan_expr.toml", "", text="[field]\nexpr = [\"0/0\", \"y\"]\ndomain = [0, 0, 1, 1]\n")
    case("scene_zero_expr.toml", "zero", text="[field]\nexpr = [\"0\", \"0\"]\ndomain = [0, 0, 1, 1]\n")
    case("scene_bad_domain.toml", "domain", text=sc + "domain = [1, 0, 0, 1]\n")

    # Streamline files (lines.json) for wos
    scene = os.path.join("..", "..", "scenes", "default.toml")
    lines_args = ["render", scene, "--method", "wos", "--size", "16x16", "--spp", "1", "--lines", "{file}", "-o", "{out}"]
    base = {"domain": [0, 0, 1, 1], "lines": [{"points": [[0.1, 0.5], [0.9, 0.5]], "g_left": 0.2, "g_right": 0.8}]}

    def lines(name, expect, doc=None, text=None):
        case(name, expect, args=lines_args, text=text if text is not None else json.dumps(doc))

    d = json.loads(json.dumps(base))
    d["lines"][0]["g_left"] = 1.5
    lines("lines_gray_out_of_range.json", "g_left", d)
    d = json.loads(json.dumps(base))
    d["lines"][0]["points"] = [[0.5, 0.5]]
    lines("lines_one_point.json", "point", d)
    lines("lines_none.json", "no lines: wos needs", {"domain": [0, 0, 1, 1], "lines": []})
    d = json.loads(json.dumps(base))
    d["lines"][0]["points"] = [[5, 5], [6, 6]]
    lines("lines_outside.json", "outside", d)
    lines("lines_not_json.json", "", text="this is not JSON")
    lines("lines_truncated.json", "", text=json.dumps(base)[:40])
    d = json.loads(json.dumps(base))
    d["lines"][0]["points"] = [[0.1, "NaN"], [0.9, 0.5]]
    lines("lines_bad_point.json", "", d)

    # Missing inputs and unwritable outputs.
    CASES.append({"file": "no_such_scene.toml", "expect": "cannot read", "args": None, "names": "no_such_scene.toml", "note": ""})
    CASES.append({"file": "no_such_grid.vti", "expect": "cannot read", "args": None, "names": "no_such_grid.vti", "note": ""})
    case(
        "unwritable_output.toml",
        "cannot write",
        text=sc,
        args=["render", "{file}", "--method", "lines", "-o", "/proc/flowmc-no-such-dir/out.png"],
        names="/proc/flowmc-no-such-dir/out.png",
    )
    case("bad_output_format.toml", "unsupported output format", text=sc, args=["render", "{file}", "-o", "{out}.jpg"], names="out.png.jpg")

    # Checkpoints: the file is the sidecar, put next to the output before a --resume.
    ck_args = ["render", "{scene}", "--method", "wos", "--size", "16x16", "--spp", "2", "--resume", "-o", "{out}"]
    case("checkpoint_garbage.ckpt.json", "corrupt checkpoint sidecar", text="{\"format\": 1, \"flowmc_vers", args=ck_args, names="out.png.ckpt.json", note="checkpoint")
    side = {
        "format": 1, "flowmc_version": "0.0.1", "scene_hash": "0000000000000000", "scene": "x.toml", "method": "wos",
        "seed": 1, "size": [16, 16], "spp_done": 4, "device": "d", "driver": "d", "backend": "bvh",
        "data": "out.png.ckpt.a", "data_checksum": "0000000000000000", "written_unix_s": 0,
    }
    case("checkpoint_other_version.ckpt.json", "written by flowmc 0.0.1", text=json.dumps(side), args=ck_args, names="out.png.ckpt.json", note="checkpoint")
    # This flowmc's version (the seed is what is wrong here): rerun this
    # script when Cargo.toml's version changes.
    with open(os.path.join(HERE, "..", "Cargo.toml")) as f:
        side["flowmc_version"] = next(l.split('"')[1] for l in f if l.startswith("version"))
    side["seed"] = 7
    case("checkpoint_other_seed.ckpt.json", "seed 7, this job's seed is 1", text=json.dumps(side), args=ck_args, names="out.png.ckpt.json", note="checkpoint")

    mesh_cases()
    netcdf_cases()

    # A manifest with bad jobs among good ones: the good job renders.
    case(
        "manifest_bad_jobs.toml",
        "",
        args=["batch", "{file}", "-q", "--summary", "{out}.json"],
        text="[[job]]\nscene = \"../../scenes/default.toml\"\noutput = \"{OUT}/good.png\"\nmethod = \"lines\"\nsize = [32, 32]\n\n"
        "[[job]]\nscene = \"no_such_scene.toml\"\noutput = \"{OUT}/bad.png\"\n\n"
        "[[job]]\nscene = \"../../scenes/default.toml\"\noutput = \"{OUT}/typo.png\"\nmehtod = \"wos\"\n",
        note="batch",
    )

    with open(os.path.join(OUT, "cases.toml"), "w") as f:
        f.write("# Written by scripts/make_corpus.py: what tests/it/corpus.rs runs on each file.\n")
        f.write("# args: {file} is the corpus file, {out} an output in a fresh folder (default: a lines render).\n")
        f.write("# expect: a part of the one-line error (besides the file's name, in `names`).\n\n")
        for c in CASES:
            f.write("[[case]]\n")
            f.write(f"file = {json.dumps(c['file'])}\n")
            f.write(f"names = {json.dumps(c['names'])}\n")
            f.write(f"expect = {json.dumps(c['expect'])}\n")
            if c["args"]:
                f.write(f"args = {json.dumps(c['args'])}\n")
            if c["note"]:
                f.write(f"kind = {json.dumps(c['note'])}\n")
            f.write("\n")
    print(f"{os.path.normpath(OUT)}: {len(CASES)} cases")


if __name__ == "__main__":
    main()
