//! CPU reference of the transmissive diffusion-curve estimator of
//! glsl/wos.comp (paper section 3.2, eq. 4–7), written for obviousness: f64
//! positions, brute-force distances ([`super::queries::nearest_segment`]
//! over every segment), its own random numbers (rand's `StdRng`: the
//! reference need not reproduce the GPU's stream, only its distribution,
//! and independent streams are what the statistical comparisons assume).
//!
//! The estimator: a jittered position in the pixel; h ~ U[0, max_fade)
//! once per walk (heights at or above the largest fade close nothing);
//! balls of radius min(R, distance to the nearest boundary closed at h),
//! less a few rounding units (`render::wos::step_shrink`);
//! the next point uniform on the circle, folded back into the image at its
//! borders (Neumann), or wrapped along periodic axes, where distances are
//! to the nearest copy of a line a period over (brute force over the nine
//! shifts, where the GPU files copies of the lines across the borders); the walk ends within ε of a closed boundary with the
//! gray of the side it stands on; at the step limit it takes the side of
//! the nearest closed boundary at any distance.
//!
//! [`Variant`] holds deliberately wrong estimators, so tests can show that
//! their statistical checks notice a wrong side or a wrong height.

use rand::{Rng, SeedableRng};

use super::queries::nearest_segment;
use crate::gpu::shared::{LineGray, Segment};
use crate::render::wos::WosSettings;
use crate::streamlines::Streamlines;

/// Which estimator to run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Variant {
    /// The estimator of wos.comp.
    Correct,
    /// Wrong on purpose: left and right grays swapped.
    SidesSwapped,
    /// Wrong on purpose: every walk at this height instead of a random one.
    FixedHeight(f32),
}

/// A reference image: per pixel (row 0 at the top) the sample mean and its
/// standard error.
#[derive(Clone, Debug)]
pub struct ReferenceImage {
    pub width: u32,
    pub height: u32,
    pub mean: Vec<f64>,
    pub std_error: Vec<f64>,
    pub walks: u64,
    pub steps: u64,
    pub limited: u64,
}

/// The next point of a walk, back in the domain: wrapped along `periodic`
/// axes, mirrored at the other borders.
pub(crate) fn into_domain(p: [f64; 2], d: &crate::field::Domain, periodic: [bool; 2]) -> [f64; 2] {
    let w = d.wrap(glam::DVec2::new(p[0], p[1]), periodic);
    [
        if periodic[0] { w.x } else { fold(p[0], d.xmin, d.xmax) },
        if periodic[1] { w.y } else { fold(p[1], d.ymin, d.ymax) },
    ]
}

fn fold(x: f64, lo: f64, hi: f64) -> f64 {
    let w = hi - lo;
    let t = (x - lo).rem_euclid(2.0 * w);
    lo + if t > w { 2.0 * w - t } else { t }
}

/// What both references read off the lines and settings: the boundary
/// segments, the line grays, R, ε and the step shrink (domain units, as
/// the GPU sees them in f32) and the largest fade.
pub(crate) struct Problem {
    pub segs: Vec<Segment>,
    pub grays: Vec<LineGray>,
    pub radius: f64,
    pub eps: f64,
    pub shrink: f64,
    pub max_fade: f32,
    /// The periods (0 along an axis that is not periodic), from `lo`.
    pub periods: [f64; 2],
    pub lo: [f64; 2],
    pub periodic: [bool; 2],
}

impl Problem {
    pub fn new(lines: &Streamlines, settings: &WosSettings, d_sep: f64) -> Problem {
        let segs: Vec<Segment> = crate::geometry::segments::boundary(lines);
        let grays: Vec<LineGray> = crate::geometry::segments::line_grays(lines);
        let d = lines.domain;
        let radius = crate::render::wos::radius_cap(lines, settings, d_sep) as f32 as f64;
        let eps = (settings.epsilon * d.width()) as f32 as f64;
        let shrink = crate::render::wos::step_shrink(&d, settings.epsilon * d.width()) as f32 as f64;
        let max_fade = segs.iter().map(|s| s.fade_a.max(s.fade_b)).fold(0.0f32, f32::max);
        let p = d.periods(lines.periodic);
        Problem {
            segs,
            grays,
            radius,
            eps,
            shrink,
            max_fade,
            periods: [p.x, p.y],
            lo: [d.xmin, d.ymin],
            periodic: lines.periodic,
        }
    }

    /// The nearest boundary closed at `height` within `cap` of `p`: over
    /// every shift of `p` by whole periods (-1, 0, 1 along periodic axes;
    /// with a cap, only towards a border closer than it).
    pub fn nearest(&self, p: [f64; 2], height: f32, cap: Option<f64>) -> Option<super::queries::NearestHit> {
        let ks = |axis: usize| -> std::ops::RangeInclusive<i32> {
            let period = self.periods[axis];
            if period <= 0.0 {
                return 0..=0;
            }
            let Some(c) = cap else { return -1..=1 };
            let (lo, hi) = (self.lo[axis], self.lo[axis] + period);
            // A shift by +period moves p beyond the upper border: needed when p is near the lower one.
            let up = if p[axis] - lo < c { 1 } else { 0 };
            let down = if hi - p[axis] < c { -1 } else { 0 };
            down..=up
        };
        let mut best: Option<super::queries::NearestHit> = None;
        for j in ks(1) {
            for i in ks(0) {
                let q = [p[0] + i as f64 * self.periods[0], p[1] + j as f64 * self.periods[1]];
                if let Some(hit) = nearest_segment(&self.segs, q, height, cap)
                    && best.as_ref().is_none_or(|b| hit.distance < b.distance)
                {
                    best = Some(hit);
                }
            }
        }
        best
    }
}

/// Renders `lines` at `size` with `spp` walks per pixel; `d_sep` in domain
/// units (the default R is twice it).
pub fn render(
    lines: &Streamlines,
    size: [u32; 2],
    settings: &WosSettings,
    d_sep: f64,
    spp: u32,
    seed: u64,
    variant: Variant,
) -> ReferenceImage {
    let problem = Problem::new(lines, settings, d_sep);
    let Problem { ref segs, ref grays, radius, eps, shrink, max_fade, periodic, .. } = problem;
    let d = lines.domain;
    let (w, h) = (size[0] as usize, size[1] as usize);
    let gray = |hit: &super::queries::NearestHit| {
        let g = grays[segs[hit.segment as usize].line as usize];
        let left = hit.left != (variant == Variant::SidesSwapped);
        (if left { g.left } else { g.right }) as f64
    };
    // One row: its means, standard errors and counters; each row has its
    // own random stream, so rows can run on every core.
    let row = |j: usize| {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ (j as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let (mut mean, mut se) = (vec![0.0; w], vec![0.0; w]);
        let (mut walks, mut steps, mut limited) = (0u64, 0u64, 0u64);
        for i in 0..w {
            let (mut s1, mut s2) = (0.0, 0.0);
            for _ in 0..spp {
                let mut p = [
                    d.xmin + (i as f64 + rng.random::<f64>()) * d.width() / w as f64,
                    d.ymax - (j as f64 + rng.random::<f64>()) * d.height() / h as f64,
                ];
                let height: f32 = match variant {
                    Variant::FixedHeight(x) => x,
                    _ if !settings.transmissive => -1.0,
                    _ => (rng.random::<f64>() * max_fade as f64) as f32,
                };
                let mut cap = radius;
                let mut value = 0.0;
                for step in 1..=settings.max_steps {
                    let hit = problem.nearest(p, height, Some(cap));
                    steps += 1;
                    if let Some(hit) = hit.filter(|x| x.distance <= eps) {
                        value = gray(&hit);
                        break;
                    }
                    if step == settings.max_steps {
                        value = problem.nearest(p, height, None).map_or(0.0, |x| gray(&x));
                        limited += 1;
                        break;
                    }
                    let dist = hit.map_or(cap, |x| x.distance);
                    let r = dist - shrink;
                    let a = std::f64::consts::TAU * rng.random::<f64>();
                    p = into_domain([p[0] + r * a.cos(), p[1] + r * a.sin()], &d, periodic);
                    cap = if hit.is_some() { radius.min(2.0 * dist) } else { radius };
                }
                s1 += value;
                s2 += value * value;
                walks += 1;
            }
            let n = spp as f64;
            let m = s1 / n;
            let var = if spp > 1 { ((s2 / n - m * m) * n / (n - 1.0)).max(0.0) } else { 0.0 };
            mean[i] = m;
            se[i] = (var / n).sqrt();
        }
        (mean, se, walks, steps, limited)
    };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, h.max(1));
    let rows: Vec<_> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let row = &row;
                scope.spawn(move || (t..h).step_by(threads).map(|j| (j, row(j))).collect::<Vec<_>>())
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().expect("reference thread")).collect()
    });
    let mut out = ReferenceImage {
        width: size[0],
        height: size[1],
        mean: vec![0.0; w * h],
        std_error: vec![0.0; w * h],
        walks: 0,
        steps: 0,
        limited: 0,
    };
    for (j, (mean, se, walks, steps, limited)) in rows {
        out.mean[j * w..(j + 1) * w].copy_from_slice(&mean);
        out.std_error[j * w..(j + 1) * w].copy_from_slice(&se);
        out.walks += walks;
        out.steps += steps;
        out.limited += limited;
    }
    out
}
