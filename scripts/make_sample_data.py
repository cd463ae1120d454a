#!/usr/bin/env python3
"""Writes the sample grid files in scenes/data/: one analytic field, the
"double gyre" at t = 0 on [0, 2] x [0, 1] (Shadden et al. 2005),

    u = -pi A sin(pi x) cos(pi y),   v = pi A cos(pi x) sin(pi y),   A = 0.1,

sampled at 128 x 64 nodes (node (0, 0) at (0, 0), node (127, 63) at (2, 1)),
in each format flowmc loads:

    double_gyre.vtk   VTK legacy, STRUCTURED_POINTS, BINARY (big-endian), VECTORS float
    double_gyre.vti   VTK XML ImageData, appended raw, little-endian, UInt32 header
    double_gyre.am    AmiraMesh BINARY-LITTLE-ENDIAN 2.1, float[2]
    double_gyre.npy   NumPy (64, 128, 2) little-endian float32, row 0 at y = 0
    double_gyre.nrrd  NRRD, gzip, little-endian, space directions / space origin

tests/it/loaders.rs checks that all five load to the same grid. Python 3
standard library only (struct, zlib, gzip), so it runs anywhere:

    python3 scripts/make_sample_data.py [output-dir]
"""

import gzip
import math
import os
import struct
import sys

NX, NY = 128, 64
XMIN, XMAX, YMIN, YMAX = 0.0, 2.0, 0.0, 1.0
A = 0.1
DX = (XMAX - XMIN) / (NX - 1)
DY = (YMAX - YMIN) / (NY - 1)


def velocity(x, y):
    u = -math.pi * A * math.sin(math.pi * x) * math.cos(math.pi * y)
    v = math.pi * A * math.cos(math.pi * x) * math.sin(math.pi * y)
    return u, v


def nodes():
    """(u, v) at every node, x fastest."""
    out = []
    for j in range(NY):
        for i in range(NX):
            out.append(velocity(XMIN + i * DX, YMIN + j * DY))
    return out


def pack(fmt_char, endian, values):
    return struct.pack(endian + fmt_char * len(values), *values)


def flat2(field):
    return [c for uv in field for c in uv]


def write_vtk(path, field):
    header = (
        "# vtk DataFile Version 3.0\n"
        "double gyre, t = 0, A = 0.1\n"
        "BINARY\n"
        "DATASET STRUCTURED_POINTS\n"
        f"DIMENSIONS {NX} {NY} 1\n"
        f"ORIGIN {XMIN!r} {YMIN!r} 0\n"
        f"SPACING {DX!r} {DY!r} 1\n"
        f"POINT_DATA {NX * NY}\n"
        "VECTORS velocity float\n"
    )
    data = pack("f", ">", [c for (u, v) in field for c in (u, v, 0.0)])
    with open(path, "wb") as f:
        f.write(header.encode("ascii") + data + b"\n")


def write_vti(path, field):
    data = pack("f", "<", flat2(field))
    header = (
        '<?xml version="1.0"?>\n'
        '<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" header_type="UInt32">\n'
        f'  <ImageData WholeExtent="0 {NX - 1} 0 {NY - 1} 0 0" Origin="{XMIN!r} {YMIN!r} 0" '
        f'Spacing="{DX!r} {DY!r} 1">\n'
        f'    <Piece Extent="0 {NX - 1} 0 {NY - 1} 0 0">\n'
        # No Vectors="velocity": VTK's Vectors attribute needs 3 components.
        '      <PointData>\n'
        '        <DataArray type="Float32" Name="velocity" NumberOfComponents="2" '
        'format="appended" offset="0"/>\n'
        "      </PointData>\n"
        "      <CellData/>\n"
        "    </Piece>\n"
        "  </ImageData>\n"
        '  <AppendedData encoding="raw">\n'
        "   _"
    )
    footer = "\n  </AppendedData>\n</VTKFile>\n"
    with open(path, "wb") as f:
        f.write(header.encode("ascii") + struct.pack("<I", len(data)) + data + footer.encode("ascii"))


def write_am(path, field):
    header = (
        "# AmiraMesh BINARY-LITTLE-ENDIAN 2.1\n"
        "\n\n"
        f"define Lattice {NX} {NY}\n"
        "\n"
        "Parameters {\n"
        f'    Content "{NX}x{NY} float[2], uniform coordinates",\n'
        f"    BoundingBox {XMIN!r} {XMAX!r} {YMIN!r} {YMAX!r} 0 0,\n"
        '    CoordType "uniform"\n'
        "}\n"
        "\n"
        "Lattice { float[2] Data } @1\n"
        "\n"
        "# Data section follows\n"
        "@1\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode("ascii") + pack("f", "<", flat2(field)) + b"\n")


def write_npy(path, field):
    head = "{'descr': '<f4', 'fortran_order': False, 'shape': (%d, %d, 2), }" % (NY, NX)
    # Magic (6) + version (2) + length (2) + header, padded with spaces to a
    # multiple of 64 and ended by a newline.
    pad = 64 - (10 + len(head) + 1) % 64
    head = head + " " * (pad % 64) + "\n"
    with open(path, "wb") as f:
        f.write(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(head)) + head.encode("latin1"))
        f.write(pack("f", "<", flat2(field)))


def write_nrrd(path, field):
    header = (
        "NRRD0004\n"
        "# double gyre, t = 0, A = 0.1\n"
        "type: float\n"
        "dimension: 3\n"
        f"sizes: 2 {NX} {NY}\n"
        "kinds: 2-vector domain domain\n"
        "space dimension: 2\n"
        f"space directions: none ({DX!r},0) (0,{DY!r})\n"
        f"space origin: ({XMIN!r},{YMIN!r})\n"
        "endian: little\n"
        "encoding: gzip\n"
        "\n"
    )
    data = gzip.compress(pack("f", "<", flat2(field)), compresslevel=9, mtime=0)
    with open(path, "wb") as f:
        f.write(header.encode("ascii") + data)


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(here, "..", "scenes", "data")
    os.makedirs(out, exist_ok=True)
    field = nodes()
    for name, write in [
        ("double_gyre.vtk", write_vtk),
        ("double_gyre.vti", write_vti),
        ("double_gyre.am", write_am),
        ("double_gyre.npy", write_npy),
        ("double_gyre.nrrd", write_nrrd),
    ]:
        path = os.path.join(out, name)
        write(path, field)
        print(f"{os.path.normpath(path)}: {os.path.getsize(path)} bytes")


if __name__ == "__main__":
    main()
