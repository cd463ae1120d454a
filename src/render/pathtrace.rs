//! Method 2: path-traced extruded strips (paper section 3.3, eq. 9–11) as a
//! [`Pass`] of the render runner. The streamlines become a
//! [`StripMesh`] in the rescaled frame (geometry::strips) inside a
//! [`TriangleScene`] (rq or bvh); glsl/pt.comp traces paths through it with
//! the ground and the light analytic. The scene is exactly the one
//! `export::mitsuba` writes for Mitsuba 3, which is this method's reference
//! (scripts/compare_mitsuba.py, tests/it/pt.rs).
//!
//! The host half of the roughplastic material lives here: the tabulated
//! external transmittance T(cos θ) = 1 − R(cos θ) of the rough interface and
//! its internal reflectance 2∫R'(c) c dc (R' from inside, η → 1/η), which
//! Mitsuba precomputes the same way (roughplastic.cpp); they are computed
//! by quadrature over the visible normals, where the integrand is smooth.

use std::sync::Arc;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::geometry::strips::{Frame, StripMesh};
use crate::gpu::queries::{TriangleScene, device_buffer};
use crate::gpu::shared::{
    PT_FLAG_AREA_SAMPLING, PT_FLAG_INDEPENDENT, PT_MATERIAL_CONDUCTOR, PT_MATERIAL_DIFFUSE, PT_MATERIAL_PLASTIC,
    PtCounters, PtParams, StripNode, StripSceneHeader,
};
use crate::gpu::{Backend, Bind, Buffer, Context, GpuResult, Recorder};
use crate::output::Encoding;
use crate::render::accumulate::Accumulator;
use crate::render::kernel::PersistentKernel;
use crate::render::method::MethodStats;
use crate::render::runner::{Batch, Pass, RunReport};
use crate::streamlines::{MAX_HEIGHT, Streamlines};

/// Entries of the plastic's transmittance table over cos θ ∈ [0, 1]
/// (Mitsuba's MI_ROUGH_TRANSMITTANCE_RES).
pub(crate) const TRANSMITTANCE_RES: usize = 64;

/// The line material (`[pt] material`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LineMaterial {
    /// Mitsuba's roughplastic, GGX.
    Plastic,
    /// Mitsuba's roughconductor with material "none" (a perfect reflector
    /// under a GGX surface), times `specular`.
    Conductor,
    /// Lambertian with reflectance `diffuse`.
    Diffuse,
}

impl LineMaterial {
    pub fn name(self) -> &'static str {
        match self {
            LineMaterial::Plastic => "plastic",
            LineMaterial::Conductor => "conductor",
            LineMaterial::Diffuse => "diffuse",
        }
    }
}

/// `[pt] light_sampling`: how the area light is sampled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LightSampling {
    /// Uniform in the solid angle the light subtends (lower variance).
    #[default]
    SolidAngle,
    /// Uniform by area, as Mitsuba's area emitter.
    Area,
}

/// `[pt] sampler`: where the paths' random numbers come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sampler {
    /// Owen-scrambled Sobol' points.
    #[default]
    Sobol,
    /// Independent numbers, as Mitsuba's `independent` sampler.
    Independent,
}

/// The `[pt]` settings: the scene section itself (docs/scene.md), with its
/// defaults and one range check ([`PtSettings::check`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PtSettings {
    /// Strip half-width at fade 1, in units of d_sep.
    pub half_width: f64,
    /// Heights: a line's h ∈ [0, 0.1] (from the seed or lines.json) maps
    /// linearly onto this range, in the rescaled frame.
    pub height: [f64; 2],
    pub material: LineMaterial,
    /// GGX roughness.
    pub alpha: f64,
    /// The lines' diffuse reflectance (plastic, diffuse).
    pub diffuse: f64,
    /// The lines' specular reflectance (plastic, conductor).
    pub specular: f64,
    pub int_ior: f64,
    pub ext_ior: f64,
    /// The ground's reflectance.
    pub ground: f64,
    /// The light's radiance.
    pub radiance: f64,
    /// Mitsuba's max_depth: the longest path has max_depth − 1 bounces
    /// before it reaches the light (2: direct light only).
    pub max_depth: u32,
    /// Russian roulette from this depth on (Mitsuba's rr_depth).
    pub rr_depth: u32,
    pub light_sampling: LightSampling,
    pub sampler: Sampler,
}

impl Default for PtSettings {
    fn default() -> Self {
        PtSettings {
            half_width: 0.35,
            height: [0.0, MAX_HEIGHT],
            material: LineMaterial::Plastic,
            alpha: 0.2,
            diffuse: 0.5,
            specular: 1.0,
            int_ior: 1.49,
            ext_ior: 1.000277,
            ground: 0.3,
            radiance: 3.0,
            max_depth: 8,
            rr_depth: 5,
            light_sampling: LightSampling::SolidAngle,
            sampler: Sampler::Sobol,
        }
    }
}

/// The light's size relative to the domain, and its height.
pub const LIGHT_SCALE: f64 = 1.3;
pub const LIGHT_Z: f64 = 1.0;

impl PtSettings {
    /// Checks ranges; names the key at fault.
    pub fn check(&self) -> Result<(), String> {
        let unit = |v: f64| v.is_finite() && (0.0..=1.0).contains(&v);
        if !(self.half_width.is_finite() && self.half_width > 0.0 && self.half_width <= 10.0) {
            return Err(format!("[pt] half_width = {}: must be in (0, 10] (units of d_sep)", self.half_width));
        }
        let [lo, hi] = self.height;
        if !(unit(lo) && unit(hi) && lo <= hi && hi > 0.0) {
            return Err(format!(
                "[pt] height = [{lo}, {hi}]: must be a range [lo, hi] inside [0, 1] with lo <= hi and hi > 0"
            ));
        }
        if !(self.alpha.is_finite() && self.alpha > 0.0 && self.alpha <= 1.0) {
            return Err(format!("[pt] alpha = {}: must be in (0, 1]", self.alpha));
        }
        for (key, v) in [("diffuse", self.diffuse), ("specular", self.specular), ("ground", self.ground)] {
            if !unit(v) {
                return Err(format!("[pt] {key} = {v}: a reflectance in [0, 1]"));
            }
        }
        for (key, v) in [("int_ior", self.int_ior), ("ext_ior", self.ext_ior)] {
            if !(v.is_finite() && (1.0..=4.0).contains(&v)) {
                return Err(format!("[pt] {key} = {v}: must be in [1, 4]"));
            }
        }
        if self.int_ior == self.ext_ior {
            return Err("[pt] int_ior = ext_ior: the plastic's coating needs two different indices".into());
        }
        if !(self.radiance.is_finite() && self.radiance > 0.0 && self.radiance <= 1e6) {
            return Err(format!("[pt] radiance = {}: must be in (0, 1e6]", self.radiance));
        }
        if !(1..=1024).contains(&self.max_depth) {
            return Err(format!("[pt] max_depth = {}: must be in [1, 1024] (2: direct light only)", self.max_depth));
        }
        if !(1..=1024).contains(&self.rr_depth) {
            return Err(format!("[pt] rr_depth = {}: must be in [1, 1024]", self.rr_depth));
        }
        Ok(())
    }

    /// eta of the plastic's interface.
    pub fn eta(&self) -> f64 {
        (self.int_ior as f32 / self.ext_ior as f32) as f64
    }

    /// Mitsuba's specular sampling weight s / (d + s).
    pub(crate) fn specular_sampling_weight(&self) -> f64 {
        let (d, s) = (self.diffuse, self.specular);
        if d + s > 0.0 { s / (d + s) } else { 0.5 }
    }
}

// ---- the plastic's tables ------------------------------------------------------
// Mitsuba 3.9.1 builds them in roughplastic.cpp with the quadratures of
// microfacet.h: T(μ) = ∫ (1 − F) G1(wt) over the visible normals (wt the
// refracted direction), 32×32 Gauss–Legendre points of the visible-normal
// sample square, at μ_j = max(1e-6, j/63); the internal reflectance is
// 2·mean_j(μ_j R(μ_j, 1/η)), R = ∫ F G1(wr) over the visible normals on
// 128×128 points (the plain mean over the 64 table points, not an exact
// integral: the exact one is 1.3% higher, which would shift the diffuse
// level by as much). Matching these keeps flowmc's expectation on
// Mitsuba's; tests check the numbers against values read off Mitsuba.

/// GGX Smith masking of v (local frame) by m.
fn ggx_g1(v: DVec3, m: DVec3, alpha: f64) -> f64 {
    if v.dot(m) * v.z <= 0.0 {
        return 0.0;
    }
    let xy2 = v.x * v.x + v.y * v.y;
    if xy2 == 0.0 {
        return 1.0;
    }
    let t2 = alpha * alpha * xy2 / (v.z * v.z);
    2.0 / (1.0 + (1.0 + t2).sqrt())
}

/// Unpolarized dielectric Fresnel, eta = η_t/η_i for cos_i > 0: the
/// reflectance and the signed cosine of the refracted direction.
pub(crate) fn fresnel_dielectric(cos_i: f64, eta: f64) -> (f64, f64) {
    let eta_it = if cos_i >= 0.0 { eta } else { 1.0 / eta };
    let eta_ti = 1.0 / eta_it;
    let cos_t2 = 1.0 - (1.0 - cos_i * cos_i) * eta_ti * eta_ti;
    let ci = cos_i.abs();
    let ct = cos_t2.max(0.0).sqrt();
    let a_s = (ci - eta_it * ct) / (ci + eta_it * ct);
    let a_p = (ct - eta_it * ci) / (ct + eta_it * ci);
    let r = if ci == 0.0 { 1.0 } else { 0.5 * (a_s * a_s + a_p * a_p) };
    (r, -cos_i.signum() * ct)
}

/// Shirley–Chiu's concentric map of the unit square onto the unit disk.
fn concentric_disk(u: [f64; 2]) -> (f64, f64) {
    let (x, y) = (2.0 * u[0] - 1.0, 2.0 * u[1] - 1.0);
    if x == 0.0 && y == 0.0 {
        return (0.0, 0.0);
    }
    let q = std::f64::consts::FRAC_PI_4;
    let (r, phi) = if x.abs() < y.abs() { (y, 2.0 * q - q * (x / y)) } else { (x, q * (y / x)) };
    (r * phi.cos(), r * phi.sin())
}

/// A GGX visible normal for wi from the square point u (the stretch,
/// sample, unstretch construction on a concentric disk).
fn ggx_visible_normal(wi: DVec3, alpha: f64, u: [f64; 2]) -> DVec3 {
    let wp = DVec3::new(alpha * wi.x, alpha * wi.y, wi.z).normalize();
    let st2 = 1.0 - wp.z * wp.z;
    let (sin_phi, cos_phi) = if st2 <= 4.0 * f32::EPSILON as f64 {
        (0.0, 1.0)
    } else {
        let st = st2.sqrt();
        ((wp.y / st).clamp(-1.0, 1.0), (wp.x / st).clamp(-1.0, 1.0))
    };
    let c = wp.z;
    let (px, py) = concentric_disk(u);
    let s = 0.5 * (1.0 + c);
    let py = (1.0 - s) * (1.0 - px * px).max(0.0).sqrt() + s * py;
    let z = (1.0 - px * px - py * py).max(0.0).sqrt();
    let st = (1.0 - c * c).max(0.0).sqrt();
    let norm = 1.0 / (st * py + c * z);
    let (sx, sy) = ((c * py - st * z) * norm, px * norm);
    let (mx, my) = ((cos_phi * sx - sin_phi * sy) * alpha, (sin_phi * sx + cos_phi * sy) * alpha);
    DVec3::new(-mx, -my, 1.0).normalize()
}

/// Gauss–Legendre nodes and weights on [-1, 1].
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                    p0 = p1;
                    p1 = p2;
                }
                dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let dx = p1 / dp;
                x -= dx;
                if dx.abs() < 1e-15 {
                    break;
                }
            }
            (x, 2.0 / ((1.0 - x * x) * dp * dp))
        })
        .collect()
}

/// The Gauss–Legendre rules the tables use (32, 64 and 128 points), each
/// computed once: a pass build evaluates the rules 128 times.
fn gauss_legendre_cached(n: usize) -> &'static [(f64, f64)] {
    use std::sync::OnceLock;
    static RULES: [OnceLock<Vec<(f64, f64)>>; 3] = [OnceLock::new(), OnceLock::new(), OnceLock::new()];
    let k = match n {
        32 => 0,
        64 => 1,
        128 => 2,
        _ => panic!("no cached Gauss-Legendre rule of {n} points"),
    };
    RULES[k].get_or_init(|| gauss_legendre(n))
}

/// ∫ over the visible-normal square of g(wi, m), on n×n Gauss–Legendre points.
fn over_visible_normals(n: usize, wi: DVec3, alpha: f64, g: impl Fn(DVec3) -> f64) -> f64 {
    let nodes = gauss_legendre_cached(n);
    let mut sum = 0.0;
    for &(xa, wa) in nodes {
        for &(xb, wb) in nodes {
            let m = ggx_visible_normal(wi, alpha, [0.5 * xa + 0.5, 0.5 * xb + 0.5]);
            sum += 0.25 * wa * wb * g(m);
        }
    }
    sum
}

/// The specular albedo of the rough interface lit from cos θ = `mu`.
pub(crate) fn rough_reflectance(mu: f64, eta: f64, alpha: f64) -> f64 {
    let wi = DVec3::new((1.0 - mu * mu).max(0.0).sqrt(), 0.0, mu);
    let n = if eta > 1.0 { 32 } else { 128 };
    over_visible_normals(n, wi, alpha, |m| {
        let wo = 2.0 * wi.dot(m) * m - wi;
        if wo.z <= 0.0 || wi.z <= 0.0 { 0.0 } else { ggx_g1(wo, m, alpha) * fresnel_dielectric(wi.dot(m), eta).0 }
    })
}

/// The transmittance of the rough interface lit from cos θ = `mu`.
pub(crate) fn rough_transmittance(mu: f64, eta: f64, alpha: f64) -> f64 {
    let wi = DVec3::new((1.0 - mu * mu).max(0.0).sqrt(), 0.0, mu);
    let n = if eta > 1.0 { 32 } else { 128 };
    over_visible_normals(n, wi, alpha, |m| {
        let cos_im = wi.dot(m);
        let (f, cos_t) = fresnel_dielectric(cos_im, eta);
        let eta_ti = if cos_im >= 0.0 { 1.0 / eta } else { eta };
        let wt = m * (cos_im * eta_ti + cos_t) - wi * eta_ti;
        if wt.z * wi.z >= 0.0 { 0.0 } else { ggx_g1(wt, m, alpha) * (1.0 - f) }
    })
}

/// The directional albedo ∫ f cos dωo of the line material lit from
/// cos θ = `mu`, by quadrature on the host (tests hold the GPU's BSDF to it):
/// conductor ∫ G1(wo) over the visible normals; plastic its specular
/// albedo plus ρd/(1 − Fdr)/η² · T(μ) · 2∫T(μo) μo dμo; diffuse ρd.
pub fn albedo(settings: &PtSettings, mu: f64) -> f64 {
    let alpha = settings.alpha;
    match settings.material {
        LineMaterial::Diffuse => settings.diffuse,
        LineMaterial::Conductor => {
            let wi = DVec3::new((1.0 - mu * mu).max(0.0).sqrt(), 0.0, mu);
            let a = over_visible_normals(128, wi, alpha, |m| {
                let wo = 2.0 * wi.dot(m) * m - wi;
                if wo.z <= 0.0 { 0.0 } else { ggx_g1(wo, m, alpha) }
            });
            a * settings.specular
        }
        LineMaterial::Plastic => {
            let eta = settings.eta();
            let (table, internal) = plastic_tables(settings);
            let lerp = |c: f64| {
                let x = c.clamp(0.0, 1.0) * (table.len() - 1) as f64;
                let i = (x as usize).min(table.len() - 2);
                table[i] as f64 + (table[i + 1] as f64 - table[i] as f64) * (x - i as f64)
            };
            let t_mean: f64 = gauss_legendre_cached(64)
                .iter()
                .map(|&(x, w)| {
                    let c = 0.5 * x + 0.5;
                    0.5 * w * 2.0 * c * lerp(c)
                })
                .sum();
            let spec = rough_reflectance(mu, eta, alpha) * settings.specular;
            spec + settings.diffuse / (1.0 - internal) / (eta * eta) * lerp(mu) * t_mean
        }
    }
}

/// The plastic's tables: T at cos θ = k/(TRANSMITTANCE_RES − 1), and the
/// internal reflectance, as Mitsuba computes them (η in f32 as Mitsuba has it).
pub(crate) fn plastic_tables(settings: &PtSettings) -> (Vec<f32>, f64) {
    let eta = (settings.int_ior as f32 / settings.ext_ior as f32) as f64;
    let mus: Vec<f64> = (0..TRANSMITTANCE_RES).map(|k| (k as f64 / (TRANSMITTANCE_RES - 1) as f64).max(1e-6)).collect();
    let table = mus.iter().map(|&mu| rough_transmittance(mu, eta, settings.alpha).clamp(0.0, 1.0) as f32).collect();
    let internal = 2.0 * mus.iter().map(|&mu| mu * rough_reflectance(mu, 1.0 / eta, settings.alpha)).sum::<f64>()
        / mus.len() as f64;
    (table, internal)
}

/// The line material as the shaders read it (`PtParams`, `BsdfTestParams`).
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialWords {
    /// `PT_MATERIAL_*`.
    pub kind: u32,
    /// alpha, eta, diffuse reflectance, specular reflectance.
    pub material: [f32; 4],
    /// Specular sampling weight, internal reflectance, 1/eta², table size.
    pub plastic: [f32; 4],
    /// The plastic's external transmittance over cos θ (two unread entries
    /// for the other materials).
    pub table: Vec<f32>,
}

impl MaterialWords {
    pub fn of(settings: &PtSettings) -> MaterialWords {
        let (table, internal) =
            if settings.material == LineMaterial::Plastic { plastic_tables(settings) } else { (vec![1.0; 2], 0.0) };
        let kind = match settings.material {
            LineMaterial::Plastic => PT_MATERIAL_PLASTIC,
            LineMaterial::Conductor => PT_MATERIAL_CONDUCTOR,
            LineMaterial::Diffuse => PT_MATERIAL_DIFFUSE,
        };
        let eta = settings.eta();
        MaterialWords {
            kind,
            material: [settings.alpha as f32, eta as f32, settings.diffuse as f32, settings.specular as f32],
            plastic: [
                settings.specular_sampling_weight() as f32,
                internal as f32,
                (1.0 / (eta * eta)) as f32,
                table.len() as f32,
            ],
            table,
        }
    }
}

/// The strip scene of `lines` with `settings`: heights mapped onto the
/// `[pt] height` range, half-width in the rescaled frame.
pub fn strip_mesh(lines: &Streamlines, settings: &PtSettings, d_sep: f64) -> StripMesh {
    let frame = Frame::of(&lines.domain);
    let [lo, hi] = settings.height;
    let mut mapped = lines.clone();
    for l in &mut mapped.lines {
        l.height = lo + (hi - lo) * (l.height / MAX_HEIGHT).clamp(0.0, 1.0);
    }
    StripMesh::build(&mapped, settings.half_width * d_sep * frame.scale)
}

/// The figures of a path-tracing run (the stats' per-method object).
#[derive(Clone, Debug, Default, Serialize)]
pub struct PtFigures {
    pub paths: u64,
    /// Rays traced against the strips (closest hit and shadow).
    pub rays: u64,
    /// Surface interactions per path.
    pub mean_depth: f64,
    pub rays_per_s: f64,
    pub triangles: usize,
    pub lines: usize,
    pub material: &'static str,
    pub max_depth: u32,
    pub light_sampling: &'static str,
    pub sampler: &'static str,
}

/// The strips' BVH as pt.comp's bvh traversal reads it (gpu::shared::
/// StripNode): one node per interior node (or one for a tree that is a
/// single leaf, its second child empty), both children's boxes in 16-bit
/// quanta of the root box, rounded outwards by two quanta (bvh::quantize).
/// Returns the nodes and the frame's origin and quantum.
pub fn strip_nodes(bvh: &crate::gpu::bvh::Bvh) -> (Vec<StripNode>, [f32; 4], [f32; 4]) {
    use crate::gpu::bvh::{LEAF_BIT, child_codes, quantize, segment_frame};
    let Some(root) = bvh.nodes.first() else {
        return (Vec::new(), [0.0; 4], [1.0, 1.0, 1.0, 0.0]);
    };
    // segment_frame works per axis: x and y, then z twice.
    let fxy = segment_frame([root.lo_x, root.lo_y], [root.hi_x, root.hi_y]);
    let fz = segment_frame([root.lo_z, root.lo_z], [root.hi_z, root.hi_z]);
    let boxed = |c: usize| -> [u32; 3] {
        let n = &bvh.nodes[c];
        let xy = quantize([n.lo_x, n.lo_y, n.hi_x, n.hi_y], fxy);
        let z = quantize([n.lo_z, n.lo_z, n.hi_z, n.hi_z], fz);
        [xy[0], xy[1], (z[0] & 0xffff) | (z[1] & 0xffff) << 16]
    };
    let codes = child_codes(bvh);
    let node = |b0: [u32; 3], c0: u32, b1: [u32; 3], c1: u32| StripNode {
        boxes: [b0[0], b0[1], b0[2], b1[0]],
        rest: [b1[1], b1[2], c0, c1],
    };
    let frame = ([fxy[0], fxy[1], fz[0], 0.0], [fxy[2], fxy[3], fz[2], 0.0]);
    if root.count > 0 {
        return (vec![node(boxed(0), codes[0], [0xffff, 0, 0xffff], LEAF_BIT)], frame.0, frame.1);
    }
    let nodes = bvh
        .nodes
        .iter()
        .enumerate()
        .filter(|(_, n)| n.count == 0)
        .map(|(i, n)| node(boxed(i + 1), codes[i + 1], boxed(n.first as usize), codes[n.first as usize]))
        .collect();
    (nodes, frame.0, frame.1)
}

/// The strips on the GPU as pt.comp's strip queries read them.
struct StripScene {
    header: Buffer,
    _arrays: Vec<Buffer>,
    /// rq: the triangles' acceleration structure.
    triangles: Option<TriangleScene>,
}

impl StripScene {
    fn new(ctx: &Arc<Context>, mesh: &StripMesh) -> GpuResult<StripScene> {
        let mut header = StripSceneHeader::default();
        let (arrays, triangles) = match ctx.backend() {
            Backend::Rq => {
                let scene = TriangleScene::new(ctx, &mesh.triangle_soup())?;
                let normals = device_buffer(ctx, "pt.normals", &mesh.unit_normals())?;
                header.prims = normals.shader_address()?;
                header.count = mesh.triangles.len() as u32;
                (vec![normals], Some(scene))
            }
            Backend::Bvh => {
                let prisms = mesh.prisms();
                let boxes: Vec<[f32; 6]> = prisms
                    .iter()
                    .map(|p| {
                        let xs = [p.a[0], p.a[2], p.b[0], p.b[2]];
                        let ys = [p.a[1], p.a[3], p.b[1], p.b[3]];
                        let lo = |v: [f32; 4]| v.iter().copied().fold(f32::INFINITY, f32::min);
                        let hi = |v: [f32; 4]| v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                        [lo(xs), lo(ys), 0.0, hi(xs), hi(ys), p.height]
                    })
                    .collect();
                let bvh = crate::gpu::bvh::build(&boxes, crate::gpu::bvh::DEFAULT_MAX_LEAF);
                let leaf_order: Vec<_> = bvh.prim_index.iter().map(|&i| prisms[i as usize]).collect();
                let prims = device_buffer(ctx, "pt.prisms", &leaf_order)?;
                let (nodes, origin, quantum) = strip_nodes(&bvh);
                header.node_count = nodes.len() as u32;
                let nodes = device_buffer(ctx, "pt.bvh_nodes", &nodes)?;
                header.prims = prims.shader_address()?;
                header.nodes = nodes.shader_address()?;
                header.count = prisms.len() as u32;
                header.origin = origin;
                header.quantum = quantum;
                (vec![prims, nodes], None)
            }
        };
        let header = device_buffer(ctx, "pt.strips", &[header])?;
        Ok(StripScene { header, _arrays: arrays, triangles })
    }

    fn binds(&self) -> [Bind<'_>; 2] {
        match &self.triangles {
            Some(t) => [Bind::Buffer(&self.header), t.binds()[1]],
            None => [Bind::Buffer(&self.header), Bind::Buffer(&self.header)],
        }
    }
}

pub struct PtPass {
    kernel: PersistentKernel<PtParams, PtCounters>,
    scene: StripScene,
    _table: Buffer,
    params: PtParams,
    paths: u64,
    rays: u64,
    vertices: u64,
    figures: PtFigures,
}

impl PtPass {
    /// Uploads the strips of `lines` for a `size` image; `d_sep` is in
    /// domain units.
    pub fn new(
        ctx: &Arc<Context>,
        lines: &Streamlines,
        size: [u32; 2],
        settings: &PtSettings,
        d_sep: f64,
        seed: u32,
    ) -> Result<PtPass, crate::Error> {
        let mesh = strip_mesh(lines, settings, d_sep);
        if mesh.triangles.is_empty() {
            return Err(crate::Error::Input(format!(
                "pt: no strips to render ({} streamlines, none with two points)",
                lines.lines.len()
            )));
        }
        PtPass::with_mesh(ctx, &mesh, Frame::of(&lines.domain), size, settings, seed, lines.lines.len())
    }

    /// As [`PtPass::new`] with the mesh given (tests: no strips at all).
    pub fn with_mesh(
        ctx: &Arc<Context>,
        mesh: &StripMesh,
        frame: Frame,
        size: [u32; 2],
        settings: &PtSettings,
        seed: u32,
        line_count: usize,
    ) -> Result<PtPass, crate::Error> {
        settings.check().map_err(crate::Error::Input)?;
        let scene = StripScene::new(ctx, mesh)?;
        let words = MaterialWords::of(settings);
        let table = device_buffer(ctx, "pt.table", &words.table)?;
        let kernel = PersistentKernel::new(ctx, "pt", size)?;
        let top = mesh.positions.iter().fold(0.0f32, |m, p| m.max(p[2]));
        let params = PtParams {
            width: size[0],
            height: size[1],
            seed,
            max_depth: settings.max_depth,
            rr_depth: settings.rr_depth,
            flags: words.kind
                | if settings.light_sampling == LightSampling::Area { PT_FLAG_AREA_SAMPLING } else { 0 }
                | if settings.sampler == Sampler::Independent { PT_FLAG_INDEPENDENT } else { 0 },
            film: [
                frame.half_extent.x as f32,
                frame.half_extent.y as f32,
                top * (1.0 + 1e-6) + 1e-6,
                settings.ground as f32,
            ],
            light: [
                (LIGHT_SCALE * frame.half_extent.x) as f32,
                (LIGHT_SCALE * frame.half_extent.y) as f32,
                LIGHT_Z as f32,
                settings.radiance as f32,
            ],
            material: words.material,
            plastic: words.plastic,
            table: table.shader_address()?,
            ..Default::default()
        };
        let figures = PtFigures {
            triangles: mesh.triangles.len(),
            lines: line_count,
            material: settings.material.name(),
            max_depth: settings.max_depth,
            light_sampling: if settings.light_sampling == LightSampling::Area { "area" } else { "solid angle" },
            sampler: if settings.sampler == Sampler::Independent { "independent" } else { "sobol" },
            ..Default::default()
        };
        Ok(PtPass { kernel, scene, _table: table, params, paths: 0, rays: 0, vertices: 0, figures })
    }

    /// The figures so far; `render_s` gives rays_per_s.
    pub fn figures(&self, render_s: f64) -> PtFigures {
        let mut f = self.figures.clone();
        f.paths = self.paths;
        f.rays = self.rays;
        if self.paths > 0 {
            f.mean_depth = self.vertices as f64 / self.paths as f64;
        }
        if render_s > 0.0 {
            f.rays_per_s = self.rays as f64 / render_s;
        }
        f
    }
}

impl Pass for PtPass {
    fn name(&self) -> &'static str {
        "pt"
    }

    fn record(&self, rec: &mut Recorder<'_>, acc: &Accumulator, batch: Batch) -> GpuResult<()> {
        let params = PtParams { row0: batch.row0, rows: batch.rows, s0: batch.s0, s1: batch.s1, ..self.params };
        self.kernel.record(rec, acc, batch, self.scene.binds(), &params)
    }

    fn after_batch(&mut self) -> GpuResult<()> {
        let c = self.kernel.counters()?;
        self.paths += c.paths as u64;
        self.rays += c.rays_lo as u64 | (c.rays_hi as u64) << 32;
        self.vertices += c.vertices_lo as u64 | (c.vertices_hi as u64) << 32;
        Ok(())
    }

    fn encoding(&self) -> Encoding {
        Encoding::Radiometric
    }

    fn channels(&self) -> u32 {
        1
    }

    fn reset_counters(&mut self) {
        (self.paths, self.rays, self.vertices) = (0, 0, 0);
    }

    fn stats(&self, run: &RunReport) -> MethodStats {
        MethodStats::Pt(self.figures(run.render_s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plastic_tables_match_mitsuba() {
        // Read off Mitsuba 3.9.1's roughplastic (GGX, α = 0.2, 1.49/1.000277).
        let (t, internal) = plastic_tables(&PtSettings::default());
        for (k, want) in [(0, 0.6545324), (1, 0.6641535), (16, 0.7974947), (32, 0.9026264), (63, 0.9585811)] {
            assert!((t[k] as f64 - want).abs() < 2e-5, "T[{k}] = {} (Mitsuba {want})", t[k]);
        }
        assert!((internal - 0.4799819).abs() < 2e-5, "internal reflectance {internal}");
    }

    #[test]
    fn strip_nodes_hold_every_prism_inside_its_quantized_box() {
        use crate::gpu::bvh::{DEFAULT_MAX_LEAF, LEAF_BIT, build};
        // 300 random boxes in a thin slab, as strips make.
        let mut x = 12345u64;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 40) as f32 / (1u64 << 24) as f32
        };
        let boxes: Vec<[f32; 6]> = (0..300)
            .map(|_| {
                let (cx, cy, h) = (2.0 * next() - 1.0, 2.0 * next() - 1.0, 0.1 * next());
                [cx, cy, 0.0, cx + 0.01 * next(), cy + 0.01 * next(), h]
            })
            .collect();
        let bvh = build(&boxes, DEFAULT_MAX_LEAF);
        let (nodes, o, q) = strip_nodes(&bvh);
        let deq = |w: [u32; 3]| {
            let lo = [(w[0] & 0xffff) as f32, (w[0] >> 16) as f32, (w[2] & 0xffff) as f32];
            let hi = [(w[1] & 0xffff) as f32, (w[1] >> 16) as f32, (w[2] >> 16) as f32];
            let f = |v: [f32; 3]| [o[0] + v[0] * q[0], o[1] + v[1] * q[1], o[2] + v[2] * q[2]];
            (f(lo), f(hi))
        };
        let mut seen = vec![0; boxes.len()];
        let mut stack = vec![0u32];
        while let Some(i) = stack.pop() {
            let n = nodes[i as usize];
            let words = [n.boxes[0], n.boxes[1], n.boxes[2], n.boxes[3], n.rest[0], n.rest[1]];
            for (k, code) in [n.rest[2], n.rest[3]].into_iter().enumerate() {
                let (lo, hi) = deq([words[3 * k], words[3 * k + 1], words[3 * k + 2]]);
                if code & LEAF_BIT == 0 {
                    stack.push(code);
                    continue;
                }
                let (first, count) = (code & 0x0fff_ffff, (code >> 28) & 7);
                for &p in &bvh.prim_index[first as usize..(first + count) as usize] {
                    let b = boxes[p as usize];
                    seen[p as usize] += 1;
                    for a in 0..3 {
                        assert!(lo[a] <= b[a] && b[3 + a] <= hi[a], "prism {p} axis {a}: {b:?} not in {lo:?}..{hi:?}");
                    }
                }
            }
        }
        assert!(seen.iter().all(|&c| c == 1), "every prism in exactly one leaf");
    }

    #[test]
    fn fresnel_known_values() {
        // Normal incidence: ((η − 1)/(η + 1))²; total internal reflection past the critical angle.
        let (r, ct) = fresnel_dielectric(1.0, 1.5);
        assert!((r - 0.04).abs() < 1e-12 && (ct + 1.0).abs() < 1e-12);
        assert_eq!(fresnel_dielectric(0.3, 1.0 / 1.5).0, 1.0);
        assert!(fresnel_dielectric(0.01, 1.5).0 > 0.9);
    }

    #[test]
    fn bad_settings_name_the_key() {
        let bad = |f: fn(&mut PtSettings), key: &str| {
            let mut s = PtSettings::default();
            f(&mut s);
            let e = s.check().unwrap_err();
            assert!(e.contains(key), "{e}");
        };
        bad(|s| s.half_width = -1.0, "half_width");
        bad(|s| s.height = [0.0, 1.5], "height");
        bad(|s| s.height = [0.5, 0.2], "height");
        bad(|s| s.alpha = 0.0, "alpha");
        bad(|s| s.max_depth = 0, "max_depth");
        bad(|s| s.ground = f64::NAN, "ground");
        assert!(PtSettings::default().check().is_ok());
    }
}
