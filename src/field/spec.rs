//! What describes a field and what builds it: a scene's `[field]` table
//! becomes a [`FieldSpec`] (scene.rs parses it) and [`build`] turns that into
//! a [`VectorField`]. Both live here, below the scene and the job, so that
//! dependencies point one way (main → job → render/streamlines → field):
//! the field module never needs the scene's types.

use std::collections::BTreeMap;
use std::path::PathBuf;

use glam::DVec2;

use super::{Analytic, Domain, Expr, FieldError, Grid, Mesh, SliceAxis, VectorField, loaders};

/// Where the field comes from.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub enum FieldSpec {
    /// A built-in field; the 3D ones (field3d.rs) are seen through `slice`.
    Analytic {
        name: String,
        params: BTreeMap<String, f64>,
        domain: Option<Domain>,
        slice: Option<(SliceAxis, f64)>,
    },
    Expr {
        u: String,
        v: String,
        domain: Domain,
    },
    File {
        #[serde(serialize_with = "lossy_path")]
        path: PathBuf,
        slice: Option<(SliceAxis, f64)>,
        time: usize,
        domain: Option<Domain>,
        /// `[field] vectors`: the array to read, by name.
        vectors: Option<String>,
        /// `[field] layout = "xy"`: a `.npy` array indexed `[ix, iy]`.
        #[serde(skip_serializing_if = "std::ops::Not::not")]
        transpose: bool,
        /// `[field] level`: a NetCDF depth (or level) index.
        #[serde(skip_serializing_if = "is_zero")]
        level: usize,
    },
}

impl FieldSpec {
    /// The field of data file `path` with every `[field]` key at its
    /// default (what `flowmc render FILE` reads); set others with `..`
    /// on a match, or through the scene.
    pub fn of_file(path: impl Into<PathBuf>) -> FieldSpec {
        FieldSpec::File {
            path: path.into(),
            slice: None,
            time: 0,
            domain: None,
            vectors: None,
            transpose: false,
            level: 0,
        }
    }

    /// The data file the field is read from, if any.
    pub fn file(&self) -> Option<&std::path::Path> {
        match self {
            FieldSpec::File { path, .. } => Some(path),
            _ => None,
        }
    }
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

/// A path as text in keys and reports (a non-UTF-8 name is still a name).
fn lossy_path<S: serde::Serializer>(p: &std::path::Path, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&p.to_string_lossy())
}

/// `[field] subtract`: a constant velocity removed from the field before
/// everything else (a co-moving frame for vortex streets, wakes, shear
/// layers).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub enum Subtract {
    /// The mean velocity over a 64 × 64 probe grid of the domain.
    Mean,
    Velocity([f64; 2]),
}

/// Builds the field `spec` describes (without any `subtract`).
pub fn build(spec: &FieldSpec) -> Result<Box<dyn VectorField>, FieldError> {
    build_periodic(spec, [false, false])
}

/// [`build`], repeating along the `periodic` axes (`[field] periodic`,
/// periodic.rs): formulas must span whole periods over their domain; grids
/// get the cell joining their last node to their first; meshes are refused.
pub fn build_periodic(spec: &FieldSpec, periodic: [bool; 2]) -> Result<Box<dyn VectorField>, FieldError> {
    let any = super::is_periodic(&periodic);
    let repeat = |f: Box<dyn VectorField>| -> Result<Box<dyn VectorField>, FieldError> {
        if !any {
            return Ok(f);
        }
        Ok(Box::new(super::Periodic::analytic(f, periodic).map_err(FieldError::Invalid)?))
    };
    Ok(match spec {
        FieldSpec::Analytic { name, params, slice, .. } if super::field3d::is_3d(name) => {
            let (axis, at) = slice.unwrap_or((SliceAxis::Z, 0.5));
            repeat(Box::new(super::field3d::Field3::new(name, params)?.slice(axis, at)?))?
        }
        FieldSpec::Analytic { name, params, domain, .. } => repeat(Box::new(Analytic::new(name, params, *domain)?))?,
        FieldSpec::Expr { u, v, domain } => repeat(Box::new(Expr::new(u, v, *domain)?))?,
        FieldSpec::File { path, slice, time, domain, vectors, transpose, level } => {
            let opts = loaders::Options { vectors: vectors.clone(), slice: *slice, time: *time, level: *level };
            match loaders::load_any(path, &opts)? {
                loaders::Loaded::Grid(raw) => {
                    let raw = if *transpose { raw.transposed() } else { raw };
                    let grid = raw.slice(path, *slice, *time)?;
                    let [nx, ny] = grid.resolution().expect("grids have a resolution");
                    if any {
                        let g = grid.domain();
                        let spread = |n: usize, lo: f64, hi: f64| -> Vec<f64> {
                            (0..n).map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64).collect()
                        };
                        let (xs, ys) = (spread(nx, g.xmin, g.xmax), spread(ny, g.ymin, g.ymax));
                        return super::periodic::lattice(path, xs, ys, grid.nodes().to_vec(), periodic, *domain);
                    }
                    match domain {
                        Some(d) => Box::new(
                            Grid::new(nx, ny, *d, grid.nodes().to_vec()).map_err(|m| FieldError::file(path, m))?,
                        ),
                        None => Box::new(grid),
                    }
                }
                other => {
                    if *transpose {
                        return Err(FieldError::file(path, "[field] layout: only for .npy arrays"));
                    }
                    if domain.is_some() {
                        return Err(FieldError::file(
                            path,
                            "[field] domain: only for uniform grids (this file carries its own node coordinates)",
                        ));
                    }
                    match other {
                        // The loader took the time step (VTK refuses one past 0, NetCDF reads it).
                        loaders::Loaded::Rect(r) if any => {
                            let (xs, ys, data) = r.slice(path, *slice, 0)?;
                            super::periodic::lattice(path, xs, ys, data, periodic, None)?
                        }
                        loaders::Loaded::Rect(r) => r.field(path, *slice, 0)?,
                        loaders::Loaded::Mesh(_) if any => {
                            return Err(FieldError::file(
                                path,
                                "[field] periodic: only for grids (uniform, rectilinear) and formulas; this file is \
                                 read as a mesh (cells, a curvilinear grid, or a grid with masked values): resample \
                                 it to a grid (e.g. ParaView's Resample To Image)",
                            ));
                        }
                        loaders::Loaded::Mesh(m) => Box::new(Mesh::new(path, m)?),
                        loaders::Loaded::Grid(_) => unreachable!("handled above"),
                    }
                }
            }
        }
    })
}

/// A field seen from a frame moving at constant velocity: `v - v0`
/// everywhere (`[field] subtract`).
pub struct Subtracted {
    inner: Box<dyn VectorField>,
    v0: DVec2,
}

impl Subtracted {
    /// `v0` given, or the mean of the field over a 64 × 64 probe grid. A
    /// result that is zero everywhere (a uniform flow minus itself) is an
    /// error.
    pub fn new(inner: Box<dyn VectorField>, how: Subtract) -> Result<Subtracted, String> {
        let d = inner.domain();
        let probes: Vec<DVec2> = (0..64 * 64)
            .filter_map(|k| {
                let (i, j) = ((k % 64) as f64, (k / 64) as f64);
                inner.sample(d.min() + DVec2::new(d.width() * (i + 0.5) / 64.0, d.height() * (j + 0.5) / 64.0))
            })
            .filter(|v| v.is_finite())
            .collect();
        let v0 = match how {
            Subtract::Velocity([u, v]) => DVec2::new(u, v),
            Subtract::Mean => {
                if probes.is_empty() {
                    return Err("the field is undefined everywhere".into());
                }
                probes.iter().copied().sum::<DVec2>() / probes.len() as f64
            }
        };
        let scale = probes.iter().map(|v| v.length()).fold(0.0, f64::max);
        if probes.iter().all(|v| (*v - v0).length() <= 1e-9 * scale.max(f64::MIN_POSITIVE)) {
            return Err(format!(
                "subtracting ({:.6}, {:.6}) leaves a zero field (a uniform flow minus itself)",
                v0.x, v0.y
            ));
        }
        Ok(Subtracted { inner, v0 })
    }

    /// The velocity removed.
    pub fn velocity(&self) -> DVec2 {
        self.v0
    }
}

impl VectorField for Subtracted {
    fn domain(&self) -> Domain {
        self.inner.domain()
    }
    fn sample(&self, p: DVec2) -> Option<DVec2> {
        self.inner.sample(p).map(|v| v - self.v0)
    }
    fn sample_lattice(&self, xs: &[f64], ys: &[f64]) -> Vec<Option<DVec2>> {
        self.inner.sample_lattice(xs, ys).into_iter().map(|v| v.map(|v| v - self.v0)).collect()
    }
    fn zero_candidates(&self, offset: DVec2) -> Option<(Vec<super::ZeroCandidate>, f64)> {
        self.inner.zero_candidates(offset + self.v0)
    }
    fn resolution(&self) -> Option<[usize; 2]> {
        self.inner.resolution()
    }
    fn topology_cells(&self) -> [usize; 2] {
        self.inner.topology_cells()
    }
    fn periodic(&self) -> [bool; 2] {
        self.inner.periodic()
    }
}
