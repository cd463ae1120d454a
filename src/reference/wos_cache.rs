//! CPU reference of the mean-value-cached WoS estimator of
//! glsl/wos_cache.comp, written for obviousness like [`super::wos`]: f64
//! positions, brute-force distances, its own random numbers.
//!
//! The estimator (Bakbouk & Peers, "Mean Value Caching for Walk on
//! Spheres", EGSR 2023, adapted to transmissive curves): every ball a walk
//! steps through is kept, and once the walk has its value V, the ball
//! lends it to every pixel whose evaluation point x lies within `reach` of
//! its radius: the walk landed uniformly on the ball's circle at y and V
//! estimates u(y) without bias, so the Poisson kernel of the disk,
//! K(x, y) = (r² − |x − p|²) / |x − y|², makes K·V an unbiased estimate of
//! u(x) whatever ball brought the walk there (the ball is fixed before y is
//! drawn), and K alone has mean 1. A pixel's estimate is the
//! self-normalized mean Σ w K V / Σ w K, weights w = (1 − ρ²)/(1 + ρ²)
//! (ρ = |x − p| / r) that depend on the balls alone: a ratio estimator,
//! consistent, biased by O(1 / lenders), exact where every lent V is the
//! same (a region bounded by one gray). Dividing by Σ w K instead of Σ w
//! halved the variance (spiral lines at 64², 64 walks a pixel: 4.5e-5
//! against 9.9e-5; plain WoS 7.1e-4); the weights hardly matter then (w = 1
//! and w = 1 − ρ² within 1 %).
//!
//! Reuse is valid at one height only: a walk at height h estimates the
//! problem whose boundary is {fade > h}. So a round runs K strata one after
//! another, every pixel's walk of stratum k at the same height
//! h_k = (k + ξ_k) / K · max_fade (ξ_k uniform, fresh each round), each
//! stratum with its own sums and its own jitter of the pixels' evaluation
//! points, one offset for all pixels (each pixel's walk starts at its
//! point; a pixel's points are uniform over the passes, so its box filter
//! is unbiased, and the lending needs no random number per pixel); the round's value is the
//! mean of the K strata's ratios, and the rounds are the samples whose
//! mean and standard error the image reports.
//!
//! Reach 0.5 of the radius: 0.7 and 0.85 gave 1.10× and 1.13× less squared
//! error for 2× and 2.9× the lending; 16 strata: 1.20× less than 1, 1.07×
//! less than 4; the first 16 balls of a walk lend (1 and 4
//! balls: 2.7× and 5.1× less variance than plain WoS against 7.2× for 16,
//! before the Σ w K normalization).
//!
//! Tried and dropped (tests/it/wos_cache.rs measured both on the spiral
//! lines at 64², 64 walks a pixel): height-coupled walks (one walk at every
//! height at once: balls free at level 0 are free at every height; at a
//! faded end the walk follows the receding tip). Following the tip took
//! 130 queries a walk against plain WoS's 10.5 (each rise of the level is
//! about ε of the fade ramp); handing over to a plain walk at one height
//! above the end's fade took 18.4 queries for a 3.3× lower variance: 1.9×
//! in equal queries, against 5× for the strata at plain WoS's cost.

use rand::{Rng, SeedableRng};

use super::wos::{Problem, ReferenceImage};
use crate::render::wos::WosSettings;
use crate::streamlines::Streamlines;

/// The cache's own settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CacheParams {
    /// Height strata per round (K).
    pub strata: u32,
    /// A ball lends its walk to points within this fraction of its radius.
    pub reach: f64,
}

/// Which estimator to run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Variant {
    /// The estimator of wos_cache.comp.
    Correct,
    /// Wrong on purpose: every lent value taken as is (K = 1), as if u were
    /// constant over a ball.
    NoKernel,
    /// Wrong on purpose: every walk draws its own height and the walks of
    /// all heights share one cache (a ball free at one height lends to all).
    SharedAcrossHeights,
}

/// The balls of a walk that lend: its first ones (wos_cache.comp keeps
/// this many; later balls, close to a curve, lend to few pixels).
pub const MAX_BALLS: usize = 16;

/// Points a ball lends to at most (about): a ball reaching farther lends to
/// every s-th pixel point in each direction, on a lattice offset at random
/// per ball, at s² the weight (wos_cache.comp: `lend_stride`). Without it a
/// walk at 2048² lent to 16× the points it does at 512² (27.5 a walk
/// there), and one round ran past the device timeout.
pub const LEND_POINTS: f64 = 64.0;

/// The lending stride of a ball reaching `reach_px` pixels.
pub fn lend_stride(reach_px: f64) -> i64 {
    ((reach_px * (std::f64::consts::PI / LEND_POINTS).sqrt()).ceil() as i64).max(1)
}

/// The weight of a value lent at ρ = |x − p| / r.
pub fn weight(rho2: f64) -> f64 {
    (1.0 - rho2) / (1.0 + rho2)
}

/// Folds pixel index `i` (any integer) into [0, n): the mirror images of
/// the image across its borders; `true` when mirrored an odd number of times.
pub fn fold_index(i: i64, n: i64) -> (i64, bool) {
    let m = i.rem_euclid(2 * n);
    if m < n { (m, false) } else { (2 * n - 1 - m, true) }
}

struct Ball {
    p: [f64; 2],
    r: f64,
    y: [f64; 2],
}

/// Renders `lines` at `size` with `rounds` rounds of `cache.strata` walks
/// per pixel each; `d_sep` in domain units (the default R is twice it).
#[allow(clippy::too_many_arguments)]
pub fn render(
    lines: &Streamlines,
    size: [u32; 2],
    settings: &WosSettings,
    cache: &CacheParams,
    d_sep: f64,
    rounds: u32,
    seed: u64,
    variant: Variant,
) -> ReferenceImage {
    let problem = Problem::new(lines, settings, d_sep);
    let Problem { ref segs, ref grays, radius, eps, shrink, max_fade, periodic, .. } = problem;
    let d = lines.domain;
    let (w, h) = (size[0] as usize, size[1] as usize);
    let (pw, ph) = (d.width() / w as f64, d.height() / h as f64);
    let gray = |hit: &super::queries::NearestHit| {
        let g = grays[segs[hit.segment as usize].line as usize];
        (if hit.left { g.left } else { g.right }) as f64
    };
    let k_strata = cache.strata.max(1);
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let (mut s1, mut s2) = (vec![0.0; w * h], vec![0.0; w * h]);
    let (mut walks, mut steps, mut limited) = (0u64, 0u64, 0u64);
    for _ in 0..rounds {
        let mut round = vec![0.0; w * h];
        for k in 0..k_strata {
            let height: f32 = if settings.transmissive {
                ((k as f64 + rng.random::<f64>()) / k_strata as f64 * max_fade as f64) as f32
            } else {
                -1.0
            };
            let shared: [f64; 2] = [rng.random(), rng.random()];
            // The evaluation point of a pixel seen from its mirror image (i, j)
            // (unfolded indices): the folded pixel and the point.
            let point = |i: i64, j: i64| -> (usize, [f64; 2]) {
                // Along periodic axes the image repeats instead.
                let (fi, mx) = if periodic[0] { (i.rem_euclid(w as i64), false) } else { fold_index(i, w as i64) };
                let (fj, my) = if periodic[1] { (j.rem_euclid(h as i64), false) } else { fold_index(j, h as i64) };
                let q = fj as usize * w + fi as usize;
                let [jx, jy] = shared;
                let x = d.xmin + (i as f64 + if mx { 1.0 - jx } else { jx }) * pw;
                let y = d.ymax - (j as f64 + if my { 1.0 - jy } else { jy }) * ph;
                (q, [x, y])
            };
            let (mut num, mut den) = (vec![0.0; w * h], vec![0.0; w * h]);
            let stream = rng.random::<u64>();
            // Every pixel's walk: its balls, its value, steps, limited.
            let walk = |q: usize| -> (Vec<Ball>, f64, u64, bool) {
                let mut r = rand::rngs::StdRng::seed_from_u64(stream ^ (q as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
                let height = match variant {
                    Variant::SharedAcrossHeights if settings.transmissive => {
                        (r.random::<f64>() * max_fade as f64) as f32
                    }
                    _ => height,
                };
                let (_, mut p) = point((q % w) as i64, (q / w) as i64);
                let mut cap = radius;
                let mut balls = Vec::new();
                for step in 1..=settings.max_steps {
                    let hit = problem.nearest(p, height, Some(cap));
                    if let Some(hit) = hit.filter(|x| x.distance <= eps) {
                        return (balls, gray(&hit), step as u64, false);
                    }
                    if step == settings.max_steps {
                        let v = problem.nearest(p, height, None).map_or(0.0, |x| gray(&x));
                        return (balls, v, step as u64, true);
                    }
                    let dist = hit.map_or(cap, |x| x.distance);
                    let rr = dist - shrink;
                    let a = std::f64::consts::TAU * r.random::<f64>();
                    let y = [p[0] + rr * a.cos(), p[1] + rr * a.sin()];
                    if balls.len() < MAX_BALLS {
                        balls.push(Ball { p, r: rr, y });
                    }
                    p = super::wos::into_domain(y, &d, periodic);
                    cap = if hit.is_some() { radius.min(2.0 * dist) } else { radius };
                }
                unreachable!("the step limit ends every walk")
            };
            let results: Vec<(Vec<Ball>, f64, u64, bool)> = parallel_map(w * h, &walk);
            for (q, (balls, v, n, lim)) in results.into_iter().enumerate() {
                walks += 1;
                steps += n;
                limited += lim as u64;
                // The walk's own pixel at ρ = 0 (also where the walk took no step).
                num[q] += v;
                den[q] += 1.0;
                for (b, ball) in balls.iter().enumerate() {
                    let reach = cache.reach * ball.r;
                    let stride = lend_stride(reach / pw.min(ph));
                    let off = [rng.random_range(0..stride), rng.random_range(0..stride)];
                    let scale = (stride * stride) as f64;
                    let i0 = ((ball.p[0] - reach - d.xmin) / pw).floor() as i64;
                    let i1 = ((ball.p[0] + reach - d.xmin) / pw).floor() as i64;
                    let j0 = ((d.ymax - ball.p[1] - reach) / ph).floor() as i64;
                    let j1 = ((d.ymax - ball.p[1] + reach) / ph).floor() as i64;
                    for j in j0..=j1 {
                        if (j - off[1]).rem_euclid(stride) != 0 {
                            continue;
                        }
                        for i in i0..=i1 {
                            if (i - off[0]).rem_euclid(stride) != 0 {
                                continue;
                            }
                            if b == 0 && i == (q % w) as i64 && j == (q / w) as i64 {
                                continue;
                            }
                            let (t, x) = point(i, j);
                            let dx = [x[0] - ball.p[0], x[1] - ball.p[1]];
                            let rho2 = (dx[0] * dx[0] + dx[1] * dx[1]) / (ball.r * ball.r);
                            if rho2 >= cache.reach * cache.reach {
                                continue;
                            }
                            let e = [x[0] - ball.y[0], x[1] - ball.y[1]];
                            let kern = match variant {
                                Variant::NoKernel => 1.0,
                                _ => (1.0 - rho2) * ball.r * ball.r / (e[0] * e[0] + e[1] * e[1]),
                            };
                            let wt = scale * weight(rho2);
                            num[t] += wt * kern * v;
                            den[t] += wt * kern;
                        }
                    }
                }
            }
            for q in 0..w * h {
                round[q] += num[q] / den[q] / k_strata as f64;
            }
        }
        for q in 0..w * h {
            s1[q] += round[q];
            s2[q] += round[q] * round[q];
        }
    }
    let n = rounds as f64;
    let mean: Vec<f64> = s1.iter().map(|s| s / n).collect();
    let std_error = s1
        .iter()
        .zip(&s2)
        .map(|(a, b)| {
            let m = a / n;
            if rounds > 1 { (((b / n - m * m) * n / (n - 1.0)).max(0.0) / n).sqrt() } else { 0.0 }
        })
        .collect();
    ReferenceImage { width: size[0], height: size[1], mean, std_error, walks, steps, limited }
}

/// `f` over 0..n on every core, in order.
fn parallel_map<T: Send>(n: usize, f: &(dyn Fn(usize) -> T + Sync)) -> Vec<T> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, n.max(1));
    let mut parts: Vec<Vec<(usize, T)>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| scope.spawn(move || (t..n).step_by(threads).map(|q| (q, f(q))).collect::<Vec<_>>()))
            .collect();
        handles.into_iter().map(|h| h.join().expect("reference thread")).collect()
    });
    let mut all: Vec<(usize, T)> = parts.drain(..).flatten().collect();
    all.sort_by_key(|(q, _)| *q);
    all.into_iter().map(|(_, t)| t).collect()
}
