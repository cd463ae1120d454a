//! VTK cells (the same type numbers in the legacy and XML formats) made into
//! the linear polygons a [`RawMesh`] holds, after the "VTK File Formats"
//! document's cell figures:
//! - triangle (5), polygon (7), quad (9) as they are; pixel (8) reordered
//!   0, 1, 3, 2; triangle strip (6) as its triangles;
//! - quadratic cells subdivided at their mid-edge nodes, so that every node
//!   keeps its value: quadratic triangle (22) and bi-quadratic triangle (34)
//!   into 4 triangles, quadratic quad (23) into 4 corner triangles and a
//!   middle quad, bi-quadratic quad (28) into 4 quads; Lagrange cells (69,
//!   70) by their corners;
//! - vertices and lines (1–4) are not area and are left out (meshers put
//!   boundary edges beside the cells);
//! - 3D cells only in a mesh one cell thick (OpenFOAM writes its 2D cases so,
//!   as prisms between two planes): each hexahedron (12), voxel (11), wedge
//!   (13) or polyhedron (42, with its faces) gives the face on the lower of
//!   the two planes. Any other 3D mesh is refused: it needs a slice first.

use super::super::RawMesh;

/// Cells as read: types, connectivity with per-cell end offsets (the XML
/// form; the legacy loader converts to it), optional polyhedron faces
/// (`faces`, `faceoffsets`: per cell, a count of faces then each face's
/// count and points).
pub(super) struct Cells<'a> {
    pub types: &'a [u8],
    pub connectivity: &'a [u32],
    pub ends: &'a [usize],
    pub faces: Option<(&'a [u32], &'a [i64])>,
}

/// Polygons of the 2D cells (or of the lower face of a one-cell-thick 3D
/// mesh), with the cell each came from (for cell data).
pub(super) struct Polygons {
    pub corners: Vec<u32>,
    pub offsets: Vec<usize>,
    pub source: Vec<usize>,
}

impl Polygons {
    fn push(&mut self, cell: usize, corners: impl IntoIterator<Item = u32>) {
        self.corners.extend(corners);
        self.offsets.push(self.corners.len());
        self.source.push(cell);
    }
}

fn is_3d(t: u8) -> bool {
    matches!(t, 10..=15 | 24..=27 | 29..=33 | 42 | 71..=75)
}

/// Converts `cells` (whose indices are checked against `points`).
pub(super) fn polygons<'c>(cells: &Cells<'c>, points: &[[f64; 3]]) -> Result<Polygons, String> {
    let n = cells.types.len();
    if cells.ends.len() != n {
        return Err(format!("{} cell types for {} cells", n, cells.ends.len()));
    }
    let mut out = Polygons { corners: Vec::new(), offsets: vec![0], source: Vec::new() };
    let mut solid = 0usize;
    let conn = |k: usize| -> Result<&'c [u32], String> {
        let s = if k == 0 { 0 } else { cells.ends[k - 1] };
        let e = cells.ends[k];
        if e < s || e > cells.connectivity.len() {
            return Err(format!(
                "cell {k}: offsets {s}..{e} outside the {} connectivity entries",
                cells.connectivity.len()
            ));
        }
        let c = &cells.connectivity[s..e];
        if let Some(&bad) = c.iter().find(|&&i| i as usize >= points.len()) {
            return Err(format!("cell {k} uses point {bad}, past the {} points", points.len()));
        }
        Ok(c)
    };
    let need = |k: usize, c: &[u32], want: usize, name: &str| -> Result<(), String> {
        if c.len() < want {
            return Err(format!("cell {k} ({name}) has {} points, {want} needed", c.len()));
        }
        Ok(())
    };
    for k in 0..n {
        let c = conn(k)?;
        match cells.types[k] {
            1..=4 => {}
            5 => {
                need(k, c, 3, "triangle")?;
                out.push(k, c[..3].iter().copied());
            }
            6 => {
                need(k, c, 3, "triangle strip")?;
                for w in c.windows(3) {
                    out.push(k, w.iter().copied());
                }
            }
            7 => {
                need(k, c, 3, "polygon")?;
                out.push(k, c.iter().copied());
            }
            8 => {
                need(k, c, 4, "pixel")?;
                out.push(k, [c[0], c[1], c[3], c[2]]);
            }
            9 => {
                need(k, c, 4, "quad")?;
                out.push(k, c[..4].iter().copied());
            }
            22 | 34 => {
                need(k, c, 6, "quadratic triangle")?;
                for t in [[0, 3, 5], [3, 1, 4], [5, 4, 2], [3, 4, 5]] {
                    out.push(k, t.map(|i| c[i]));
                }
            }
            23 => {
                need(k, c, 8, "quadratic quad")?;
                for t in [[0, 4, 7], [4, 1, 5], [5, 2, 6], [6, 3, 7]] {
                    out.push(k, t.map(|i| c[i]));
                }
                out.push(k, [c[4], c[5], c[6], c[7]]);
            }
            28 => {
                need(k, c, 9, "bi-quadratic quad")?;
                for q in [[0, 4, 8, 7], [4, 1, 5, 8], [8, 5, 2, 6], [7, 8, 6, 3]] {
                    out.push(k, q.map(|i| c[i]));
                }
            }
            69 => {
                need(k, c, 3, "Lagrange triangle")?;
                out.push(k, c[..3].iter().copied());
            }
            70 => {
                need(k, c, 4, "Lagrange quad")?;
                out.push(k, c[..4].iter().copied());
            }
            t if is_3d(t) => solid += 1,
            t => return Err(format!("cell {k} has VTK cell type {t}, which flowmc does not know")),
        }
    }
    if out.source.is_empty() && solid > 0 {
        return lower_faces(cells, points, &conn);
    }
    Ok(out)
}

/// The faces on the lower plane of a mesh one cell thick.
fn lower_faces<'c>(
    cells: &Cells<'c>,
    points: &[[f64; 3]],
    conn: &dyn Fn(usize) -> Result<&'c [u32], String>,
) -> Result<Polygons, String> {
    // The axis with exactly two levels among the cells' points.
    let mut levels: [Vec<f64>; 3] = Default::default();
    for &i in cells.connectivity {
        let p = points[i as usize];
        for a in 0..3 {
            if levels[a].len() < 3 && !levels[a].contains(&p[a]) {
                levels[a].push(p[a]);
            }
        }
    }
    let axis = (0..3).rev().find(|&a| levels[a].len() == 2).ok_or_else(|| {
        "the mesh has 3D cells (tetrahedra, hexahedra, ...) and is not one cell thick: \
         flowmc reads 2D meshes (slice 3D data first, e.g. ParaView's Slice filter)"
            .to_string()
    })?;
    let low = levels[axis][0].min(levels[axis][1]);
    let on = |i: u32| points[i as usize][axis] == low;
    let mut out = Polygons { corners: Vec::new(), offsets: vec![0], source: Vec::new() };
    for k in 0..cells.types.len() {
        let c = conn(k)?;
        let face: Vec<u32> = match cells.types[k] {
            11..=13 => {
                let want = if cells.types[k] == 13 { 6 } else { 8 };
                if c.len() < want {
                    return Err(format!("cell {k} has {} points, {want} needed", c.len()));
                }
                let half = want / 2;
                let side = if c[..half].iter().all(|&i| on(i)) { &c[..half] } else { &c[half..want] };
                let mut f = side.to_vec();
                if cells.types[k] == 11 {
                    f.swap(2, 3);
                }
                f
            }
            42 => {
                let (faces, offsets) = cells.faces.ok_or_else(|| format!("cell {k} is a polyhedron without faces"))?;
                let off = *offsets.get(k).ok_or_else(|| format!("cell {k}: no face offset"))?;
                let mut at = usize::try_from(off).map_err(|_| format!("cell {k}: face offset {off}"))?;
                let count = *faces.get(at).ok_or_else(|| format!("cell {k}: face offset {off} past the faces"))?;
                at += 1;
                let mut found = None;
                for _ in 0..count {
                    let m = *faces.get(at).ok_or_else(|| format!("cell {k}: faces cut short"))? as usize;
                    let f = faces.get(at + 1..at + 1 + m).ok_or_else(|| format!("cell {k}: faces cut short"))?;
                    if let Some(&bad) = f.iter().find(|&&i| i as usize >= points.len()) {
                        return Err(format!("cell {k} face uses point {bad}, past the {} points", points.len()));
                    }
                    if m >= 3 && found.is_none() && f.iter().all(|&i| on(i)) {
                        found = Some(f.to_vec());
                    }
                    at += 1 + m;
                }
                found.ok_or_else(|| format!("cell {k}: no face on the plane {low}"))?
            }
            1..=9 => continue,
            t => {
                return Err(format!(
                    "cell {k} has VTK cell type {t}: of 3D cells only hexahedra, wedges, voxels and polyhedra \
                     one layer thick are read"
                ));
            }
        };
        if face.len() < 3 || !face.iter().all(|&i| on(i)) {
            return Err(format!("cell {k} has no face on the lower plane: the mesh is not one cell thick"));
        }
        out.push(k, face);
    }
    Ok(out)
}

/// A mesh from polygons and per-point (`cell == false`) or per-cell vectors
/// (averaged to the points).
pub(super) fn mesh(
    points: Vec<[f64; 3]>,
    polys: Polygons,
    vectors: Vec<[f64; 3]>,
    cell: bool,
    components: usize,
    array: &str,
) -> RawMesh {
    let vectors = if cell {
        let per_poly: Vec<[f64; 3]> = polys.source.iter().map(|&k| vectors[k]).collect();
        RawMesh::cell_to_point(points.len(), &polys.corners, &polys.offsets, &per_poly)
    } else {
        vectors
    };
    RawMesh { points, corners: polys.corners, offsets: polys.offsets, vectors, components, array: array.to_string() }
}

/// Quads of a structured lattice of `dims` points (one axis of size 1, or
/// the plane `plane` of a 3D lattice: axis and index), x fastest.
pub(super) fn lattice(dims: [usize; 3], plane: Option<(usize, usize)>) -> Result<(Vec<usize>, Polygons), String> {
    let (axis, at) = match plane {
        Some(p) => p,
        None => match dims.iter().rposition(|&d| d == 1) {
            Some(a) => (a, 0),
            None => return Err(format!("3D lattice {dims:?}: give slice = {{ axis, at }}")),
        },
    };
    let inplane: Vec<usize> = (0..3).filter(|&a| a != axis).collect();
    let (a0, a1) = (inplane[0], inplane[1]);
    let (n0, n1) = (dims[a0], dims[a1]);
    if n0 < 2 || n1 < 2 {
        return Err(format!("lattice {dims:?} has no 2D cells in its plane"));
    }
    let index = |i: usize, j: usize| {
        let mut ijk = [0usize; 3];
        ijk[a0] = i;
        ijk[a1] = j;
        ijk[axis] = at;
        ijk[0] + dims[0] * (ijk[1] + dims[1] * ijk[2])
    };
    let mut used = Vec::with_capacity(n0 * n1);
    for j in 0..n1 {
        for i in 0..n0 {
            used.push(index(i, j));
        }
    }
    let mut out = Polygons { corners: Vec::new(), offsets: vec![0], source: Vec::new() };
    let id = |i: usize, j: usize| (j * n0 + i) as u32;
    for j in 0..n1 - 1 {
        for i in 0..n0 - 1 {
            out.push(j * (n0 - 1) + i, [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Ok((used, out))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts(n: usize) -> Vec<[f64; 3]> {
        (0..n).map(|i| [i as f64, (i * i) as f64, 0.0]).collect()
    }

    #[test]
    fn cells_become_polygons() {
        let types = [5u8, 8, 3, 28];
        let connectivity: Vec<u32> = [0, 1, 2].into_iter().chain([0, 1, 2, 3]).chain([4, 5]).chain(0..9).collect();
        let ends = [3usize, 7, 9, 18];
        let p =
            polygons(&Cells { types: &types, connectivity: &connectivity, ends: &ends, faces: None }, &pts(9)).unwrap();
        assert_eq!(p.offsets, vec![0, 3, 7, 11, 15, 19, 23]);
        assert_eq!(&p.corners[3..7], &[0, 1, 3, 2]);
        assert_eq!(&p.corners[7..11], &[0, 4, 8, 7]);
        assert_eq!(p.source, vec![0, 1, 3, 3, 3, 3]);
        let bad = polygons(&Cells { types: &[5], connectivity: &[0, 1, 20], ends: &[3], faces: None }, &pts(9));
        assert!(bad.err().unwrap().contains("point 20"));
        let bad = polygons(&Cells { types: &[99], connectivity: &[0, 1, 2], ends: &[3], faces: None }, &pts(9));
        assert!(bad.err().unwrap().contains("type 99"));
        let bad = polygons(&Cells { types: &[5], connectivity: &[0, 1, 2], ends: &[7], faces: None }, &pts(9));
        assert!(bad.err().unwrap().contains("outside"));
    }

    #[test]
    fn one_cell_thick_meshes_give_their_lower_faces() {
        // Two hexahedra side by side between z = 0 and z = 1.
        let mut p = Vec::new();
        for z in [0.0, 1.0] {
            for y in [0.0, 1.0] {
                for x in [0.0, 1.0, 2.0] {
                    p.push([x, y, z]);
                }
            }
        }
        let id = |x: u32, y: u32, z: u32| z * 6 + y * 3 + x;
        let hex = |x: u32| {
            let b = [id(x, 0, 1), id(x + 1, 0, 1), id(x + 1, 1, 1), id(x, 1, 1)];
            let t = [id(x, 0, 0), id(x + 1, 0, 0), id(x + 1, 1, 0), id(x, 1, 0)];
            // The upper face first in the second one: either order is found.
            if x == 0 { [t, b].concat() } else { [b, t].concat() }
        };
        let conn = [hex(0), hex(1)].concat();
        let polys =
            polygons(&Cells { types: &[12, 12], connectivity: &conn, ends: &[8, 16], faces: None }, &p).unwrap();
        assert_eq!(polys.offsets, vec![0, 4, 8]);
        assert!(polys.corners.iter().all(|&i| p[i as usize][2] == 0.0));
        // Not one cell thick: a third level.
        p[0][2] = 0.5;
        let e = polygons(&Cells { types: &[12, 12], connectivity: &conn, ends: &[8, 16], faces: None }, &p);
        assert!(e.err().unwrap().contains("not one cell thick"));
    }

    #[test]
    fn lattices_make_quads_in_their_plane() {
        let (used, q) = lattice([3, 1, 2], None).unwrap();
        assert_eq!(used, vec![0, 1, 2, 3, 4, 5]);
        assert_eq!(q.offsets.len(), 3);
        let (used, q) = lattice([3, 2, 4], Some((2, 1))).unwrap();
        assert_eq!(used, vec![6, 7, 8, 9, 10, 11]);
        assert_eq!(&q.corners[..4], &[0, 1, 4, 3]);
        assert!(lattice([3, 2, 4], None).is_err());
    }
}
