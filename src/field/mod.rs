//! Vector fields over a rectangular domain: the model every later stage
//! samples ([`VectorField`]), analytic fields by name, user expressions, and
//! grids loaded from files (VTK, AmiraMesh, NumPy, NRRD), sliced from 3D,
//! and meshes (VTK unstructured, structured and rectilinear data, multiblock).

pub mod analytic;
pub mod field3d;
pub mod grid;
pub mod loaders;
pub mod mesh;
pub mod periodic;
pub mod spec;

use glam::DVec2;

pub use analytic::{Analytic, Expr};
pub use grid::{Grid, RawGrid, Rectilinear, SliceAxis};
pub use mesh::{Mesh, RawMesh};
pub use periodic::Periodic;
pub use spec::{FieldSpec, Subtract, Subtracted};

/// Whether `[field] periodic` axes `p` repeat along either axis.
pub fn is_periodic(p: &[bool; 2]) -> bool {
    p[0] || p[1]
}

/// Neither axis repeats (serde's `skip_serializing_if` for `periodic`
/// keys: files and keys without it stay as they were).
pub fn not_periodic(p: &[bool; 2]) -> bool {
    !is_periodic(p)
}

/// The largest coordinate a domain may have: lengths squared stay finite.
pub const MAX_COORDINATE: f64 = 1e100;

/// An axis-aligned rectangle `[xmin, xmax] × [ymin, ymax]`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Domain {
    pub xmin: f64,
    pub ymin: f64,
    pub xmax: f64,
    pub ymax: f64,
}

impl Domain {
    pub fn new(xmin: f64, ymin: f64, xmax: f64, ymax: f64) -> Domain {
        Domain { xmin, ymin, xmax, ymax }
    }
    pub fn width(&self) -> f64 {
        self.xmax - self.xmin
    }
    pub fn height(&self) -> f64 {
        self.ymax - self.ymin
    }
    pub fn min(&self) -> DVec2 {
        DVec2::new(self.xmin, self.ymin)
    }
    pub fn max(&self) -> DVec2 {
        DVec2::new(self.xmax, self.ymax)
    }
    pub fn contains(&self, p: DVec2) -> bool {
        p.x >= self.xmin && p.x <= self.xmax && p.y >= self.ymin && p.y <= self.ymax
    }
    /// Checks the bounds are finite and the extent positive.
    pub fn check(&self) -> Result<(), String> {
        let v = [self.xmin, self.ymin, self.xmax, self.ymax];
        if v.iter().any(|x| !x.is_finite()) {
            return Err(format!("domain {v:?} is not finite"));
        }
        if !(self.xmax > self.xmin && self.ymax > self.ymin) {
            return Err(format!("domain {v:?} must have xmin < xmax and ymin < ymax"));
        }
        // Squared lengths of such a domain overflow (|v|² beyond 1e308).
        if v.iter().any(|x| x.abs() > MAX_COORDINATE) {
            return Err(format!("domain {v:?} has coordinates beyond ±{MAX_COORDINATE:e} (rescale the data)"));
        }
        Ok(())
    }
    /// Distance from `p` (inside) to the nearest domain edge.
    pub fn distance_to_border(&self, p: DVec2) -> f64 {
        (p.x - self.xmin).min(self.xmax - p.x).min(p.y - self.ymin).min(self.ymax - p.y)
    }
    /// `p` moved by whole periods into `[min, max)` along the `periodic`
    /// axes (this domain being one period there); other axes unchanged.
    pub fn wrap(&self, p: DVec2, periodic: [bool; 2]) -> DVec2 {
        let w = |v: f64, lo: f64, hi: f64| {
            let t = lo + (v - lo).rem_euclid(hi - lo);
            // rem_euclid of a tiny negative rounds to the whole period.
            if t >= hi { lo } else { t }
        };
        DVec2::new(
            if periodic[0] { w(p.x, self.xmin, self.xmax) } else { p.x },
            if periodic[1] { w(p.y, self.ymin, self.ymax) } else { p.y },
        )
    }
    /// This domain without borders along the `periodic` axes (unbounded
    /// there): what a line may cross.
    pub fn opened(&self, periodic: [bool; 2]) -> Domain {
        let (inf, ninf) = (f64::INFINITY, f64::NEG_INFINITY);
        Domain {
            xmin: if periodic[0] { ninf } else { self.xmin },
            xmax: if periodic[0] { inf } else { self.xmax },
            ymin: if periodic[1] { ninf } else { self.ymin },
            ymax: if periodic[1] { inf } else { self.ymax },
        }
    }
    /// The periods along x and y (0 along an axis that is not periodic).
    pub fn periods(&self, periodic: [bool; 2]) -> DVec2 {
        DVec2::new(if periodic[0] { self.width() } else { 0.0 }, if periodic[1] { self.height() } else { 0.0 })
    }
}

/// A first guess of a zero of the field and the box of the cell it is in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ZeroCandidate {
    pub guess: DVec2,
    pub origin: DVec2,
    pub size: DVec2,
}

/// A steady 2D vector field.
pub trait VectorField: Send + Sync {
    /// The rectangle the field is defined over.
    fn domain(&self) -> Domain;
    /// The vector at `p`; `None` outside the domain or where undefined.
    fn sample(&self, p: DVec2) -> Option<DVec2>;
    /// The field at every node `(xs[i], ys[j])` of a lattice, x fastest
    /// (`xs`, `ys` ascending): what topology, LIC and colouring sample. The
    /// same values as [`VectorField::sample`] node by node; meshes answer
    /// it cell by cell, which touches each cell once instead of searching
    /// for every node.
    fn sample_lattice(&self, xs: &[f64], ys: &[f64]) -> Vec<Option<DVec2>> {
        ys.iter().flat_map(|&y| xs.iter().map(move |&x| self.sample(DVec2::new(x, y)))).collect()
    }
    /// Where the field minus `offset` may vanish, for the critical-point
    /// search of fields interpolated on cells of their own (meshes): for
    /// every cell whose values can vanish inside it, a first guess of the
    /// zero and the cell's bounding box; and the steepest gradient over the
    /// cells. `None` (the default): search a lattice of `topology_cells()`.
    fn zero_candidates(&self, offset: DVec2) -> Option<(Vec<ZeroCandidate>, f64)> {
        let _ = offset;
        None
    }
    /// Along which axes the field repeats, with the domain as one period
    /// (`[field] periodic`, periodic.rs): lines and walks cross those
    /// borders instead of stopping or reflecting there.
    fn periodic(&self) -> [bool; 2] {
        [false, false]
    }
    /// Grid resolution (nodes in x, y) for grid fields.
    fn resolution(&self) -> Option<[usize; 2]> {
        None
    }
    /// Cells to search for critical points: the grid's own cells for grid fields
    /// (the field is bilinear there); analytic fields use a fine regular grid.
    fn topology_cells(&self) -> [usize; 2] {
        match self.resolution() {
            Some([nx, ny]) => [nx.saturating_sub(1).max(1), ny.saturating_sub(1).max(1)],
            None => [256, 256],
        }
    }
}

/// Mean |divergence| over mean |vorticity| of `field` on a 64 × 64 probe
/// lattice inside its domain (central differences, 1/256 of the extent):
/// near 0 for incompressible flows; a flow whose array axes were swapped on
/// reading shows its shear as divergence (two convection cells on a 2 : 1
/// domain read transposed: 0.6; a channel's shear: no vorticity at all). `None` where neither is measured (a uniform flow, no samples).
pub fn divergence_ratio(field: &dyn VectorField) -> Option<f64> {
    let d = field.domain();
    let h = DVec2::new(d.width(), d.height()) / 256.0;
    let (mut div, mut curl) = (0.0, 0.0);
    for k in 0..64 * 64 {
        let p = d.min()
            + DVec2::new(d.width() * ((k % 64) as f64 + 0.5) / 64.0, d.height() * ((k / 64) as f64 + 0.5) / 64.0);
        let at = |q: DVec2| field.sample(q).filter(|v| v.is_finite());
        let (Some(xp), Some(xm), Some(yp), Some(ym)) =
            (at(p + DVec2::X * h.x), at(p - DVec2::X * h.x), at(p + DVec2::Y * h.y), at(p - DVec2::Y * h.y))
        else {
            continue;
        };
        let (dx, dy) = ((xp - xm) / (2.0 * h.x), (yp - ym) / (2.0 * h.y));
        div += (dx.x + dy.y).abs();
        curl += (dx.y - dy.x).abs();
    }
    (div + curl > 0.0).then(|| if curl > 0.0 { div / curl } else { f64::INFINITY })
}

/// Above this [`divergence_ratio`] a file field is reported as looking transposed.
pub const TRANSPOSED_RATIO: f64 = 0.5;

/// Errors of loading or building a field: each names the file (or key) and the problem.
#[derive(Debug, thiserror::Error)]
pub enum FieldError {
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("{0}")]
    Invalid(String),
}

impl FieldError {
    pub fn file(path: &std::path::Path, message: impl Into<String>) -> FieldError {
        FieldError::File { path: path.display().to_string(), message: message.into() }
    }
}
