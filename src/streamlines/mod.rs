//! Streamlines: the common input of every method. Separatrices first, then
//! Jobard–Lefer evenly-spaced placement (placement.rs), fading at the ends
//! (fading.rs, eq. 2), and the per-line attributes later passes use: a random
//! gray for each side (WoS) and a random height (strips), drawn from the seed
//! with the counter-based hash of `rng`, so they do not depend on the order
//! lines were found in any other run.
//!
//! The interchange format (`flowmc streamlines -o lines.json`, and `lines =`
//! in a scene) is json.rs.

pub mod fading;
pub mod index;
pub mod json;
pub mod periodic;
pub mod placement;
pub mod report;
pub mod vtp;

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::field::{Domain, VectorField};
pub use placement::{PlacedLine, PlacementParams};

/// Dimension block of `rng` used for line attributes (other stages use others).
const ATTRIBUTE_BLOCK: u32 = 0x4c49_4e45; // "LINE"
/// Strip heights are U[0, MAX_HEIGHT] (paper: heights in [0, 0.1] on [-1,1]²).
pub const MAX_HEIGHT: f64 = 0.1;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LineKind {
    Streamline,
    Separatrix,
}

/// One streamline with everything the render passes need.
#[derive(Clone, Debug, PartialEq)]
pub struct Streamline {
    pub points: Vec<DVec2>,
    /// Fade f per point, in [0, 1].
    pub fade: Vec<f64>,
    pub g_left: f64,
    pub g_right: f64,
    pub height: f64,
    pub kind: LineKind,
}

impl Streamline {
    pub fn length(&self) -> f64 {
        self.points.windows(2).map(|w| (w[1] - w[0]).length()).sum()
    }
}

/// What `d_sep` and `fade` are measured in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Unit {
    /// Fractions of the domain's width (`[streamlines] d_sep`, `--d-sep`).
    #[default]
    Width,
    /// Fractions of the domain's shorter side (the default d_sep: a 5.4 : 1
    /// channel gets as many lines across its height as a square across its side).
    ShortSide,
    /// Domain units (`[streamlines] d_sep_length`).
    Length,
}

/// User-facing streamline parameters (scene `[streamlines]`), in fractions.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StreamlineParams {
    /// Separation, in `unit` (a fraction of the domain width by default).
    pub d_sep: f64,
    /// The unit of `d_sep` and `fade`.
    #[serde(skip_serializing_if = "is_width")]
    pub unit: Unit,
    /// Stopping distance, as a fraction of d_sep.
    pub d_test: f64,
    /// Fade distance F, in `unit`.
    pub fade: f64,
    pub separatrices: bool,
    /// Gap-filling threshold as a fraction of d_sep (0: off).
    pub gap_fill: f64,
    pub seed: u32,
    /// The RK4 step, as a fraction of d_sep.
    pub step: f64,
    /// User seed points (domain coordinates): their lines are placed after
    /// the separatrices and before the evenly-spaced fill.
    pub seeds: Vec<[f64; 2]>,
}

/// The most user seed points a scene may give.
pub const MAX_SEEDS: usize = 100_000;

impl Default for StreamlineParams {
    fn default() -> Self {
        StreamlineParams {
            d_sep: 0.02,
            d_test: 0.5,
            fade: 0.1,
            separatrices: true,
            gap_fill: 0.7,
            seed: 1,
            step: 0.2,
            seeds: Vec::new(),
            unit: Unit::Width,
        }
    }
}

fn is_width(u: &Unit) -> bool {
    *u == Unit::Width
}

impl Unit {
    /// `v` in this unit as a length in `domain`.
    pub fn length(self, v: f64, domain: &Domain) -> f64 {
        match self {
            Unit::Width => v * domain.width(),
            Unit::ShortSide => v * domain.width().min(domain.height()),
            Unit::Length => v,
        }
    }

    /// How reports and errors say it.
    pub fn describe(self) -> &'static str {
        match self {
            Unit::Width => "of the domain width",
            Unit::ShortSide => "of the domain's shorter side",
            Unit::Length => "in domain units",
        }
    }
}

impl StreamlineParams {
    /// Checks ranges; names the key at fault.
    pub fn check(&self) -> Result<(), String> {
        if self.unit == Unit::Length {
            if !(self.d_sep.is_finite() && self.d_sep > 0.0) {
                return Err(format!("d_sep_length = {}: must be a positive length (domain units)", self.d_sep));
            }
        } else if !(self.d_sep.is_finite() && self.d_sep >= 1e-4 && self.d_sep <= 0.5) {
            return Err(format!(
                "d_sep = {}: must be in [0.0001, 0.5] (a fraction {})",
                self.d_sep,
                self.unit.describe()
            ));
        }
        if !(self.d_test.is_finite() && self.d_test > 0.0 && self.d_test <= 1.0) {
            return Err(format!("d_test = {}: must be in (0, 1] (a fraction of d_sep)", self.d_test));
        }
        if !(self.fade.is_finite() && self.fade >= 0.0 && self.fade <= 10.0) {
            return Err(format!("fade = {}: must be in [0, 10] (a fraction of the domain width)", self.fade));
        }
        if !(self.gap_fill.is_finite() && (self.gap_fill == 0.0 || (0.3..=1.0).contains(&self.gap_fill))) {
            return Err(format!("gap_fill = {}: must be 0 (off) or in [0.3, 1]", self.gap_fill));
        }
        if !(self.step.is_finite() && (0.01..=1.0).contains(&self.step)) {
            return Err(format!("step = {}: must be in [0.01, 1] (a fraction of d_sep)", self.step));
        }
        if self.seeds.len() > MAX_SEEDS {
            return Err(format!("seeds: {} points, at most {MAX_SEEDS}", self.seeds.len()));
        }
        if let Some((k, p)) = self.seeds.iter().enumerate().find(|(_, p)| !p.iter().all(|v| v.is_finite())) {
            return Err(format!("seeds[{k}] = [{}, {}]: not a finite point", p[0], p[1]));
        }
        Ok(())
    }

    /// d_sep as a length in `domain`.
    pub fn d_sep_len(&self, domain: &Domain) -> f64 {
        self.unit.length(self.d_sep, domain)
    }

    /// The fade distance as a length in `domain`.
    pub fn fade_len(&self, domain: &Domain) -> f64 {
        self.unit.length(self.fade, domain)
    }

    /// The placement parameters in domain units for `field`.
    pub fn placement(&self, field: &dyn VectorField) -> PlacementParams {
        let d = field.domain();
        let d_sep = self.d_sep_len(&d);
        PlacementParams {
            d_sep,
            d_test: self.d_test * d_sep,
            // d_sep / (1 / step): the default 0.2 gives d_sep / 5 to the bit,
            // the step the placement had before it was a key.
            step: d_sep / (1.0 / self.step),
            min_length: d_sep,
            max_length: 50.0 * (d.width() + d.height()),
            gap_fill: self.gap_fill,
            min_speed: min_speed(field),
        }
    }
}

/// The most RK4 steps a placement may ask for (about 3 GiB of points):
/// beyond it an input is refused rather than left running for hours.
pub(crate) const MAX_PLACEMENT_STEPS: f64 = 2e8;

impl StreamlineParams {
    /// About how many RK4 steps evenly-spaced lines over `domain` take: their
    /// total length (area / d_sep) over the step.
    pub(crate) fn work_estimate(&self, domain: &crate::field::Domain) -> f64 {
        let d_sep = self.d_sep_len(domain);
        domain.width() * domain.height() / (d_sep * d_sep / (1.0 / self.step))
    }

    /// Refuses a placement of more than [`MAX_PLACEMENT_STEPS`] (a very
    /// tall domain at a d_sep given as a fraction of its width).
    pub fn check_work(&self, domain: &crate::field::Domain) -> Result<(), String> {
        let n = self.work_estimate(domain);
        if n.is_nan() || n > MAX_PLACEMENT_STEPS {
            return Err(format!(
                "d_sep = {} {} on a {:e} x {:e} domain asks for about {n:.1e} integration steps \
                 (at most {MAX_PLACEMENT_STEPS:.0e}): use a larger d_sep, or a domain closer to square",
                self.d_sep,
                self.unit.describe(),
                domain.width(),
                domain.height()
            ));
        }
        Ok(())
    }
}

/// |v| below which a point counts as critical: 1e-4 of the median speed on a
/// 64² probe grid (the field's own scale, whatever its units).
pub fn min_speed(field: &dyn VectorField) -> f64 {
    let d = field.domain();
    let mut speeds: Vec<f64> = (0..64 * 64)
        .filter_map(|k| {
            let (i, j) = (k % 64, k / 64);
            let q = d.min() + DVec2::new(d.width() * (i as f64 + 0.5) / 64.0, d.height() * (j as f64 + 0.5) / 64.0);
            field.sample(q).map(|v| v.length())
        })
        .filter(|s| s.is_finite())
        .collect();
    if speeds.is_empty() {
        return f64::MIN_POSITIVE;
    }
    speeds.sort_by(f64::total_cmp);
    (speeds[speeds.len() / 2] * 1e-4).max(f64::MIN_POSITIVE)
}

/// A placed set of streamlines over a domain.
#[derive(Clone, Debug, PartialEq)]
pub struct Streamlines {
    pub domain: Domain,
    pub lines: Vec<Streamline>,
    /// Along which axes the domain is one period of the flow: lines are cut
    /// into pieces at those borders (periodic.rs), each piece inside the
    /// domain, and renderers add their copies a period away.
    pub periodic: [bool; 2],
}

/// The attributes (g_left, g_right, height) of line `index` under `seed`.
pub fn attributes(seed: u32, index: usize) -> (f64, f64, f64) {
    let r = crate::rng::rand4(seed, index as u32, 0, ATTRIBUTE_BLOCK);
    (r[0] as f64, r[1] as f64, r[2] as f64 * MAX_HEIGHT)
}

/// Fades and attributes for placed lines.
pub fn finish(domain: Domain, placed: Vec<PlacedLine>, fade_len: f64, d_sep: f64, seed: u32) -> Streamlines {
    finish_in(domain, [false, false], placed, fade_len, d_sep, seed)
}

/// [`finish`] over a domain that is one period along the `periodic` axes:
/// the lines (unwrapped, as placed) are faded whole, then cut into pieces
/// inside the domain at those borders.
pub fn finish_in(
    domain: Domain,
    periodic: [bool; 2],
    placed: Vec<PlacedLine>,
    fade_len: f64,
    d_sep: f64,
    seed: u32,
) -> Streamlines {
    let refs: Vec<(&[DVec2], bool)> = placed.iter().map(|l| (l.points.as_slice(), l.closed)).collect();
    let ends = fading::end_fade_lengths_in(&domain, periodic, &refs, fade_len, d_sep);
    let lines = placed
        .into_iter()
        .zip(ends)
        .enumerate()
        .map(|(i, (l, ends))| {
            let fade = if fade_len > 0.0 { fading::fade_values(&l.points, ends) } else { vec![1.0; l.points.len()] };
            let (g_left, g_right, height) = attributes(seed, i);
            // A line turned around keeps its grays on the same sides.
            let (g_left, g_right) = if l.reversed { (g_right, g_left) } else { (g_left, g_right) };
            Streamline {
                points: l.points,
                fade,
                g_left,
                g_right,
                height,
                kind: if l.separatrix { LineKind::Separatrix } else { LineKind::Streamline },
            }
        })
        .collect();
    let lines = Streamlines { domain, lines, periodic: [false, false] };
    if crate::field::is_periodic(&periodic) { periodic::pieces(&lines, periodic) } else { lines }
}

/// Separatrices (when asked for), evenly-spaced placement, fading, attributes.
pub fn compute(field: &dyn VectorField, params: &StreamlineParams) -> Streamlines {
    compute_timed(field, params).0
}

/// [`compute`], and the seconds its two stages took: topology
/// (critical points and separatrices) and placement (with fading).
pub fn compute_timed(field: &dyn VectorField, params: &StreamlineParams) -> (Streamlines, [f64; 2]) {
    let t = std::time::Instant::now();
    let p = params.placement(field);
    let (seps, forward): (Vec<_>, Vec<_>) =
        if params.separatrices { separatrix_curves(field, &p).into_iter().unzip() } else { Default::default() };
    let topology_s = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let seeds: Vec<DVec2> = params.seeds.iter().map(|s| DVec2::new(s[0], s[1])).collect();
    let mut placed = placement::place_with_seeds(field, &p, &seps, &seeds);
    // A stable separatrix was traced backward from its saddle: turned
    // around, every line's points run with the flow (arrows follow them).
    // The separatrices are the first lines placed, one per curve, in order.
    for (line, forward) in placed.iter_mut().zip(forward) {
        if line.separatrix && !forward {
            line.points.reverse();
            line.stops.swap(0, 1);
            line.reversed = true;
        }
    }
    let d = field.domain();
    let lines = finish_in(d, field.periodic(), placed, params.fade_len(&d), p.d_sep, params.seed);
    (lines, [topology_s, t.elapsed().as_secs_f64()])
}

/// The saddle separatrices of `field` (topology.rs), traced finely and then
/// thinned to about the placement's step, so they weigh like other lines.
/// Each with whether it was traced forward (unstable) from its saddle.
pub(crate) fn separatrix_curves(field: &dyn VectorField, p: &PlacementParams) -> Vec<(Vec<DVec2>, bool)> {
    let points = crate::topology::critical_points(field);
    let mut sp = crate::topology::SeparatrixParams::for_domain(&field.domain());
    sp.max_length = sp.max_length.min(p.max_length);
    let curves: Vec<(Vec<DVec2>, bool)> = crate::topology::separatrices(field, &points, &sp)
        .into_iter()
        .map(|s| (thin(&s.points, p.step), s.forward))
        .filter(|(s, _)| s.len() >= 2)
        .collect();
    // A homoclinic (or heteroclinic) orbit is traced twice, once as an
    // unstable and once as a stable separatrix: keep one copy.
    let tol = 0.25 * p.d_test;
    let mut index = index::SegmentIndex::periodic(field.domain(), p.d_sep, field.periodic(), p.d_sep);
    let mut kept = Vec::new();
    for (k, (c, forward)) in curves.into_iter().enumerate() {
        let covered = c.iter().filter(|q| index.nearest_within(**q, tol, |_| true).is_some()).count();
        if covered * 10 >= c.len() * 9 {
            continue;
        }
        for w in c.windows(2) {
            index.insert(index::Segment { a: w[0], b: w[1], line: k as u32, s: 0.0 });
        }
        kept.push((c, forward));
    }
    kept
}

/// Keeps the first and last point and those at least `spacing` of arclength apart.
fn thin(points: &[DVec2], spacing: f64) -> Vec<DVec2> {
    let mut out: Vec<DVec2> = Vec::with_capacity(points.len());
    let mut acc = 0.0;
    for (i, p) in points.iter().enumerate() {
        if i > 0 {
            acc += (*p - points[i - 1]).length();
        }
        if i == 0 || acc >= spacing || i == points.len() - 1 {
            if i == points.len() - 1 && acc < 0.5 * spacing && out.len() > 1 {
                out.pop();
            }
            out.push(*p);
            acc = 0.0;
        }
    }
    out
}
