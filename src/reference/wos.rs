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
//! borders (Neumann); the walk ends within ε of a closed boundary with the
//! gray of the side it stands on; at the step limit it takes the side of
//! the nearest closed boundary at any distance.
//!
//! [`Variant`] holds deliberately wrong estimators, so tests can show that
//! their statistical checks notice a wrong side or a wrong height.

use rand::{Rng, SeedableRng};

use super::queries::nearest_segment;
use crate::gpu::shared::{LineGray, Segment};
use crate::render::wos::{DEFAULT_RADIUS_D_SEP, WosSettings};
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
}

impl Problem {
    pub fn new(lines: &Streamlines, settings: &WosSettings, d_sep: f64) -> Problem {
        let segs: Vec<Segment> = crate::geometry::segments::boundary(lines);
        let grays: Vec<LineGray> = crate::geometry::segments::line_grays(lines);
        let d = lines.domain;
        let radius = settings.radius.map_or(DEFAULT_RADIUS_D_SEP * d_sep, |r| r * d.width()) as f32 as f64;
        let eps = (settings.epsilon * d.width()) as f32 as f64;
        let shrink = crate::render::wos::step_shrink(&d, settings.epsilon * d.width()) as f32 as f64;
        let max_fade = segs.iter().map(|s| s.fade_a.max(s.fade_b)).fold(0.0f32, f32::max);
        Problem { segs, grays, radius, eps, shrink, max_fade }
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
    let Problem { segs, grays, radius, eps, shrink, max_fade } = Problem::new(lines, settings, d_sep);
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
                    let hit = nearest_segment(&segs, p, height, Some(cap));
                    steps += 1;
                    if let Some(hit) = hit.filter(|x| x.distance <= eps) {
                        value = gray(&hit);
                        break;
                    }
                    if step == settings.max_steps {
                        value = nearest_segment(&segs, p, height, None).map_or(0.0, |x| gray(&x));
                        limited += 1;
                        break;
                    }
                    let dist = hit.map_or(cap, |x| x.distance);
                    let r = dist - shrink;
                    let a = std::f64::consts::TAU * rng.random::<f64>();
                    p = [fold(p[0] + r * a.cos(), d.xmin, d.xmax), fold(p[1] + r * a.sin(), d.ymin, d.ymax)];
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
