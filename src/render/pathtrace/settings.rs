//! The `[pt]` settings of the path tracer: the scene section itself, its
//! defaults and its one range check, and the scene's fixed light.

use serde::{Deserialize, Serialize};

use crate::streamlines::MAX_HEIGHT;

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

pub use crate::render::sampler::Sampler;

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
