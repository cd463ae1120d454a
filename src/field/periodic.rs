//! Periodic domains (`[field] periodic = [true, false]`): a field that
//! repeats along x and/or y, its domain one period (a spectral or
//! lattice-Boltzmann snapshot, a channel with periodic inflow, a global
//! ocean grid's longitudes).
//!
//! [`Periodic`] wraps a field: a point outside the domain along a periodic
//! axis is moved back by whole periods before it is sampled, so traces,
//! walks and LIC kernels that cross a periodic border go on across it.
//! Every later stage asks [`VectorField::periodic`]: integration opens
//! those borders (integrate.rs), the segment index sees across them
//! (streamlines/index.rs), lines are cut at them into pieces inside the
//! domain and copied across them for rendering (streamlines/periodic.rs),
//! walks wrap instead of reflecting (wos.comp) and LIC wraps its lookups
//! (lic.comp).
//!
//! Grids are node-centred and a periodic snapshot stores each node once:
//! `n` nodes cover `n` cells of a period, the last cell joining node n − 1
//! to node 0 ([`lattice`] appends that column). A grid whose last node
//! column repeats its first (the period's end point stored twice) is taken
//! as it is. A grid that does not cover whole periods (cut out of a larger
//! flow) is refused: across the seam its values would jump. The test is
//! statistical: the RMS change across the seam against the RMS change
//! between neighbouring nodes ([`SEAM_RATIO`]).

use std::path::Path;

use glam::DVec2;

use super::{Domain, FieldError, Rectilinear, VectorField, ZeroCandidate};

/// A grid whose change across a periodic border is more than this many
/// times its RMS change between neighbouring nodes does not cover whole
/// periods. Measured: the pyqg turbulence snapshot 0.47 (x) and 0.65 (y),
/// at 1/8 of its resolution 0.61 and 0.57; the global winds of
/// tests/data/netcdf along longitude 0.92; the same winds across
/// latitude (not periodic: v changes sign) 3.3; the snapshot cut to 7/8,
/// 3/4 and 1/2 of its period 7.9, 14.0 and 14.2.
pub const SEAM_RATIO: f64 = 2.0;

/// For fields given by formulas, sampled on [`ANALYTIC_LATTICE`] nodes a
/// period: their two borders must agree to this fraction of the RMS change
/// across a lattice step (a domain off by more than about 1/512 of a period
/// is refused).
const ANALYTIC_RATIO: f64 = 0.5;
const ANALYTIC_LATTICE: usize = 256;

/// A field that repeats along its periodic axes, its domain one period.
pub struct Periodic {
    inner: Box<dyn VectorField>,
    axes: [bool; 2],
    domain: Domain,
}

impl Periodic {
    /// `inner` repeated along `axes` (its domain one period).
    pub fn new(inner: Box<dyn VectorField>, axes: [bool; 2]) -> Periodic {
        let domain = inner.domain();
        Periodic { inner, axes, domain }
    }

    /// A field given by a formula, repeated along `axes` after checking that
    /// its domain holds whole periods (the field at opposite borders agrees).
    pub fn analytic(inner: Box<dyn VectorField>, axes: [bool; 2]) -> Result<Periodic, String> {
        let d = inner.domain();
        let n = ANALYTIC_LATTICE;
        let xs: Vec<f64> = (0..=n).map(|i| d.xmin + d.width() * i as f64 / n as f64).collect();
        let ys: Vec<f64> = (0..=n).map(|j| d.ymin + d.height() * j as f64 / n as f64).collect();
        let values = inner.sample_lattice(&xs, &ys);
        let data: Vec<DVec2> = values.iter().map(|v| v.unwrap_or(DVec2::NAN)).collect();
        for axis in (0..2).filter(|&a| axes[a]) {
            let seam = seam_change(n + 1, n + 1, &data, axis);
            // The end nodes are one point: they differ by rounding only, or
            // by far less than a step does.
            if !(seam.across <= 1e-6 * seam.scale || seam.across <= ANALYTIC_RATIO * seam.step) {
                return Err(not_whole(axis, &seam, &d));
            }
        }
        Ok(Periodic::new(inner, axes))
    }
}

/// The RMS change across a periodic border and between neighbours.
struct Seam {
    /// RMS |v(last) − v(first)| over the rows (columns) along the axis.
    across: f64,
    /// RMS |v(k + 1) − v(k)| over all neighbours along the axis.
    step: f64,
    /// The largest |v|.
    scale: f64,
}

/// [`Seam`] of an `nx` × `ny` lattice (x fastest) along `axis` (0: x),
/// over the finite values.
fn seam_change(nx: usize, ny: usize, data: &[DVec2], axis: usize) -> Seam {
    let at = |i: usize, j: usize| data[j * nx + i];
    let (n, m) = if axis == 0 { (nx, ny) } else { (ny, nx) };
    let node = |k: usize, l: usize| if axis == 0 { at(k, l) } else { at(l, k) };
    let (mut across, mut na, mut step, mut ns, mut scale) = (0.0, 0usize, 0.0, 0usize, 0.0f64);
    for l in 0..m {
        let d = (node(n - 1, l) - node(0, l)).length_squared();
        if d.is_finite() {
            across += d;
            na += 1;
        }
        for k in 0..n - 1 {
            let d = (node(k + 1, l) - node(k, l)).length_squared();
            if d.is_finite() {
                step += d;
                ns += 1;
            }
        }
        for k in 0..n {
            let v = node(k, l).length();
            if v.is_finite() {
                scale = scale.max(v);
            }
        }
    }
    Seam { across: (across / na.max(1) as f64).sqrt(), step: (step / ns.max(1) as f64).sqrt(), scale }
}

fn axis_name(axis: usize) -> &'static str {
    if axis == 0 { "x" } else { "y" }
}

fn not_whole(axis: usize, seam: &Seam, d: &Domain) -> String {
    let (lo, hi) = if axis == 0 { (d.xmin, d.xmax) } else { (d.ymin, d.ymax) };
    let ratio = if seam.step > 0.0 { format!("{:.1} times", seam.across / seam.step) } else { "infinitely".into() };
    format!(
        "[field] periodic: the field does not repeat along {a}: from {a} = {hi} to {a} = {lo} it changes {ratio} \
         as much as between neighbouring samples (a periodic axis must span whole periods: is the domain a \
         cut-out, or the period another length?)",
        a = axis_name(axis)
    )
}

/// The field of an `xs` × `ys` lattice of node values (x fastest) that
/// repeats along `axes`: the seam cell joining the last node to the first
/// is appended where the file stores each node once. `period`, where given
/// (`[field] domain` of a uniform grid), is one period along the periodic
/// axes and the node span along the others; else the coordinates are the
/// file's and the seam cell is as wide as the mean of the first and last
/// cells.
pub fn lattice(
    path: &Path,
    mut xs: Vec<f64>,
    mut ys: Vec<f64>,
    mut data: Vec<DVec2>,
    axes: [bool; 2],
    period: Option<Domain>,
) -> Result<Box<dyn VectorField>, FieldError> {
    let (nx, ny) = (xs.len(), ys.len());
    if nx < 2 || ny < 2 || data.len() != nx * ny {
        return Err(FieldError::file(path, format!("grid of {nx}x{ny} nodes: at least 2x2 needed")));
    }
    let mut repeats = [false; 2];
    for axis in 0..2 {
        if !axes[axis] {
            continue;
        }
        let seam = seam_change(nx, ny, &data, axis);
        repeats[axis] = seam.across <= 1e-6 * seam.scale;
        // (NaN across the seam fails too.)
        let whole = seam.across <= SEAM_RATIO * seam.step;
        if !repeats[axis] && !whole {
            let d = Domain::new(xs[0], ys[0], xs[nx - 1], ys[ny - 1]);
            return Err(FieldError::file(path, not_whole(axis, &seam, &d)));
        }
    }
    if let Some(d) = period {
        let spread = |n: usize, lo: f64, hi: f64, cells: usize| -> Vec<f64> {
            (0..n).map(|i| lo + (hi - lo) * i as f64 / cells as f64).collect()
        };
        let cells = |axis: usize, n: usize| if axes[axis] && !repeats[axis] { n } else { n - 1 };
        xs = spread(nx, d.xmin, d.xmax, cells(0, nx));
        ys = spread(ny, d.ymin, d.ymax, cells(1, ny));
    }
    let seam_step = |a: &[f64]| {
        let n = a.len();
        0.5 * ((a[1] - a[0]) + (a[n - 1] - a[n - 2]))
    };
    if axes[0] && !repeats[0] {
        let next = match period {
            Some(d) => d.xmax,
            None => xs[nx - 1] + seam_step(&xs),
        };
        xs.push(next);
        let mut out = Vec::with_capacity((nx + 1) * ny);
        for row in data.chunks_exact(nx) {
            out.extend_from_slice(row);
            out.push(row[0]);
        }
        data = out;
    }
    let nx = xs.len();
    if axes[1] && !repeats[1] {
        let next = match period {
            Some(d) => d.ymax,
            None => ys[ny - 1] + seam_step(&ys),
        };
        ys.push(next);
        let first: Vec<DVec2> = data[..nx].to_vec();
        data.extend(first);
    }
    let inner = Rectilinear::build(xs, ys, data).map_err(|m| FieldError::file(path, m))?;
    Ok(Box::new(Periodic::new(inner, axes)))
}

impl VectorField for Periodic {
    fn domain(&self) -> Domain {
        self.domain
    }
    fn sample(&self, p: DVec2) -> Option<DVec2> {
        self.inner.sample(self.domain.wrap(p, self.axes))
    }
    fn sample_lattice(&self, xs: &[f64], ys: &[f64]) -> Vec<Option<DVec2>> {
        let d = &self.domain;
        let inside = |a: &[f64], lo: f64, hi: f64| a.iter().all(|v| (lo..=hi).contains(v));
        if inside(xs, d.xmin, d.xmax) && inside(ys, d.ymin, d.ymax) {
            return self.inner.sample_lattice(xs, ys);
        }
        ys.iter().flat_map(|&y| xs.iter().map(move |&x| self.sample(DVec2::new(x, y)))).collect()
    }
    fn zero_candidates(&self, offset: DVec2) -> Option<(Vec<ZeroCandidate>, f64)> {
        self.inner.zero_candidates(offset)
    }
    fn periodic(&self) -> [bool; 2] {
        self.axes
    }
    fn resolution(&self) -> Option<[usize; 2]> {
        self.inner.resolution()
    }
    fn topology_cells(&self) -> [usize; 2] {
        self.inner.topology_cells()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    /// Taylor–Green cells over one period [0, 2π)², `n` nodes a side, each
    /// node once (as a spectral solver writes them).
    fn taylor_green(n: usize, extent: f64) -> (Vec<f64>, Vec<f64>, Vec<DVec2>) {
        let h = extent / n as f64;
        let c: Vec<f64> = (0..n).map(|i| i as f64 * h).collect();
        let data = (0..n * n)
            .map(|k| {
                let (x, y) = (c[k % n], c[k / n]);
                DVec2::new(x.sin() * y.cos(), -x.cos() * y.sin())
            })
            .collect();
        (c.clone(), c, data)
    }

    #[test]
    fn a_periodic_grid_interpolates_across_its_seam() {
        let (xs, ys, data) = taylor_green(32, TAU);
        let f = lattice(Path::new("tg.npy"), xs, ys, data, [true, true], None).unwrap();
        let d = f.domain();
        assert!((d.width() - TAU).abs() < 1e-12 && (d.height() - TAU).abs() < 1e-12, "{d:?}");
        assert_eq!(f.periodic(), [true, true]);
        // Across the seam cell and a period away the field is the formula's.
        for p in
            [DVec2::new(TAU - 0.05, 1.0), DVec2::new(-0.05, 1.0), DVec2::new(0.3, TAU + 0.3), DVec2::new(7.0, -4.0)]
        {
            let v = f.sample(p).unwrap();
            let exact = DVec2::new(p.x.sin() * p.y.cos(), -p.x.cos() * p.y.sin());
            assert!((v - exact).length() < 0.02, "{p}: {v} vs {exact}");
        }
    }

    #[test]
    fn a_cut_out_is_refused_and_a_repeated_end_column_is_kept() {
        // 3/4 of a period: the seam jumps.
        let (xs, ys, data) = taylor_green(32, 0.75 * TAU);
        let e = lattice(Path::new("cut.npy"), xs.clone(), ys.clone(), data.clone(), [true, false], None).err().unwrap();
        assert!(e.to_string().contains("cut.npy: [field] periodic: the field does not repeat along x"), "{e}");
        // Periodic along y only is refused too (y spans 3/4 of a period).
        assert!(lattice(Path::new("cut.npy"), xs, ys, data, [false, true], None).is_err());
        // The end point stored twice: 33 nodes over [0, 2π], taken as is.
        let n = 33;
        let c: Vec<f64> = (0..n).map(|i| TAU * i as f64 / (n - 1) as f64).collect();
        let data =
            (0..n * n).map(|k| DVec2::new(c[k % n].sin() * c[k / n].cos(), -c[k % n].cos() * c[k / n].sin())).collect();
        let f = lattice(Path::new("end.npy"), c.clone(), c, data, [true, true], None).unwrap();
        assert!((f.domain().width() - TAU).abs() < 1e-12);
        assert_eq!(f.resolution(), Some([33, 33]));
    }

    #[test]
    fn a_domain_key_is_one_period() {
        let (xs, ys, data) = taylor_green(16, TAU);
        let d = Domain::new(0.0, 0.0, 1.0, 2.0);
        let f = lattice(Path::new("tg.npy"), xs, ys, data, [true, false], Some(d)).unwrap();
        assert_eq!(f.domain(), d);
        // Node 15 at x = 15/16, the seam cell from there to 1 (= node 0).
        let a = f.sample(DVec2::new(15.0 / 16.0, 0.0)).unwrap();
        let b = f.sample(DVec2::new(1.0, 0.0)).unwrap();
        let c = f.sample(DVec2::new(0.0, 0.0)).unwrap();
        assert!((a.x - (15.0 * TAU / 16.0).sin()).abs() < 1e-12, "{a}");
        assert_eq!(b, c);
    }

    struct Cells(Domain);
    impl VectorField for Cells {
        fn domain(&self) -> Domain {
            self.0
        }
        fn sample(&self, p: DVec2) -> Option<DVec2> {
            self.0.contains(p).then(|| DVec2::new(p.x.sin() * p.y.cos(), -p.x.cos() * p.y.sin()))
        }
    }

    #[test]
    fn formulas_must_span_whole_periods() {
        let whole = Periodic::analytic(Box::new(Cells(Domain::new(0.0, 0.0, TAU, TAU))), [true, true]).unwrap();
        assert!(whole.sample(DVec2::new(TAU + 1.0, -2.0)).is_some());
        // 2π rounded to 6 digits still passes; 5.0 does not.
        assert!(
            Periodic::analytic(Box::new(Cells(Domain::new(0.0, 0.0, (TAU * 1e6).round() / 1e6, 1.0))), [true, false])
                .is_ok()
        );
        let e = Periodic::analytic(Box::new(Cells(Domain::new(0.0, 0.0, 5.0, 1.0))), [true, false]).err().unwrap();
        assert!(e.contains("does not repeat along x"), "{e}");
    }
}
