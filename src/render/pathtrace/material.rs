//! The host half of the line materials: the roughplastic's tabulated
//! external transmittance T(cos θ) = 1 − R(cos θ) of the rough interface and
//! its internal reflectance 2∫R'(c) c dc (R' from inside, η → 1/η), which
//! Mitsuba precomputes the same way (roughplastic.cpp); they are computed by
//! quadrature over the visible normals, where the integrand is smooth. Also
//! the directional albedo the tests hold the GPU's BSDF to, and the words
//! the shaders read the material from.

use glam::DVec3;

use super::settings::{LineMaterial, PtSettings};
use crate::gpu::shared::{PT_MATERIAL_CONDUCTOR, PT_MATERIAL_DIFFUSE, PT_MATERIAL_PLASTIC};

/// Entries of the plastic's transmittance table over cos θ ∈ [0, 1]
/// (Mitsuba's MI_ROUGH_TRANSMITTANCE_RES).
pub(crate) const TRANSMITTANCE_RES: usize = 64;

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
