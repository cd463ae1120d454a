//! Grid fields. [`RawGrid`] is what every loader returns: node-centred samples
//! on a regular lattice of up to 3 space dimensions and a time axis, with 2 or
//! 3 components. [`Grid`] is the 2D field flowmc samples, with bilinear
//! interpolation between nodes: node (0, 0) sits exactly at (xmin, ymin) and
//! node (nx-1, ny-1) at (xmax, ymax). Cell-centred data is converted by the
//! loader (its bounding box shrunk by half a cell) so that nothing downstream
//! has to know.

use glam::DVec2;

use super::{Domain, FieldError, VectorField};

/// Which axis a 3D grid is sliced across.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SliceAxis {
    X,
    Y,
    Z,
}

/// A loaded lattice, before slicing: `dims = [nx, ny, nz, nt]` (1 where absent),
/// `bbox = [xmin, ymin, zmin, xmax, ymax, zmax]` spanning the nodes,
/// `components` per node, values with x fastest, then y, z, t.
#[derive(Clone, Debug, PartialEq)]
pub struct RawGrid {
    pub dims: [usize; 4],
    pub bbox: [f64; 6],
    pub components: usize,
    pub data: Vec<f32>,
}

impl RawGrid {
    pub fn node_count(&self) -> usize {
        self.dims.iter().product()
    }

    /// The lattice with its x and y axes swapped (node (i, j) becomes node
    /// (j, i)), for arrays a solver indexed `[ix, iy]`; vector components
    /// stay as they are (u is still the x velocity).
    pub fn transposed(&self) -> RawGrid {
        let [nx, ny, nz, nt] = self.dims;
        let c = self.components;
        let mut data = vec![0.0f32; self.data.len()];
        for o in 0..nz * nt {
            for j in 0..ny {
                for i in 0..nx {
                    let from = ((o * ny + j) * nx + i) * c;
                    let to = ((o * nx + i) * ny + j) * c;
                    data[to..to + c].copy_from_slice(&self.data[from..from + c]);
                }
            }
        }
        let b = self.bbox;
        RawGrid { dims: [ny, nx, nz, nt], bbox: [b[1], b[0], b[2], b[4], b[3], b[5]], components: c, data }
    }

    /// Checks sizes and values: the data length, at least 2 nodes along x and
    /// y, finite bounds, and finite values (`path` names the file in errors).
    pub fn check(&self, path: &std::path::Path) -> Result<(), FieldError> {
        let err = |m: String| FieldError::file(path, m);
        if !(2..=3).contains(&self.components) {
            return Err(err(format!("{} components per node (2 or 3 needed)", self.components)));
        }
        let want = self.node_count().checked_mul(self.components).ok_or_else(|| err("grid size overflows".into()))?;
        if self.data.len() != want {
            return Err(err(format!("expected {want} values for a {:?} grid, got {}", self.dims, self.data.len())));
        }
        if self.dims.contains(&0) {
            return Err(err(format!("empty grid {:?}", self.dims)));
        }
        if self.bbox.iter().any(|v| !v.is_finite()) {
            return Err(err(format!("bounding box {:?} is not finite", self.bbox)));
        }
        if let Some(i) = self.data.iter().position(|v| !v.is_finite()) {
            let node = i / self.components;
            let (x, y) = (node % self.dims[0], (node / self.dims[0]) % self.dims[1]);
            return Err(err(format!("value {} at node ({x}, {y}, ...) is not finite", self.data[i])));
        }
        Ok(())
    }

    /// The 2D field: a slice across `axis` at `at` (a fraction of that axis'
    /// extent, 0..=1, nearest node) for 3D grids, at time step `time`. The
    /// in-plane components are kept (for a z slice: u, v; x slice: v, w; y: u, w).
    pub fn slice(
        &self,
        path: &std::path::Path,
        axis: Option<(SliceAxis, f64)>,
        time: usize,
    ) -> Result<Grid, FieldError> {
        let err = |m: String| FieldError::file(path, m);
        let [nx, ny, nz, nt] = self.dims;
        if time >= nt {
            return Err(err(format!("time step {time} out of range: the file has {nt}")));
        }
        let is3d = nz > 1;
        let (axis, at) = match (axis, is3d) {
            (Some(a), _) => a,
            (None, false) => (SliceAxis::Z, 0.0),
            (None, true) => return Err(err(format!("3D grid ({nx}x{ny}x{nz}): give slice = {{ axis, at }}"))),
        };
        if !(0.0..=1.0).contains(&at) {
            return Err(err(format!("slice at {at}: must be a fraction of the axis extent in [0, 1]")));
        }
        let c = self.components;
        if axis != SliceAxis::Z && c < 3 {
            return Err(err(format!("slicing across {axis:?} needs 3 components, the file has {c}")));
        }
        let pick = |n: usize| ((at * (n - 1) as f64).round() as usize).min(n - 1);
        let b = self.bbox;
        let at_node = |i: usize, j: usize, k: usize| -> usize { ((time * nz + k) * ny + j) * nx + i };
        let (w, h, dom, comps): (usize, usize, Domain, [usize; 2]) = match axis {
            SliceAxis::Z => (nx, ny, Domain::new(b[0], b[1], b[3], b[4]), [0, 1]),
            SliceAxis::X => (ny, nz, Domain::new(b[1], b[2], b[4], b[5]), [1, 2]),
            SliceAxis::Y => (nx, nz, Domain::new(b[0], b[2], b[3], b[5]), [0, 2]),
        };
        let fixed = match axis {
            SliceAxis::Z => pick(nz),
            SliceAxis::X => pick(nx),
            SliceAxis::Y => pick(ny),
        };
        let mut data = Vec::with_capacity(w * h);
        for j in 0..h {
            for i in 0..w {
                let n = match axis {
                    SliceAxis::Z => at_node(i, j, fixed),
                    SliceAxis::X => at_node(fixed, i, j),
                    SliceAxis::Y => at_node(i, fixed, j),
                };
                data.push(DVec2::new(self.data[n * c + comps[0]] as f64, self.data[n * c + comps[1]] as f64));
            }
        }
        Grid::new(w, h, dom, data).map_err(err)
    }
}

/// A 2D rectilinear slice: x nodes, y nodes, vectors (x fastest).
pub type Slice2 = (Vec<f64>, Vec<f64>, Vec<DVec2>);

/// A loaded rectilinear lattice: `grid` holds the samples (its `bbox` the
/// axes' ends), `axes` the node coordinates along x, y, z, increasing.
#[derive(Clone, Debug, PartialEq)]
pub struct RawRect {
    pub grid: RawGrid,
    pub axes: [Vec<f64>; 3],
}

impl RawRect {
    /// The 2D slice as in [`RawGrid::slice`] (the node nearest `at` of the
    /// axis' extent), with its in-plane node coordinates and vectors.
    pub fn slice(
        &self,
        path: &std::path::Path,
        axis: Option<(SliceAxis, f64)>,
        time: usize,
    ) -> Result<Slice2, FieldError> {
        let index_at = |a: usize, at: f64| {
            let c = &self.axes[a];
            if c.len() < 2 || !(0.0..=1.0).contains(&at) {
                return at;
            }
            let target = c[0] + at * (c[c.len() - 1] - c[0]);
            let k = (0..c.len()).min_by(|&i, &j| (c[i] - target).abs().total_cmp(&(c[j] - target).abs())).unwrap();
            k as f64 / (c.len() - 1) as f64
        };
        let axis = axis.map(|(ax, at)| {
            let a = match ax {
                SliceAxis::X => 0,
                SliceAxis::Y => 1,
                SliceAxis::Z => 2,
            };
            (ax, index_at(a, at))
        });
        let g = self.grid.slice(path, axis, time)?;
        let (a0, a1) = match axis.map(|a| a.0).unwrap_or(SliceAxis::Z) {
            SliceAxis::Z => (0, 1),
            SliceAxis::X => (1, 2),
            SliceAxis::Y => (0, 2),
        };
        Ok((self.axes[a0].clone(), self.axes[a1].clone(), g.data))
    }

    /// The 2D field of the slice.
    pub fn field(
        &self,
        path: &std::path::Path,
        axis: Option<(SliceAxis, f64)>,
        time: usize,
    ) -> Result<Box<dyn VectorField>, FieldError> {
        let (xs, ys, data) = self.slice(path, axis, time)?;
        Rectilinear::build(xs, ys, data).map_err(|m| FieldError::file(path, m))
    }
}

/// A 2D node-centred grid field with bilinear interpolation.
#[derive(Clone, Debug)]
pub struct Grid {
    nx: usize,
    ny: usize,
    domain: Domain,
    /// x fastest; row 0 at ymin.
    data: Vec<DVec2>,
}

impl Grid {
    /// Checks: at least 2×2 nodes, a proper domain, finite values, and not all zero.
    pub fn new(nx: usize, ny: usize, domain: Domain, data: Vec<DVec2>) -> Result<Grid, String> {
        if nx < 2 || ny < 2 {
            return Err(format!("grid of {nx}x{ny} nodes: at least 2x2 needed"));
        }
        if data.len() != nx * ny {
            return Err(format!("{} vectors for a {nx}x{ny} grid", data.len()));
        }
        domain.check()?;
        if data.iter().any(|v| !v.is_finite()) {
            return Err("the field has NaN or infinite values".into());
        }
        if data.iter().all(|v| *v == DVec2::ZERO) {
            return Err("the field is zero everywhere".into());
        }
        Ok(Grid { nx, ny, domain, data })
    }

    pub fn node(&self, i: usize, j: usize) -> DVec2 {
        self.data[j * self.nx + i]
    }

    pub fn nodes(&self) -> &[DVec2] {
        &self.data
    }

    #[cfg(test)]
    /// Position of node (i, j).
    pub(crate) fn node_position(&self, i: usize, j: usize) -> DVec2 {
        let d = &self.domain;
        DVec2::new(
            d.xmin + d.width() * i as f64 / (self.nx - 1) as f64,
            d.ymin + d.height() * j as f64 / (self.ny - 1) as f64,
        )
    }
}

impl VectorField for Grid {
    fn domain(&self) -> Domain {
        self.domain
    }

    fn sample(&self, p: DVec2) -> Option<DVec2> {
        if !self.domain.contains(p) {
            return None;
        }
        let d = &self.domain;
        let fx = (p.x - d.xmin) / d.width() * (self.nx - 1) as f64;
        let fy = (p.y - d.ymin) / d.height() * (self.ny - 1) as f64;
        // fx, fy >= 0 inside the domain, so truncation is floor.
        let i = (fx as usize).min(self.nx - 2);
        let j = (fy as usize).min(self.ny - 2);
        let (tx, ty) = (fx - i as f64, fy - j as f64);
        let a = self.node(i, j).lerp(self.node(i + 1, j), tx);
        let b = self.node(i, j + 1).lerp(self.node(i + 1, j + 1), tx);
        Some(a.lerp(b, ty))
    }

    fn resolution(&self) -> Option<[usize; 2]> {
        Some([self.nx, self.ny])
    }
}

/// A 2D node-centred grid with its own node coordinates along each axis
/// (a stretched, rectilinear grid: VTK's RectilinearGrid), bilinear in each
/// cell. Coordinates are strictly increasing; the cell holding a point is
/// found by binary search per axis.
#[derive(Clone, Debug)]
pub struct Rectilinear {
    xs: Vec<f64>,
    ys: Vec<f64>,
    /// x fastest; row 0 at ys[0].
    data: Vec<DVec2>,
}

impl Rectilinear {
    /// Checks the axes (at least 2 nodes, finite, strictly increasing) and
    /// the values as [`Grid::new`] does. Axes that are uniform (to 1e-9 of
    /// a step) give a plain [`Grid`] instead, which samples faster.
    pub fn build(xs: Vec<f64>, ys: Vec<f64>, data: Vec<DVec2>) -> Result<Box<dyn VectorField>, String> {
        for (name, a) in [("x", &xs), ("y", &ys)] {
            if a.len() < 2 {
                return Err(format!("{} nodes along {name}: at least 2 needed", a.len()));
            }
            if let Some(v) = a.iter().find(|v| !v.is_finite()) {
                return Err(format!("{name} coordinate {v} is not finite"));
            }
            if let Some(k) = a.windows(2).position(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater)) {
                return Err(format!(
                    "{name} coordinates are not strictly increasing ({} then {} at node {})",
                    a[k],
                    a[k + 1],
                    k + 1
                ));
            }
        }
        let domain = Domain::new(xs[0], ys[0], *xs.last().unwrap(), *ys.last().unwrap());
        let uniform = |a: &[f64]| {
            let step = (a[a.len() - 1] - a[0]) / (a.len() - 1) as f64;
            a.iter().enumerate().all(|(k, v)| (v - (a[0] + step * k as f64)).abs() <= 1e-9 * step)
        };
        let grid = Grid::new(xs.len(), ys.len(), domain, data)?;
        if uniform(&xs) && uniform(&ys) {
            return Ok(Box::new(grid));
        }
        Ok(Box::new(Rectilinear { xs, ys, data: grid.data }))
    }

    fn node(&self, i: usize, j: usize) -> DVec2 {
        self.data[j * self.xs.len() + i]
    }
}

/// The cell `i` with `a[i] <= v <= a[i + 1]` and the fraction across it (`v` inside).
fn locate(a: &[f64], v: f64) -> (usize, f64) {
    let i = a.partition_point(|&x| x <= v).saturating_sub(1).min(a.len() - 2);
    (i, (v - a[i]) / (a[i + 1] - a[i]))
}

impl VectorField for Rectilinear {
    fn domain(&self) -> Domain {
        Domain::new(self.xs[0], self.ys[0], self.xs[self.xs.len() - 1], self.ys[self.ys.len() - 1])
    }

    fn sample(&self, p: DVec2) -> Option<DVec2> {
        if !self.domain().contains(p) {
            return None;
        }
        let (i, tx) = locate(&self.xs, p.x);
        let (j, ty) = locate(&self.ys, p.y);
        let a = self.node(i, j).lerp(self.node(i + 1, j), tx);
        let b = self.node(i, j + 1).lerp(self.node(i + 1, j + 1), tx);
        Some(a.lerp(b, ty))
    }

    fn resolution(&self) -> Option<[usize; 2]> {
        Some([self.xs.len(), self.ys.len()])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn bilinear_reproduces_linear_fields_and_hits_nodes() {
        let dom = Domain::new(-1.0, 0.0, 3.0, 2.0);
        let f = |p: DVec2| DVec2::new(2.0 * p.x - p.y + 0.5, p.x + 3.0 * p.y);
        let (nx, ny) = (5, 4);
        let mut data = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                let p = DVec2::new(-1.0 + 4.0 * i as f64 / 4.0, 2.0 * j as f64 / 3.0);
                data.push(f(p));
            }
        }
        let g = Grid::new(nx, ny, dom, data).unwrap();
        for p in [DVec2::new(-1.0, 0.0), DVec2::new(3.0, 2.0), DVec2::new(0.3, 1.7), DVec2::new(2.99, 0.01)] {
            assert!((g.sample(p).unwrap() - f(p)).length() < 1e-12, "{p}");
        }
        assert_eq!(g.sample(DVec2::new(3.0001, 1.0)), None);
        assert_eq!(g.node_position(4, 3), DVec2::new(3.0, 2.0));
    }

    #[test]
    fn bad_grids_are_refused() {
        let dom = Domain::new(0.0, 0.0, 1.0, 1.0);
        assert!(Grid::new(1, 5, dom, vec![DVec2::X; 5]).is_err());
        assert!(Grid::new(2, 2, dom, vec![DVec2::ZERO; 4]).unwrap_err().contains("zero everywhere"));
        assert!(Grid::new(2, 2, dom, vec![DVec2::X, DVec2::X, DVec2::NAN, DVec2::X]).unwrap_err().contains("NaN"));
        assert!(Grid::new(2, 2, Domain::new(0.0, 0.0, 0.0, 1.0), vec![DVec2::X; 4]).is_err());
    }

    #[test]
    fn slices_pick_in_plane_components() {
        // 3x2x3 grid, 3 components: value = (i, j, k) + (0, 10, 20) per component.
        let dims = [3, 2, 3, 1];
        let mut data = Vec::new();
        for k in 0..3 {
            for j in 0..2 {
                for i in 0..3 {
                    data.extend([i as f32 + 1.0, j as f32 + 10.0, k as f32 + 20.0]);
                }
            }
        }
        let raw = RawGrid { dims, bbox: [0.0, 0.0, 0.0, 2.0, 1.0, 4.0], components: 3, data };
        let p = Path::new("t.vti");
        raw.check(p).unwrap();
        let z = raw.slice(p, Some((SliceAxis::Z, 1.0)), 0).unwrap();
        assert_eq!(z.resolution(), Some([3, 2]));
        assert_eq!(z.node(2, 1), DVec2::new(3.0, 11.0));
        let x = raw.slice(p, Some((SliceAxis::X, 0.5)), 0).unwrap();
        assert_eq!(x.domain(), Domain::new(0.0, 0.0, 1.0, 4.0));
        assert_eq!(x.node(1, 2), DVec2::new(11.0, 22.0));
        let y = raw.slice(p, Some((SliceAxis::Y, 0.0)), 0).unwrap();
        assert_eq!(y.node(2, 1), DVec2::new(3.0, 21.0));
        assert!(raw.slice(p, None, 0).unwrap_err().to_string().contains("give slice"));
        assert!(raw.slice(p, Some((SliceAxis::Z, 1.5)), 0).is_err());
        assert!(raw.slice(p, Some((SliceAxis::Z, 0.5)), 1).unwrap_err().to_string().contains("time step 1"));
    }

    #[test]
    fn raw_grid_checks_name_the_file() {
        let raw = RawGrid {
            dims: [2, 2, 1, 1],
            bbox: [0.0, 0.0, 0.0, 1.0, 1.0, 0.0],
            components: 2,
            data: vec![0.0, 1.0, f32::NAN, 1.0, 1.0, 1.0, 1.0, 1.0],
        };
        let e = raw.check(Path::new("data/f.am")).unwrap_err().to_string();
        assert!(e.starts_with("data/f.am: value NaN at node (1, 0"), "{e}");
        let short = RawGrid { data: vec![1.0; 7], ..raw };
        assert!(short.check(Path::new("f.npy")).unwrap_err().to_string().contains("expected 8 values"));
    }

    #[test]
    fn rectilinear_grids_interpolate_per_cell() {
        let xs = vec![-1.0, 0.0, 0.5, 3.0];
        let ys = vec![0.0, 0.1, 2.0];
        let f = |p: DVec2| DVec2::new(2.0 * p.x - p.y + 0.5, p.x + 3.0 * p.y);
        let data: Vec<DVec2> = ys.iter().flat_map(|&y| xs.iter().map(move |&x| f(DVec2::new(x, y)))).collect();
        let r = Rectilinear::build(xs, ys, data).unwrap();
        assert_eq!(r.domain(), Domain::new(-1.0, 0.0, 3.0, 2.0));
        assert_eq!(r.resolution(), Some([4, 3]));
        for p in [DVec2::new(-1.0, 0.0), DVec2::new(3.0, 2.0), DVec2::new(0.25, 0.05), DVec2::new(2.9, 1.9)] {
            assert!((r.sample(p).unwrap() - f(p)).length() < 1e-12, "{p}");
        }
        // A value at a node of a stretched axis is that node's.
        let g = |i: usize, j: usize| DVec2::new(i as f64, 10.0 * j as f64);
        let xs = vec![0.0, 1.0, 1.1];
        let ys = vec![0.0, 5.0];
        let data: Vec<DVec2> = (0..2).flat_map(|j| (0..3).map(move |i| g(i, j))).collect();
        let r = Rectilinear::build(xs, ys, data).unwrap();
        assert_eq!(r.sample(DVec2::new(1.0, 5.0)).unwrap(), g(1, 1));
        assert!((r.sample(DVec2::new(1.05, 0.0)).unwrap().x - 1.5).abs() < 1e-12);
        assert_eq!(r.sample(DVec2::new(1.2, 0.0)), None);
        let e = Rectilinear::build(vec![0.0, 1.0, 1.0], vec![0.0, 1.0], vec![DVec2::X; 6]).err().unwrap();
        assert!(e.contains("x coordinates are not strictly increasing"), "{e}");
    }
}
