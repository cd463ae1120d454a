//! Vector field topology: the critical points of a 2D field, their
//! classification by the Jacobian, and the separatrices of the saddles. This is
//! the topological skeleton the paper draws first (docs/architecture.md: "separatrices
//! first, then Jobard–Lefer"), so that the evenly spaced streamlines placed
//! afterwards never hide where the flow splits.
//!
//! Critical points are searched cell by cell on the field's `topology_cells()`
//! lattice (a grid's own cells, where the field is exactly bilinear): a cell is
//! skipped when u or v keeps one strict sign at its four corners; otherwise the
//! zeros of the bilinear interpolant of the corner values are solved in closed
//! form (the system reduces to a quadratic in one local coordinate) and then
//! refined by Newton's method on the true field. Classification follows the
//! classic linear analysis (Helman & Hesselink): the signs of det J and tr J and
//! of the discriminant tr² − 4 det pick saddle, node, spiral or center.
//! Separatrices are the four streamlines leaving each saddle along its
//! eigenvectors: the unstable ones traced forward, the stable ones backward,
//! with [`integrate::trace`] (RK4 on the normalized field, arclength steps).
//!
//! Zeros that are not isolated (a whole curve where the field vanishes) are
//! not critical points in this sense and are not reported; nor are zeros of
//! even multiplicity where neither component changes sign over a cell (u = x²),
//! which the sign test cannot see.

use std::collections::HashMap;

use glam::DVec2;

use crate::field::{Domain, VectorField};
use crate::integrate::{self, Stop, TraceParams};

/// Step of the finite-difference Jacobian, as a fraction of the cell size: the
/// central-difference truncation error (∝ step²) and the rounding error
/// (∝ machine ε / step) are then both around 1e-8 relative or below.
const JACOBIAN_STEP: f64 = 1e-4;
/// Newton iterations: quadratic convergence needs ~5 from a bilinear start;
/// the rest give degenerate (linearly converging) zeros a chance.
const NEWTON_STEPS: usize = 30;
/// Newton has converged when its step is below this fraction of a cell.
const NEWTON_CONVERGED: f64 = 1e-10;
/// How far outside its cell (in cells) a bilinear zero still seeds Newton, and
/// a converged zero is still kept. The interpolant's zero and the true zero can
/// fall on opposite sides of a cell edge; both cells then reach the true zero
/// and deduplication keeps one.
const CANDIDATE_SLACK: f64 = 0.5;
/// An unrefined zero (Newton did not converge) counts only inside its own cell,
/// with this tolerance (in cells) for zeros on the edges.
const INSIDE_TOLERANCE: f64 = 1e-9;
/// Zeros closer than this fraction of the domain size are one critical point
/// (a zero on a shared edge or corner is found by every cell that touches it).
const DEDUP_TOLERANCE: f64 = 1e-6;
/// Rounding margin of the closed-form bilinear solve, on coefficients
/// normalized to at most 1 in magnitude.
const BILINEAR_EPS: f64 = 1e-12;

/// A node value below this fraction of its cell's largest component counts
/// as zero in the sign test (rounding of a formula that is 0 there).
const ROUNDING_ZERO: f64 = 1e-10;
/// Searching more cells than this per axis is refused silently (clamped): it
/// bounds the work on absurd `topology_cells()` answers.
const MAX_CELLS_PER_AXIS: usize = 1 << 16;

/// |det J| ≤ this · ‖J‖²_F is a degenerate (non-hyperbolic, det ≈ 0) point:
/// the eigenvalue ratio is then below ~1e-6, far above the ~1e-8 relative
/// error of the finite-difference Jacobian. [`critical_points`] also calls a
/// zero degenerate where ‖J‖_F is below this times the steepest gradient seen
/// on its lattice: there J vanishes with the field (a monkey saddle, x³), and
/// the J measured at the refined zero, a rounding distance away, means nothing.
pub(crate) const DEGENERATE_TOLERANCE: f64 = 1e-6;
/// A complex pair with |Re λ| ≤ this · |Im λ| is a center. A linear spiral
/// grows its radius by exp(2π Re/Im) per turn, so 0.01 means under 6.5 % per
/// turn: visually closed orbits. It also absorbs the spurious divergence that
/// bilinear interpolation gives divergence-free data (O(cell size)).
pub(crate) const CENTER_TOLERANCE: f64 = 0.01;
/// tr² − 4 det ≥ −this · (tr² + 4 |det|) counts as real (repeated) eigenvalues:
/// a star node (J = λI) has a discriminant of exactly 0 and rounding must not
/// turn it into a spiral.
pub(crate) const REPEATED_TOLERANCE: f64 = 1e-6;

/// What kind of critical point: the linear flow its Jacobian describes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CriticalKind {
    /// det < 0: two real eigenvalues of opposite sign.
    Saddle,
    /// det > 0, complex eigenvalues with (nearly) zero real part: closed orbits.
    Center,
    /// det > 0, real eigenvalues, both positive: repelling node.
    Source,
    /// det > 0, real eigenvalues, both negative: attracting node.
    Sink,
    /// Complex eigenvalues with positive real part.
    SpiralSource,
    /// Complex eigenvalues with negative real part.
    SpiralSink,
    /// det ≈ 0 (or J ≈ 0): not hyperbolic, the linear analysis says nothing.
    Degenerate,
}

/// One eigenvalue of the Jacobian, `re + i·im`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Eigenvalue {
    pub re: f64,
    pub im: f64,
}

/// An isolated zero of the field.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct CriticalPoint {
    pub pos: DVec2,
    pub kind: CriticalKind,
    /// Row-major: `[[∂u/∂x, ∂u/∂y], [∂v/∂x, ∂v/∂y]]`.
    pub jacobian: [[f64; 2]; 2],
    /// Real eigenvalues in descending order; a complex pair with `im > 0` first.
    pub eigenvalues: [Eigenvalue; 2],
    /// Unit eigenvectors of real eigenvalues, in the order of `eigenvalues`:
    /// for a saddle the unstable direction (e1, λ > 0) then the stable one
    /// (e2, λ < 0). `None` for complex eigenvalues and degenerate points.
    pub eigenvectors: Option<[DVec2; 2]>,
}

impl CriticalPoint {
    /// Classifies a zero at `pos` by its Jacobian (row-major, see `jacobian`).
    pub(crate) fn from_jacobian(pos: DVec2, jacobian: [[f64; 2]; 2]) -> CriticalPoint {
        let [[a, b], [c, d]] = jacobian;
        let tr = a + d;
        let det = a * d - b * c;
        let norm2 = a * a + b * b + c * c + d * d;
        let disc = tr * tr - 4.0 * det;
        let mut cp = CriticalPoint {
            pos,
            kind: CriticalKind::Degenerate,
            jacobian,
            eigenvalues: [Eigenvalue { re: 0.0, im: 0.0 }; 2],
            eigenvectors: None,
        };
        if !(norm2 > 0.0 && norm2.is_finite() && det.is_finite()) {
            return cp;
        }
        let real = disc >= -REPEATED_TOLERANCE * (tr * tr + 4.0 * det.abs());
        let (l1, l2) = if real {
            // Without cancellation: q has the sign of tr, the other root is det / q.
            let sq = disc.max(0.0).sqrt();
            let q = (tr + if tr >= 0.0 { sq } else { -sq }) / 2.0;
            let (l1, l2) = if q != 0.0 { (q, det / q) } else { (0.0, 0.0) };
            let (l1, l2) = if l1 >= l2 { (l1, l2) } else { (l2, l1) };
            cp.eigenvalues = [Eigenvalue { re: l1, im: 0.0 }, Eigenvalue { re: l2, im: 0.0 }];
            (l1, l2)
        } else {
            let (re, im) = (tr / 2.0, (-disc).sqrt() / 2.0);
            cp.eigenvalues = [Eigenvalue { re, im }, Eigenvalue { re, im: -im }];
            (re, re)
        };
        if det.abs() <= DEGENERATE_TOLERANCE * norm2 {
            return cp;
        }
        cp.kind = match (real, det < 0.0) {
            (_, true) => CriticalKind::Saddle,
            (true, false) if tr > 0.0 => CriticalKind::Source,
            (true, false) => CriticalKind::Sink,
            (false, false) if tr.abs() / 2.0 <= CENTER_TOLERANCE * cp.eigenvalues[0].im => CriticalKind::Center,
            (false, false) if tr > 0.0 => CriticalKind::SpiralSource,
            (false, false) => CriticalKind::SpiralSink,
        };
        if real {
            cp.eigenvectors = Some([eigenvector(jacobian, l1, DVec2::X), eigenvector(jacobian, l2, DVec2::Y)]);
        }
        cp
    }
}

/// A unit eigenvector of `j` for the real eigenvalue `l`: the larger of the two
/// rows of (J − λI) rotated by 90°. `fallback` where J = λI (every vector is one).
fn eigenvector(j: [[f64; 2]; 2], l: f64, fallback: DVec2) -> DVec2 {
    let [[a, b], [c, d]] = j;
    let r1 = DVec2::new(b, l - a);
    let r2 = DVec2::new(l - d, c);
    let v = if r1.length_squared() >= r2.length_squared() { r1 } else { r2 };
    let scale = (a * a + b * b + c * c + d * d).sqrt();
    if v.length() > 1e-9 * scale && v.is_finite() { v.normalize() } else { fallback }
}

/// The search lattice: `n` cells over `domain`.
struct Cells {
    domain: Domain,
    n: [usize; 2],
    size: DVec2,
}

impl Cells {
    fn of(field: &dyn VectorField) -> Option<Cells> {
        let domain = field.domain();
        domain.check().ok()?;
        let n = field.topology_cells().map(|k| k.clamp(1, MAX_CELLS_PER_AXIS));
        let size = DVec2::new(domain.width() / n[0] as f64, domain.height() / n[1] as f64);
        (size.x > 0.0 && size.y > 0.0).then_some(Cells { domain, n, size })
    }

    /// Node (i, j) of the lattice; the last node sits exactly on the far edge.
    fn node(&self, i: usize, j: usize) -> DVec2 {
        let d = &self.domain;
        let x = if i >= self.n[0] { d.xmax } else { d.xmin + d.width() * i as f64 / self.n[0] as f64 };
        let y = if j >= self.n[1] { d.ymax } else { d.ymin + d.height() * j as f64 / self.n[1] as f64 };
        DVec2::new(x, y)
    }
}

fn fd_jacobian(field: &dyn VectorField, p: DVec2, h: DVec2) -> Option<[[f64; 2]; 2]> {
    let f0 = field.sample(p);
    let partial = |d: DVec2| -> Option<DVec2> {
        let len = d.length();
        match (field.sample(p + d), field.sample(p - d)) {
            (Some(a), Some(b)) => Some((a - b) / (2.0 * len)),
            (Some(a), None) => Some((a - f0?) / len),
            (None, Some(b)) => Some((f0? - b) / len),
            (None, None) => None,
        }
    };
    let dx = partial(DVec2::new(h.x, 0.0))?;
    let dy = partial(DVec2::new(0.0, h.y))?;
    let j = [[dx.x, dy.x], [dx.y, dy.y]];
    j.iter().flatten().all(|v| v.is_finite()).then_some(j)
}

/// The isolated zeros of `field`, classified, sorted by y then x. See the
/// module notes for the search; each zero is reported once.
pub fn critical_points(field: &dyn VectorField) -> Vec<CriticalPoint> {
    let Some(cells) = Cells::of(field) else {
        return Vec::new();
    };
    let h = cells.size * JACOBIAN_STEP;
    let [cx, cy] = cells.n;
    // Rows of nodes, sampled a band of rows at a time (sample_lattice).
    let xs: Vec<f64> = (0..=cx).map(|i| cells.node(i, 0).x).collect();
    let ys: Vec<f64> = (0..=cy).map(|j| cells.node(0, j).y).collect();
    let mut band: (usize, usize, Vec<Option<DVec2>>) = (0, 0, Vec::new());
    let mut row = |j: usize| {
        if j >= band.0 + band.1 {
            let n = 64.min(cy + 1 - j);
            band = (j, n, field.sample_lattice(&xs, &ys[j..j + n]));
        }
        band.2[(j - band.0) * (cx + 1)..(j - band.0 + 1) * (cx + 1)].to_vec()
    };
    let mut found: Vec<(DVec2, f64)> = Vec::new();
    // The steepest gradient the lattice sees, for "J ≈ 0" (see DEGENERATE_TOLERANCE).
    let mut gradient_scale = 0.0_f64;
    // Fields on cells of their own (meshes) say where their zeros may be.
    let own = field.zero_candidates(DVec2::ZERO);
    if let Some((candidates, g)) = &own {
        gradient_scale = *g;
        for c in candidates {
            let size = c.size.max(DVec2::splat(1e-300));
            found.extend(refine(
                field,
                &cells.domain,
                c.origin,
                size,
                (c.guess - c.origin) / size,
                size * JACOBIAN_STEP,
            ));
        }
    }
    let mut below = if own.is_none() { row(0) } else { Vec::new() };
    for j in 0..if own.is_none() { cy } else { 0 } {
        let above = row(j + 1);
        for i in 0..cx {
            let (Some(f00), Some(f10), Some(f01), Some(f11)) = (below[i], below[i + 1], above[i], above[i + 1]) else {
                continue;
            };
            let corners = [f00, f10, f01, f11];
            let g = ((f10 - f00).length() / cells.size.x).max((f01 - f00).length() / cells.size.y);
            if g.is_finite() {
                gradient_scale = gradient_scale.max(g);
            }
            // Values at rounding level of the cell's largest count as zero
            // (sin 2π is −2.4e-16, not 0: a zero on the border or on a node
            // line must not be skipped for it).
            let zero = ROUNDING_ZERO * corners.iter().fold(0.0_f64, |m, f| m.max(f.abs().max_element()));
            if same_strict_sign(corners.map(|f| f.x), zero) || same_strict_sign(corners.map(|f| f.y), zero) {
                continue;
            }
            let origin = cells.node(i, j);
            let size = cells.node(i + 1, j + 1) - origin;
            for st in bilinear_zeros(corners) {
                found.extend(refine(field, &cells.domain, origin, size, st, h));
            }
        }
        below = above;
    }

    // One point per zero: the most accurate (smallest |v|) of each cluster.
    found.sort_by(|a, b| a.1.total_cmp(&b.1));
    let tol = (DEDUP_TOLERANCE * cells.domain.width().max(cells.domain.height())).min(1e-3 * cells.size.min_element());
    let mut kept = PointGrid::new(cells.domain.min(), tol);
    let mut points: Vec<DVec2> = Vec::new();
    for (p, _) in found {
        if kept.near(p).any(|k| (points[k] - p).length() <= tol) {
            continue;
        }
        kept.insert(p, points.len());
        points.push(p);
    }
    let mut out: Vec<CriticalPoint> = points
        .into_iter()
        .filter_map(|p| {
            let j = fd_jacobian(field, p, h)?;
            let mut cp = CriticalPoint::from_jacobian(p, j);
            let norm = j.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
            if norm <= DEGENERATE_TOLERANCE * gradient_scale {
                // A higher-order zero (J vanishes with the field, as at a monkey saddle).
                (cp.kind, cp.eigenvectors) = (CriticalKind::Degenerate, None);
            }
            Some(cp)
        })
        .collect();
    out.sort_by(|a, b| a.pos.y.total_cmp(&b.pos.y).then(a.pos.x.total_cmp(&b.pos.x)));
    out
}

/// True when all four values are > `zero`, or all < −`zero` (no zero of the
/// bilinear interpolant is then possible in the cell).
fn same_strict_sign(v: [f64; 4], zero: f64) -> bool {
    v.iter().all(|&x| x > zero) || v.iter().all(|&x| x < -zero)
}

/// Zeros (s, t) of the bilinear interpolant of the corner values
/// `[f(0,0), f(1,0), f(0,1), f(1,1)]`, for s, t within `CANDIDATE_SLACK` of [0, 1].
///
/// With u = a0 + a1 s + a2 t + a3 s t and v likewise in b, each equation is
/// linear in s: s = −(a0 + a2 t)/(a1 + a3 t) = −(b0 + b2 t)/(b1 + b3 t), and
/// cross-multiplying leaves a quadratic in t. The same is done with s and t
/// swapped, so that a root where both denominators vanish (the equations
/// then say nothing about s) is still found from the other side; duplicates
/// are merged later.
fn bilinear_zeros(c: [DVec2; 4]) -> Vec<DVec2> {
    let [f00, f10, f01, f11] = c;
    let coef = |g: fn(DVec2) -> f64| [g(f00), g(f10) - g(f00), g(f01) - g(f00), g(f00) - g(f10) - g(f01) + g(f11)];
    // A component zero on the whole cell gives a curve of zeros, not a point.
    let (Some(a), Some(b)) = (normalized(coef(|f| f.x)), normalized(coef(|f| f.y))) else {
        return Vec::new();
    };
    let swap = |k: [f64; 4]| [k[0], k[2], k[1], k[3]];
    let mut out = Vec::new();
    for (t, s) in eliminate(a, b) {
        out.push(DVec2::new(s, t));
    }
    for (s, t) in eliminate(swap(a), swap(b)) {
        out.push(DVec2::new(s, t));
    }
    let range = -CANDIDATE_SLACK..=1.0 + CANDIDATE_SLACK;
    let bilinear = |k: [f64; 4], p: DVec2| k[0] + k[1] * p.x + k[2] * p.y + k[3] * p.x * p.y;
    out.retain(|&p| {
        range.contains(&p.x) && range.contains(&p.y) && bilinear(a, p).abs() <= 1e-8 && bilinear(b, p).abs() <= 1e-8
    });
    out
}

/// The coefficients scaled to a largest magnitude of 1; `None` when all are 0
/// (or not finite).
fn normalized(k: [f64; 4]) -> Option<[f64; 4]> {
    let m = k.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    (m > 0.0 && m.is_finite() && k.iter().all(|x| x.is_finite())).then(|| k.map(|x| x / m))
}

/// Eliminates the first coordinate s of u = a0 + a1 s + a2 t + a3 s t = 0,
/// v = b0 + … = 0: returns (t, s) pairs.
fn eliminate(a: [f64; 4], b: [f64; 4]) -> Vec<(f64, f64)> {
    let qa = a[2] * b[3] - b[2] * a[3];
    let qb = a[0] * b[3] + a[2] * b[1] - b[0] * a[3] - b[2] * a[1];
    let qc = a[0] * b[1] - b[0] * a[1];
    let mut out = Vec::new();
    for t in quadratic_roots(qa, qb, qc) {
        // s from whichever equation depends on s more strongly.
        let (du, dv) = (a[1] + a[3] * t, b[1] + b[3] * t);
        let (num, den) = if du.abs() >= dv.abs() { (-(a[0] + a[2] * t), du) } else { (-(b[0] + b[2] * t), dv) };
        if den.abs() > BILINEAR_EPS {
            out.push((t, num / den));
        }
    }
    out
}

/// Real roots of A t² + B t + C = 0, handling the linear and constant cases:
/// a quadratic term below rounding level is dropped (its far root is outside
/// any cell), an identically zero polynomial has no isolated roots, and a
/// discriminant just below 0 (a double root) is taken as 0.
fn quadratic_roots(qa: f64, qb: f64, qc: f64) -> Vec<f64> {
    let m = qa.abs().max(qb.abs()).max(qc.abs());
    if !(m > BILINEAR_EPS * BILINEAR_EPS && m.is_finite()) {
        return Vec::new();
    }
    let (qa, qb, qc) = (qa / m, qb / m, qc / m);
    if qa.abs() <= BILINEAR_EPS {
        return if qb.abs() > BILINEAR_EPS { vec![-qc / qb] } else { Vec::new() };
    }
    let mut disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        if disc < -BILINEAR_EPS * (qb * qb + (4.0 * qa * qc).abs()) {
            return Vec::new();
        }
        disc = 0.0;
    }
    // Numerically stable form: q has the sign of B, roots q/A and C/q.
    let q = -0.5 * (qb + if qb >= 0.0 { disc.sqrt() } else { -disc.sqrt() });
    if q == 0.0 {
        return vec![0.0];
    }
    vec![q / qa, qc / q]
}

/// Newton-refines a bilinear zero (local coordinates `st` of the cell at
/// `origin` of extent `size`) on the true field. Returns the zero and |v|
/// there, or `None` when it belongs to another cell or is no zero.
fn refine(
    field: &dyn VectorField,
    domain: &Domain,
    origin: DVec2,
    size: DVec2,
    st: DVec2,
    h: DVec2,
) -> Option<(DVec2, f64)> {
    let inside = |p: DVec2, slack: f64| {
        let q = (p - origin) / size;
        q.x >= -slack && q.y >= -slack && q.x <= 1.0 + slack && q.y <= 1.0 + slack
    };
    let start = clamp_to(domain, origin + st * size);
    let start_res = field.sample(start)?.length();
    let (best, best_res, converged) = newton(field, domain, start, start_res, size, h);
    if converged {
        return (inside(best, CANDIDATE_SLACK) && best_res.is_finite()).then_some((best, best_res));
    }
    let (p, r) = if best_res < start_res { (best, best_res) } else { (start, start_res) };
    (inside(p, INSIDE_TOLERANCE) && r.is_finite()).then_some((p, r))
}

fn clamp_to(d: &Domain, p: DVec2) -> DVec2 {
    DVec2::new(p.x.clamp(d.xmin, d.xmax), p.y.clamp(d.ymin, d.ymax))
}

/// Newton's method with a finite-difference Jacobian, kept inside the domain.
/// Returns the point of smallest |v| seen, |v| there, and whether the last
/// (unclamped) step fell below `NEWTON_CONVERGED` of a cell. It gives up when
/// J is singular, the field is undefined, or it wanders two cells away.
fn newton(
    field: &dyn VectorField,
    domain: &Domain,
    start: DVec2,
    start_res: f64,
    size: DVec2,
    h: DVec2,
) -> (DVec2, f64, bool) {
    let (mut p, mut best, mut best_res) = (start, start, start_res);
    let Some(mut f) = field.sample(p) else {
        return (best, best_res, false);
    };
    for _ in 0..NEWTON_STEPS {
        if f == DVec2::ZERO {
            return (p, 0.0, true);
        }
        let Some([[a, b], [c, d]]) = fd_jacobian(field, p, h) else {
            break;
        };
        let det = a * d - b * c;
        if !(det.abs() > 0.0 && det.is_finite()) {
            break;
        }
        let dp = -DVec2::new(d * f.x - b * f.y, a * f.y - c * f.x) / det;
        if !dp.is_finite() {
            break;
        }
        let q = clamp_to(domain, p + dp);
        let Some(fq) = field.sample(q) else {
            break;
        };
        (p, f) = (q, fq);
        let res = f.length();
        if res < best_res {
            (best, best_res) = (p, res);
        }
        if (dp / size).abs().max_element() < NEWTON_CONVERGED {
            return (best, best_res, true);
        }
        if ((p - start) / size).abs().max_element() > 2.0 {
            break;
        }
    }
    (best, best_res, false)
}

/// A uniform hash grid of points, for "is any point within `cell` of p".
struct PointGrid {
    origin: DVec2,
    cell: f64,
    buckets: HashMap<(i64, i64), Vec<usize>>,
}

impl PointGrid {
    fn new(origin: DVec2, cell: f64) -> PointGrid {
        PointGrid { origin, cell, buckets: HashMap::new() }
    }

    fn key(&self, p: DVec2) -> (i64, i64) {
        let k = ((p - self.origin) / self.cell).floor();
        // `as` saturates (NaN gives 0): never a panic, at worst a crowded bucket.
        (k.x as i64, k.y as i64)
    }

    fn insert(&mut self, p: DVec2, index: usize) {
        self.buckets.entry(self.key(p)).or_default().push(index);
    }

    /// Indices of every point within `cell` of `p` (and possibly a few more).
    fn near(&self, p: DVec2) -> impl Iterator<Item = usize> + '_ {
        let (kx, ky) = self.key(p);
        (-1_i64..=1).flat_map(move |dy| {
            (-1_i64..=1).flat_map(move |dx| {
                let key = (kx.saturating_add(dx), ky.saturating_add(dy));
                self.buckets.get(&key).into_iter().flatten().copied()
            })
        })
    }
}

/// How separatrices are traced.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SeparatrixParams {
    /// RK4 step (arclength).
    pub step: f64,
    /// Longest separatrix.
    pub max_length: f64,
    /// A separatrix ends when it comes this close to a critical point (other
    /// than its own saddle, or its own saddle after having left this radius).
    pub critical_radius: f64,
    /// Distance of the seeds from the saddle along its eigenvectors: small
    /// against `step`, so the seeds lie on the linearized manifolds.
    pub eps: f64,
}

impl SeparatrixParams {
    /// Defaults scaled to the domain: 1000 steps across it, at most twice
    /// round its perimeter, ending 2 steps from critical points, seeds 1e-3
    /// of a step from the saddle.
    pub fn for_domain(domain: &Domain) -> SeparatrixParams {
        let step = 1e-3 * domain.width().max(domain.height());
        SeparatrixParams {
            step,
            max_length: 4.0 * (domain.width() + domain.height()),
            critical_radius: 2.0 * step,
            eps: 1e-3 * step,
        }
    }

    /// Checks every value is finite, `step`, `max_length` and `eps` positive,
    /// `eps < step`, and at most 1e7 steps per separatrix.
    pub fn check(&self) -> Result<(), String> {
        let SeparatrixParams { step, max_length, critical_radius, eps } = *self;
        if ![step, max_length, critical_radius, eps].iter().all(|v| v.is_finite()) {
            return Err(format!("separatrix parameters {self:?} must be finite"));
        }
        if !(step > 0.0 && max_length > 0.0 && eps > 0.0 && critical_radius >= 0.0) {
            return Err(format!(
                "separatrix step {step}, max_length {max_length}, eps {eps} must be > 0, \
                 critical_radius {critical_radius} >= 0"
            ));
        }
        if eps >= step {
            return Err(format!("separatrix eps {eps} must be smaller than the step {step}"));
        }
        if max_length / step > 1e7 {
            return Err(format!("separatrix max_length {max_length} is more than 1e7 steps of {step}"));
        }
        Ok(())
    }
}

/// One separatrix: a streamline from a saddle along one of its eigenvectors.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Separatrix {
    /// Index of its saddle in the critical points it was traced from.
    pub saddle: usize,
    /// From the saddle position itself to the end; a separatrix that ran into
    /// a (non-center) critical point ends exactly on it, so a homoclinic one
    /// ends on its own saddle.
    pub points: Vec<DVec2>,
    /// True for the unstable separatrices (traced forward, along ±e1), false
    /// for the stable ones (traced backward, along ±e2).
    pub forward: bool,
    /// Why it ended; `CriticalPoint` also when it came within `critical_radius`
    /// of one. `Closed` (it returned to its seed) ends on the saddle too.
    pub stop: Stop,
}

/// The separatrices of every saddle in `points`: four per saddle (fewer where
/// a seed falls outside the domain, as on a border saddle). Empty when
/// `params` fail [`SeparatrixParams::check`].
///
/// Each trace also stops where |v| falls to a tenth of its value at the seed:
/// |v| grows as a separatrix leaves its saddle, so this happens only at a zero
/// the search did not report (a degenerate one); known zeros stop it first,
/// through `critical_radius`.
pub fn separatrices(field: &dyn VectorField, points: &[CriticalPoint], params: &SeparatrixParams) -> Vec<Separatrix> {
    let domain = field.domain();
    if params.check().is_err() || domain.check().is_err() {
        return Vec::new();
    }
    let radius = params.critical_radius;
    let mut grid = PointGrid::new(domain.min(), radius.max(1e-9 * domain.width().max(domain.height())));
    for (k, cp) in points.iter().enumerate() {
        grid.insert(cp.pos, k);
    }
    let mut out = Vec::new();
    for (index, cp) in points.iter().enumerate() {
        let (CriticalKind::Saddle, Some([e1, e2])) = (cp.kind, cp.eigenvectors) else {
            continue;
        };
        for (e, forward) in [(e1, true), (-e1, true), (e2, false), (-e2, false)] {
            let seed = cp.pos + e * params.eps;
            if !domain.opened(field.periodic()).contains(seed) {
                continue;
            }
            let Some(v) = field.sample(seed) else {
                continue;
            };
            let speed = v.length();
            if !(speed > 0.0 && speed.is_finite()) {
                continue;
            }
            let trace_params = TraceParams {
                step: params.step,
                max_length: params.max_length,
                min_speed: 0.1 * speed,
                detect_loops: true,
            };
            let mut left_home = false;
            let mut hit: Option<usize> = None;
            let stop_test = |p: DVec2| {
                if radius <= 0.0 {
                    return false;
                }
                if (p - cp.pos).length() > radius {
                    left_home = true;
                }
                let near = grid
                    .near(p)
                    .filter(|&k| (k != index || left_home) && (points[k].pos - p).length() <= radius)
                    .min_by(|&a, &b| (points[a].pos - p).length().total_cmp(&(points[b].pos - p).length()));
                hit = near;
                near.is_some()
            };
            let dir = if forward { 1.0 } else { -1.0 };
            let (traced, mut stop) = integrate::trace(field, seed, dir, &trace_params, stop_test);
            let mut pts = Vec::with_capacity(traced.len() + 2);
            pts.push(cp.pos);
            pts.extend(traced);
            if let Some(k) = hit {
                stop = Stop::CriticalPoint;
                // Centers are never limit points: it only passed close by.
                if points[k].kind != CriticalKind::Center {
                    pts.push(points[k].pos);
                }
            } else if stop == Stop::Closed {
                // The loop returned to its seed, eps from the saddle: close it on the saddle.
                if let Some(last) = pts.last_mut() {
                    *last = cp.pos;
                }
            }
            out.push(Separatrix { saddle: index, points: pts, forward, stop });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::Grid;
    use std::f64::consts::PI;

    type FieldFn = fn(DVec2) -> DVec2;

    /// An analytic field `f(p - offset)` over `domain`, searched on `cells`.
    struct Analytic {
        domain: Domain,
        f: FieldFn,
        offset: DVec2,
        cells: [usize; 2],
    }

    impl VectorField for Analytic {
        fn domain(&self) -> Domain {
            self.domain
        }
        fn sample(&self, p: DVec2) -> Option<DVec2> {
            self.domain.contains(p).then(|| (self.f)(p - self.offset))
        }
        fn topology_cells(&self) -> [usize; 2] {
            self.cells
        }
    }

    fn square() -> Domain {
        Domain::new(-1.0, -1.0, 1.0, 1.0)
    }

    fn on_square(f: FieldFn) -> Analytic {
        Analytic { domain: square(), f, offset: DVec2::ZERO, cells: [256, 256] }
    }

    /// The cellular field on [−1.25, 1.25]², where all 13 zeros are inside and
    /// on nodes of the 320² search lattice (spacing 1/128).
    fn cellular_field() -> Analytic {
        Analytic { domain: Domain::new(-1.25, -1.25, 1.25, 1.25), f: cellular, offset: DVec2::ZERO, cells: [320, 320] }
    }

    /// `field` sampled onto an `nx`×`ny` node grid over its domain.
    fn sampled(field: &dyn VectorField, nx: usize, ny: usize) -> Grid {
        let d = field.domain();
        let mut data = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                let p = DVec2::new(
                    d.xmin + d.width() * i as f64 / (nx - 1) as f64,
                    d.ymin + d.height() * j as f64 / (ny - 1) as f64,
                );
                data.push(field.sample(p).unwrap());
            }
        }
        Grid::new(nx, ny, d, data).unwrap()
    }

    fn linear_saddle(p: DVec2) -> DVec2 {
        DVec2::new(p.x, -p.y)
    }
    /// ψ = y²/2 − x³/3 + 0.09 x, u = ∂ψ/∂y, v = −∂ψ/∂x: J = [[0, 1], [2x, 0]],
    /// det = −2x: a center at (−0.3, 0), a saddle at (0.3, 0) whose level set
    /// ψ = 0.018 = (x − 0.3)²(x + 0.6)/3 + y²/2 … loops round the center
    /// through x = −0.6 (homoclinic) and leaves through x = 1 at |y| = 0.7230.
    fn center_saddle(p: DVec2) -> DVec2 {
        DVec2::new(p.y, p.x * p.x - 0.09)
    }
    /// A saddle at (0.3, 0) whose left unstable separatrix runs along y = 0
    /// into a sink at (−0.3, 0).
    fn saddle_sink(p: DVec2) -> DVec2 {
        DVec2::new(p.x * p.x - 0.09, -p.y)
    }
    /// ψ = sin(πx) sin(πy): centers at (±½, ±½), saddles on {−1, 0, 1}².
    fn cellular(p: DVec2) -> DVec2 {
        DVec2::new(PI * (PI * p.x).sin() * (PI * p.y).cos(), -PI * (PI * p.x).cos() * (PI * p.y).sin())
    }
    fn source(p: DVec2) -> DVec2 {
        p
    }
    fn sink(p: DVec2) -> DVec2 {
        DVec2::new(-2.0 * p.x, -p.y)
    }
    fn spiral_source(p: DVec2) -> DVec2 {
        DVec2::new(0.3 * p.x - p.y, p.x + 0.3 * p.y)
    }
    fn spiral_sink(p: DVec2) -> DVec2 {
        DVec2::new(-0.3 * p.x - p.y, p.x - 0.3 * p.y)
    }
    fn center(p: DVec2) -> DVec2 {
        DVec2::new(-p.y, p.x)
    }

    fn kinds(points: &[CriticalPoint]) -> Vec<CriticalKind> {
        points.iter().map(|c| c.kind).collect()
    }

    fn length(points: &[DVec2]) -> f64 {
        points.windows(2).map(|w| (w[1] - w[0]).length()).sum()
    }

    #[test]
    fn classification_follows_det_trace_and_discriminant() {
        use CriticalKind::*;
        let table: [([[f64; 2]; 2], CriticalKind); 14] = [
            ([[1.0, 0.0], [0.0, -1.0]], Saddle),
            ([[1.0, 0.0], [0.0, 1.0]], Source), // star node: discriminant exactly 0
            ([[1.0, 1.0], [0.0, 1.0]], Source), // Jordan block
            ([[-2.0, 0.0], [0.0, -1.0]], Sink),
            ([[0.3, -1.0], [1.0, 0.3]], SpiralSource),
            ([[-0.3, -1.0], [1.0, -0.3]], SpiralSink),
            ([[0.0, -1.0], [1.0, 0.0]], Center),
            ([[0.005, -1.0], [1.0, 0.005]], Center), // Re/Im = 0.5 %: within CENTER_TOLERANCE
            ([[0.02, -1.0], [1.0, 0.02]], SpiralSource), // 2 %: a spiral
            ([[1.0, 0.0], [0.0, 0.0]], Degenerate),
            ([[1.0, 2.0], [2.0, 4.0 + 1e-9]], Degenerate),
            ([[0.0, 1.0], [-1e-9, 0.0]], Degenerate), // a sheared "center" with det ≈ 0
            ([[0.0; 2]; 2], Degenerate),
            ([[f64::NAN, 0.0], [0.0, 1.0]], Degenerate),
        ];
        for (j, kind) in table {
            assert_eq!(CriticalPoint::from_jacobian(DVec2::ZERO, j).kind, kind, "{j:?}");
        }
        // A skewed saddle: J e = λ e, e1 unstable, e2 stable, unit vectors.
        let j = [[1.0, 3.0], [0.0, -2.0]];
        let c = CriticalPoint::from_jacobian(DVec2::ZERO, j);
        assert_eq!(c.kind, Saddle);
        assert_eq!(c.eigenvalues.map(|e| (e.re, e.im)), [(1.0, 0.0), (-2.0, 0.0)]);
        let [e1, e2] = c.eigenvectors.unwrap();
        for (e, l) in [(e1, 1.0), (e2, -2.0)] {
            let je = DVec2::new(j[0][0] * e.x + j[0][1] * e.y, j[1][0] * e.x + j[1][1] * e.y);
            assert!((je - l * e).length() < 1e-12 && (e.length() - 1.0).abs() < 1e-12, "{e} {l}");
        }
        let s = CriticalPoint::from_jacobian(DVec2::ZERO, [[0.3, -1.0], [1.0, 0.3]]);
        assert_eq!(s.eigenvalues.map(|e| (e.re, e.im)), [(0.3, 1.0), (0.3, -1.0)]);
        assert_eq!(s.eigenvectors, None);
        assert_eq!(serde_json::to_string(&SpiralSink).unwrap(), "\"spiral_sink\"");
    }

    #[test]
    fn a_linear_saddle_has_axis_separatrices_ending_on_the_border() {
        let f = on_square(linear_saddle);
        let cps = critical_points(&f);
        assert_eq!(kinds(&cps), [CriticalKind::Saddle]);
        assert!(cps[0].pos.length() < 1e-12, "{}", cps[0].pos);
        let params = SeparatrixParams::for_domain(&f.domain());
        let seps = separatrices(&f, &cps, &params);
        assert_eq!(seps.len(), 4);
        let mut ends = Vec::new();
        for s in &seps {
            assert_eq!((s.saddle, s.stop), (0, Stop::Border), "{s:?}");
            assert_eq!(s.points[0], cps[0].pos);
            let end = *s.points.last().unwrap();
            // Unstable ones run along x, stable ones along y, exactly.
            let off_axis = s.points.iter().map(|p| if s.forward { p.y.abs() } else { p.x.abs() }).fold(0.0, f64::max);
            assert!(off_axis < 1e-9, "{off_axis}");
            ends.push((end.x.round() as i32, end.y.round() as i32, s.forward));
            assert!((end.x.abs() - 1.0).abs() < 1e-12 || (end.y.abs() - 1.0).abs() < 1e-12, "{end}");
        }
        ends.sort();
        assert_eq!(ends, [(-1, 0, true), (0, -1, false), (0, 1, false), (1, 0, true)]);
    }

    #[test]
    fn nodes_spirals_and_centers_are_classified() {
        use CriticalKind::*;
        let cases: [(FieldFn, CriticalKind); 6] = [
            (source, Source),
            (sink, Sink),
            (spiral_source, SpiralSource),
            (spiral_sink, SpiralSink),
            (center, Center),
            (linear_saddle, Saddle),
        ];
        // At the origin (a lattice node) and off the lattice.
        for offset in [DVec2::ZERO, DVec2::new(0.1234, -0.2345)] {
            for (f, kind) in cases {
                let cps = critical_points(&Analytic { domain: square(), f, offset, cells: [256, 256] });
                assert_eq!(kinds(&cps), [kind], "offset {offset}");
                assert!((cps[0].pos - offset).length() < 1e-12, "{kind:?}: {}", cps[0].pos);
            }
        }
        let c = critical_points(&on_square(sink));
        assert_eq!(c[0].eigenvalues.map(|e| (e.re * 1e6).round() / 1e6), [-1.0, -2.0]);
        let [e1, e2] = c[0].eigenvectors.unwrap();
        assert!(e1.x.abs() < 1e-9 && e2.y.abs() < 1e-9, "{e1} {e2}");
    }

    #[test]
    fn center_and_saddle_of_a_hamiltonian_field() {
        let cps = critical_points(&on_square(center_saddle));
        assert_eq!(kinds(&cps), [CriticalKind::Center, CriticalKind::Saddle]);
        assert!((cps[0].pos - DVec2::new(-0.3, 0.0)).length() < 1e-12, "{}", cps[0].pos);
        assert!((cps[1].pos - DVec2::new(0.3, 0.0)).length() < 1e-12, "{}", cps[1].pos);
        let j = cps[1].jacobian;
        assert!((j[0][1] - 1.0).abs() < 1e-8 && (j[1][0] - 0.6).abs() < 1e-8 && j[0][0].abs() < 1e-8, "{j:?}");
    }

    #[test]
    fn the_homoclinic_separatrix_returns_to_its_saddle() {
        for field in [&on_square(center_saddle) as &dyn VectorField, &sampled(&on_square(center_saddle), 101, 101)] {
            let cps = critical_points(field);
            assert_eq!(kinds(&cps), [CriticalKind::Center, CriticalKind::Saddle]);
            let saddle = cps[1].pos;
            let params = SeparatrixParams::for_domain(&field.domain());
            let seps = separatrices(field, &cps, &params);
            assert_eq!(seps.len(), 4);
            let (left, right): (Vec<_>, Vec<_>) = seps.iter().partition(|s| s.points[1].x < saddle.x);
            assert_eq!((left.len(), right.len()), (2, 2));
            for s in left {
                // Round the center and back: stopped at the saddle, not at max_length.
                assert!(matches!(s.stop, Stop::CriticalPoint | Stop::Closed), "{:?}", s.stop);
                assert_eq!((s.saddle, s.points[0], *s.points.last().unwrap()), (1, saddle, saddle));
                let min_x = s.points.iter().map(|p| p.x).fold(f64::INFINITY, f64::min);
                assert!((min_x + 0.6).abs() < 0.01, "{min_x}");
                let len = length(&s.points);
                assert!(len > 1.5 && len < 0.5 * params.max_length, "{len}");
                // On the level set ψ = ψ(saddle) all the way.
                let psi = |p: DVec2| p.y * p.y / 2.0 - p.x.powi(3) / 3.0 + 0.09 * p.x;
                let drift = s.points.iter().map(|&p| (psi(p) - psi(saddle)).abs()).fold(0.0, f64::max);
                assert!(drift < 1e-3, "{drift}");
            }
            for s in right {
                assert_eq!(s.stop, Stop::Border);
                let end = *s.points.last().unwrap();
                assert!((end.x - 1.0).abs() < 1e-12 && (end.y.abs() - 0.7230).abs() < 2e-3, "{end}");
            }
        }
    }

    #[test]
    fn a_saddle_sink_separatrix_ends_on_the_sink() {
        let f = on_square(saddle_sink);
        let cps = critical_points(&f);
        assert_eq!(kinds(&cps), [CriticalKind::Sink, CriticalKind::Saddle]);
        let seps = separatrices(&f, &cps, &SeparatrixParams::for_domain(&f.domain()));
        let to_sink: Vec<_> = seps.iter().filter(|s| s.stop == Stop::CriticalPoint).collect();
        assert_eq!(to_sink.len(), 1, "{:?}", seps.iter().map(|s| s.stop).collect::<Vec<_>>());
        assert!(to_sink[0].forward);
        assert_eq!(*to_sink[0].points.last().unwrap(), cps[0].pos);
        assert!((length(&to_sink[0].points) - 0.6).abs() < 1e-9);
        assert_eq!(seps.iter().filter(|s| s.stop == Stop::Border).count(), 3);
    }

    #[test]
    fn a_cellular_field_has_four_centers_and_nine_saddles() {
        let field = cellular_field();
        let cps = critical_points(&field);
        assert_eq!(cps.len(), 13, "{:?}", cps.iter().map(|c| (c.pos, c.kind)).collect::<Vec<_>>());
        for c in &cps {
            let on_half = (c.pos.abs() - DVec2::splat(0.5)).abs().max_element() < 1e-12;
            let on_int = (c.pos - c.pos.round()).abs().max_element() < 1e-12;
            let want = if on_half { CriticalKind::Center } else { CriticalKind::Saddle };
            assert!(on_half || on_int, "{}", c.pos);
            assert_eq!(c.kind, want, "{}", c.pos);
        }
        // Saddle-to-saddle connections along the lines x, y ∈ {−1, 0, 1}: every
        // separatrix ends on a neighbouring saddle or, from the outer ones, on
        // the border; none circles until max_length.
        let seps = separatrices(&field, &cps, &SeparatrixParams::for_domain(&field.domain()));
        assert_eq!(seps.len(), 36);
        for s in &seps {
            let end = *s.points.last().unwrap();
            match s.stop {
                Stop::CriticalPoint => {
                    let hit = cps.iter().find(|c| c.pos == end).expect("ends on a critical point");
                    assert_eq!(hit.kind, CriticalKind::Saddle);
                    assert!(((end - cps[s.saddle].pos).length() - 1.0).abs() < 1e-9, "{end}");
                }
                Stop::Border => assert!(field.domain().distance_to_border(end) < 1e-12, "{end}"),
                stop => panic!("{stop:?} from {}", cps[s.saddle].pos),
            }
        }
    }

    #[test]
    fn zeros_where_a_component_is_only_rounding_away_from_zero_are_found() {
        // The built-in double gyre: u = −πA sin(πx) cos(πy) is 7.7e-17, not 0,
        // at x = 2 (sin 2π rounds), so the corner saddle (2, 0) used to be
        // skipped as "u > 0 at all four corners" while (0, 0) was found.
        let f = crate::field::Analytic::new("double_gyre", &Default::default(), None).unwrap();
        let cps = critical_points(&f);
        let want = [
            (DVec2::new(0.0, 0.0), CriticalKind::Saddle),
            (DVec2::new(1.0, 0.0), CriticalKind::Saddle),
            (DVec2::new(2.0, 0.0), CriticalKind::Saddle),
            (DVec2::new(0.5, 0.5), CriticalKind::Center),
            (DVec2::new(1.5, 0.5), CriticalKind::Center),
            (DVec2::new(0.0, 1.0), CriticalKind::Saddle),
            (DVec2::new(1.0, 1.0), CriticalKind::Saddle),
            (DVec2::new(2.0, 1.0), CriticalKind::Saddle),
        ];
        let got: Vec<_> = cps.iter().map(|c| (c.pos, c.kind)).collect();
        assert_eq!(got.len(), want.len(), "{got:?}");
        for ((p, k), (wp, wk)) in got.iter().zip(want) {
            assert!((*p - wp).length() < 1e-9 && *k == wk, "{got:?}");
        }
    }

    #[test]
    fn separatrices_along_a_border_that_rounding_leaves_run_to_the_next_saddle() {
        // The double gyre's borders are streamlines joining its six saddles.
        // Along y = 1 and x = 2, v and u are 1e-17 rather than 0: at a saddle,
        // where the field along the border is tiny as well, the first step
        // left the domain and every such separatrix stopped after 2 points.
        let f = crate::field::Analytic::new("double_gyre", &Default::default(), None).unwrap();
        let cps = critical_points(&f);
        let seps = separatrices(&f, &cps, &SeparatrixParams::for_domain(&f.domain()));
        let d = f.domain();
        let on_border = |p: DVec2| d.distance_to_border(p) < 1e-12;
        let mut along = 0;
        for s in &seps {
            let end = *s.points.last().unwrap();
            assert_eq!(s.stop, Stop::CriticalPoint, "from {} to {end}", cps[s.saddle].pos);
            assert!(cps.iter().any(|c| c.kind == CriticalKind::Saddle && c.pos == end), "{end}");
            if s.points.iter().all(|&p| on_border(p)) {
                along += 1;
                assert!((length(&s.points) - 1.0).abs() < 1e-6, "{} long", length(&s.points));
            }
        }
        // Each border edge between neighbouring saddles, from both ends
        // (one as unstable, one as stable separatrix): 6 edges on the border.
        assert_eq!(
            along,
            12,
            "{:?}",
            seps.iter().map(|s| (s.points[0], *s.points.last().unwrap())).collect::<Vec<_>>()
        );
    }

    #[test]
    fn grid_samples_give_the_same_critical_points() {
        let fields: [FieldFn; 4] = [linear_saddle, center_saddle, saddle_sink, spiral_source];
        let fields = fields.map(on_square).into_iter().chain([cellular_field()]);
        for field in fields {
            let exact = critical_points(&field);
            // 30x27 nodes put the zeros inside cells; 41x41 puts them on nodes.
            for (nx, ny) in [(30, 27), (41, 41)] {
                let grid = sampled(&field, nx, ny);
                let d = field.domain();
                let cell = (d.width() / (nx - 1) as f64).max(d.height() / (ny - 1) as f64);
                let got = critical_points(&grid);
                assert_eq!(got.len(), exact.len(), "{nx}x{ny}: {:?}", got.iter().map(|c| c.pos).collect::<Vec<_>>());
                for e in &exact {
                    let near = got.iter().min_by(|a, b| (a.pos - e.pos).length().total_cmp(&(b.pos - e.pos).length()));
                    let g = near.unwrap();
                    assert!((g.pos - e.pos).length() < cell, "{nx}x{ny}: {} vs {}", g.pos, e.pos);
                    assert_eq!(g.kind, e.kind, "{nx}x{ny} at {}", e.pos);
                }
            }
        }
    }

    #[test]
    fn fields_without_isolated_zeros_have_no_critical_points() {
        let none: [FieldFn; 5] = [
            |_| DVec2::new(1.0, 0.5),
            |p| DVec2::new(1.0, p.x),
            |p| DVec2::new(p.x, 0.0), // a line of zeros
            |_| DVec2::NAN,
            // The only zero inside a region where the field is NaN.
            |p| if p.length() < 0.2 { DVec2::NAN } else { DVec2::new(p.x, -p.y) },
        ];
        for f in none {
            assert_eq!(critical_points(&on_square(f)), []);
        }
        assert_eq!(critical_points(&sampled(&on_square(|p| DVec2::new(1.0, p.x)), 9, 9)), []);
        assert_eq!(critical_points(&sampled(&on_square(|p| DVec2::new(p.x, 0.0)), 9, 9)), []);
        // Degenerate lattices are clamped, not trusted.
        for cells in [[0, 0], [1, 3]] {
            let f = Analytic { domain: square(), f: center, offset: DVec2::new(0.1, 0.2), cells };
            let cps = critical_points(&f);
            assert!(cps.len() == 1 && (cps[0].pos - f.offset).length() < 1e-12, "{cells:?}: {cps:?}");
        }
    }

    #[test]
    fn zeros_on_grid_nodes_and_edges_are_found_once() {
        // Zero at a node (5x5), on a horizontal edge (4x5), a vertical edge
        // (5x4), inside a cell (4x4); then a zero at a domain corner.
        for (nx, ny) in [(5, 5), (4, 5), (5, 4), (4, 4), (2, 2), (3, 3)] {
            for f in [linear_saddle, center, sink] {
                let cps = critical_points(&sampled(&on_square(f), nx, ny));
                assert_eq!(cps.len(), 1, "{nx}x{ny}: {cps:?}");
                assert!(cps[0].pos.length() < 1e-12, "{nx}x{ny}: {}", cps[0].pos);
            }
        }
        let corner = Analytic {
            domain: Domain::new(0.0, 0.0, 1.0, 1.0),
            f: linear_saddle,
            offset: DVec2::ZERO,
            cells: [256, 256],
        };
        for field in [&corner as &dyn VectorField, &sampled(&corner, 7, 7)] {
            let cps = critical_points(field);
            assert_eq!(kinds(&cps), [CriticalKind::Saddle]);
            assert_eq!(cps[0].pos, DVec2::ZERO);
            // Only the seeds along +x (unstable) and +y (stable) are in the domain.
            let seps = separatrices(field, &cps, &SeparatrixParams::for_domain(&field.domain()));
            assert_eq!(seps.len(), 2);
            assert!(seps.iter().all(|s| s.stop == Stop::Border));
        }
    }

    #[test]
    fn higher_order_zeros_are_degenerate_and_found_once() {
        // Monkey saddle (index −2): J = 0 at the zero; Newton converges only linearly.
        let monkey: FieldFn = |p| DVec2::new(p.x * p.x - p.y * p.y, -2.0 * p.x * p.y);
        let cubic: FieldFn = |p| DVec2::new(p.x.powi(3), p.y);
        for f in [monkey, cubic] {
            for offset in [DVec2::ZERO, DVec2::new(0.1234, -0.2345)] {
                let cps = critical_points(&Analytic { domain: square(), f, offset, cells: [256, 256] });
                assert_eq!(kinds(&cps), [CriticalKind::Degenerate], "{offset}");
                assert!((cps[0].pos - offset).length() < 1e-6, "{}", cps[0].pos);
                assert_eq!(cps[0].eigenvectors, None);
            }
        }
        // No separatrices from degenerate points.
        let f = on_square(monkey);
        assert_eq!(separatrices(&f, &critical_points(&f), &SeparatrixParams::for_domain(&square())), []);
    }

    #[test]
    fn the_bilinear_solve_handles_degenerate_cells() {
        let v = |x: f64, y: f64| DVec2::new(x, y);
        // Linear interpolant (a3 = b3 = 0): one zero at (0.25, 0.5).
        let z = bilinear_zeros([v(-0.25, -0.5), v(0.75, -0.5), v(-0.25, 0.5), v(0.75, 0.5)]);
        assert!(!z.is_empty() && z.iter().all(|p| (*p - v(0.25, 0.5)).length() < 1e-12), "{z:?}");
        // Parallel components (v = 2u): a curve of zeros, no point.
        let u = [1.0, -1.0, -2.0, 0.5];
        assert_eq!(bilinear_zeros(u.map(|x| v(x, 2.0 * x))), []);
        // A zero exactly at a corner.
        let z = bilinear_zeros([v(0.0, 0.0), v(1.0, 1.0), v(1.0, -1.0), v(2.0, 0.0)]);
        assert!(z.iter().any(|p| p.length() < 1e-12), "{z:?}");
        // Two zeros in one cell: u = (s − 0.2)(t − 0.7), v = s + t − 1.
        let uf = |s: f64, t: f64| (s - 0.2) * (t - 0.7);
        let vf = |s: f64, t: f64| s + t - 1.0;
        let c = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)].map(|(s, t)| v(uf(s, t), vf(s, t)));
        let z = bilinear_zeros(c);
        for want in [v(0.2, 0.8), v(0.3, 0.7)] {
            assert!(z.iter().any(|p| (*p - want).length() < 1e-12), "{want}: {z:?}");
        }
        assert_eq!(quadratic_roots(0.0, 0.0, 1.0), Vec::<f64>::new());
        assert_eq!(quadratic_roots(0.0, 0.0, 0.0), Vec::<f64>::new());
        assert_eq!(quadratic_roots(1.0, -2.0, 1.0), [1.0, 1.0]);
    }

    #[test]
    fn bad_separatrix_params_are_refused() {
        let f = on_square(linear_saddle);
        let cps = critical_points(&f);
        let good = SeparatrixParams::for_domain(&f.domain());
        assert!(good.check().is_ok());
        for bad in [
            SeparatrixParams { step: 0.0, ..good },
            SeparatrixParams { step: f64::NAN, ..good },
            SeparatrixParams { eps: good.step, ..good },
            SeparatrixParams { critical_radius: -1.0, ..good },
            SeparatrixParams { max_length: 1e9, ..good },
        ] {
            assert!(bad.check().is_err(), "{bad:?}");
            assert_eq!(separatrices(&f, &cps, &bad), []);
        }
        // No critical-point stop at all with a zero radius: still ends on the border.
        let seps = separatrices(&f, &cps, &SeparatrixParams { critical_radius: 0.0, ..good });
        assert!(seps.len() == 4 && seps.iter().all(|s| s.stop == Stop::Border));
    }
}
