//! Method 1: transmissive diffusion curves by Walk-on-Spheres (paper
//! section 3.2, eq. 4–7) as a [`Pass`] of the render runner: the
//! streamlines' segments and grays go into a [`SegmentScene`] (rq or bvh),
//! and `glsl/wos.comp` runs each pixel's walks. The CPU reference of the
//! same estimator is `reference::wos`.
//!
//! Units: `epsilon` and `radius` are fractions of the domain width, like
//! `d_sep`. Defaults (measured; see docs/scene.md): ε = 5e-4 W (halving it
//! changes the default scene's 256-spp image by far less than its noise,
//! tests/it/wos.rs; 1e-4 W takes 8.0 steps a walk against 5.6), the ball radius
//! cap R = 2 d_sep (4 d_sep changed neither steps nor time), a step limit
//! of 256 (no walk of the default scene reaches it).

use std::sync::Arc;

use serde::Serialize;

use crate::gpu::queries::SegmentScene;
use crate::gpu::shared::{WOS_FLAG_INDEPENDENT, WOS_FLAG_OPAQUE, WosCounters, WosParams};
use crate::gpu::{Context, GpuResult, Recorder};
use crate::output::Encoding;
use crate::render::accumulate::Accumulator;
use crate::render::kernel::PersistentKernel;
use crate::render::method::MethodStats;
use crate::render::runner::{Batch, Pass, RunReport};
use crate::render::sampler::Sampler;
use crate::streamlines::Streamlines;

/// The `[wos]` settings, in the scene's units: the scene section itself,
/// with its defaults and one range check ([`WosSettings::check`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WosSettings {
    /// A walk ends this close to a closed boundary: a fraction of the domain width.
    pub epsilon: f64,
    /// The largest ball (the capsule radius R): a fraction of the domain
    /// width; `None`: 2 d_sep.
    pub radius: Option<f64>,
    /// The step limit of one walk.
    pub max_steps: u32,
    /// Fades open the curves (eq. 6); false: every curve point is closed
    /// (classic double-sided diffusion curves).
    pub transmissive: bool,
    /// Where the walks' random numbers come from: pixel position, height
    /// and step directions.
    pub sampler: Sampler,
    /// Pointwise walks, or walks whose balls lend their values to the
    /// pixels inside them (`crate::render::wos_cache`).
    pub cache: WosCache,
    /// Height strata per round of the cached estimator.
    pub strata: u32,
    /// The cached estimator: a ball lends to points within this fraction
    /// of its radius.
    pub reach: f64,
}

/// `[wos] cache`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WosCache {
    /// Every walk answers for its own pixel (the paper's estimator).
    #[default]
    None,
    /// Mean value caching (`crate::render::wos_cache`).
    MeanValue,
}

impl WosCache {
    pub fn name(self) -> &'static str {
        match self {
            WosCache::None => "none",
            WosCache::MeanValue => "mean-value",
        }
    }
}

impl Default for WosSettings {
    fn default() -> Self {
        WosSettings {
            epsilon: DEFAULT_EPSILON,
            radius: None,
            max_steps: DEFAULT_MAX_STEPS,
            transmissive: true,
            sampler: Sampler::default(),
            cache: WosCache::None,
            strata: DEFAULT_STRATA,
            reach: DEFAULT_REACH,
        }
    }
}

/// Default height strata of the cached estimator (at equal walks 16 gave a
/// 1.20× lower squared error than 1 and 1.07× lower than 4; the experiment
/// in tests/it/wos_cache.rs).
pub(crate) const DEFAULT_STRATA: u32 = 16;
/// Default reach of a lending ball (0.7 and 0.85 lowered the squared error
/// by 1.10× and 1.13× for 2× and 2.9× the lending there).
pub(crate) const DEFAULT_REACH: f64 = 0.5;

/// Default ε as a fraction of the domain width.
pub(crate) const DEFAULT_EPSILON: f64 = 5e-4;
/// Default step limit.
pub(crate) const DEFAULT_MAX_STEPS: u32 = 256;
/// Default R in units of d_sep.
pub const DEFAULT_RADIUS_D_SEP: f64 = 2.0;

impl WosSettings {
    /// Checks ranges; names the key at fault.
    pub fn check(&self) -> Result<(), String> {
        if !(self.epsilon.is_finite() && self.epsilon > 0.0 && self.epsilon <= 0.1) {
            return Err(format!(
                "[wos] epsilon = {}: must be in (0, 0.1] (a fraction of the domain width)",
                self.epsilon
            ));
        }
        if let Some(r) = self.radius
            && !(r.is_finite() && r > 0.0 && r <= 10.0)
        {
            return Err(format!("[wos] radius = {r}: must be in (0, 10] (a fraction of the domain width)"));
        }
        if !(1..=1_000_000).contains(&self.max_steps) {
            return Err(format!("[wos] max_steps = {}: must be in [1, 1000000]", self.max_steps));
        }
        if !(1..=1024).contains(&self.strata) {
            return Err(format!("[wos] strata = {}: must be in [1, 1024]", self.strata));
        }
        if !(self.reach.is_finite() && self.reach > 0.0 && self.reach < 1.0) {
            return Err(format!("[wos] reach = {}: must be in (0, 1) (a fraction of a ball's radius)", self.reach));
        }
        Ok(())
    }
}

/// How far inside its ball a step lands, in domain units: 16 f32 rounding
/// units of the largest coordinate, so that a point computed next to a curve
/// never lands on its far side (it would take the other side's gray), and
/// at most ε/2. Any ball inside the free region keeps WoS unbiased; half an
/// ε was measured to cost 12% more steps per walk than this on the default
/// scene.
pub fn step_shrink(domain: &crate::field::Domain, epsilon: f64) -> f64 {
    let scale = [domain.xmin, domain.xmax, domain.ymin, domain.ymax].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    (16.0 * f32::EPSILON as f64 * scale).min(0.5 * epsilon)
}

/// The ball radius cap R (domain units) for `lines`: `[wos] radius` or
/// [`DEFAULT_RADIUS_D_SEP`]·d_sep; over a periodic domain at most a quarter
/// period, the reach of the lines' copies across its borders
/// ([`periodic_lines`]).
pub fn radius_cap(lines: &Streamlines, settings: &WosSettings, d_sep: f64) -> f64 {
    let r = settings.radius.map_or(DEFAULT_RADIUS_D_SEP * d_sep, |r| r * lines.domain.width());
    let p = lines.domain.periods(lines.periodic);
    let shortest = [p.x, p.y].into_iter().filter(|v| *v > 0.0).fold(f64::INFINITY, f64::min);
    r.min(0.25 * shortest)
}

/// What a walk's distance queries see: `lines`, and over a periodic domain
/// their copies across its borders within the radius cap R, so that a
/// ball of radius up to R about any point of the domain meets every line
/// it would meet on the unrolled plane; walks then wrap (wos.comp).
pub fn periodic_lines(lines: &Streamlines, radius: f64) -> std::borrow::Cow<'_, Streamlines> {
    crate::streamlines::periodic::with_copies(lines, 1.01 * radius)
}

/// `WosParams::flags` for the periodic axes of `lines`.
pub fn wrap_flags(lines: &Streamlines) -> u32 {
    use crate::gpu::shared::{WOS_FLAG_WRAP_X, WOS_FLAG_WRAP_Y};
    let x = if lines.periodic[0] { WOS_FLAG_WRAP_X } else { 0 };
    x | if lines.periodic[1] { WOS_FLAG_WRAP_Y } else { 0 }
}

/// The boundary of `lines` as the WoS queries see it, its segment count
/// and the ball radius cap R (domain units); an input error where nothing
/// is closed.
pub(crate) fn boundary_scene(
    ctx: &Arc<Context>,
    lines: &Streamlines,
    settings: &WosSettings,
    d_sep: f64,
) -> Result<(SegmentScene, usize, f32), crate::Error> {
    let radius = radius_cap(lines, settings, d_sep);
    let lines = periodic_lines(lines, radius);
    let segments = crate::geometry::segments::boundary(&lines);
    let grays = crate::geometry::segments::line_grays(&lines);
    let radius = radius as f32;
    let closed = segments.iter().any(|s| s.fade_a > 0.0 || s.fade_b > 0.0);
    if segments.is_empty() || (settings.transmissive && !closed) {
        return Err(crate::Error::Input(
            "wos: no streamline is closed anywhere (no segments, or every fade is 0): nothing to diffuse".into(),
        ));
    }
    // Points between evenly-spaced lines are within d_sep/2 of one.
    let entry_radius = (0.5 * d_sep) as f32;
    let scene = SegmentScene::with_grays(ctx, &segments, &grays, radius, entry_radius.min(radius))?;
    Ok((scene, segments.len(), radius))
}

/// The figures of a WoS run (the stats' per-method object).
#[derive(Clone, Debug, Default, Serialize)]
pub struct WosFigures {
    pub walks: u64,
    pub mean_steps: f64,
    pub step_limit_fraction: f64,
    /// Steps taken over the steps the subgroups' lanes could have taken
    /// (1 = no lane ever idles waiting for others); absent where the pass
    /// does not count lane slots (the cached estimator).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lane_utilization: Option<f64>,
    /// ε in domain units.
    pub epsilon: f64,
    /// R in domain units.
    pub radius_cap: f64,
    pub max_steps: u32,
    pub transmissive: bool,
    pub sampler: &'static str,
    /// `[wos] cache`; with strata and reach where it is not "none".
    pub cache: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub strata: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reach: Option<f64>,
    /// The cached estimator: pixels a walk lent its value to (besides its own).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lends_per_walk: Option<f64>,
    pub segments: usize,
    pub lines: usize,
    /// The largest fade: walk heights are U[0, max_fade).
    pub max_fade: f32,
}

pub struct WosPass {
    kernel: PersistentKernel<WosParams, WosCounters>,
    scene: SegmentScene,
    params: WosParams,
    steps: u64,
    slots: u64,
    limited: u64,
    walks: u64,
    figures: WosFigures,
}

impl WosPass {
    /// Uploads the boundary of `lines` for a `size` image; `d_sep` is in
    /// domain units (the default R is twice it).
    pub fn new(
        ctx: &Arc<Context>,
        lines: &Streamlines,
        size: [u32; 2],
        settings: &WosSettings,
        d_sep: f64,
        seed: u32,
    ) -> Result<WosPass, crate::Error> {
        let (scene, segments, radius) = boundary_scene(ctx, lines, settings, d_sep)?;
        let d = lines.domain;
        let w = d.width();
        let kernel = PersistentKernel::new(ctx, "wos", size)?;
        let epsilon = settings.epsilon * w;
        let shrink = step_shrink(&d, epsilon);
        let params = WosParams {
            width: size[0],
            height: size[1],
            seed,
            max_steps: settings.max_steps,
            epsilon: epsilon as f32,
            h_max: scene.max_fade,
            flags: if settings.transmissive { 0 } else { WOS_FLAG_OPAQUE }
                | if settings.sampler == Sampler::Independent { WOS_FLAG_INDEPENDENT } else { 0 }
                | wrap_flags(lines),
            shrink: shrink as f32,
            domain: [d.xmin as f32, d.ymin as f32, d.xmax as f32, d.ymax as f32],
            ..Default::default()
        };
        let figures = WosFigures {
            epsilon,
            radius_cap: radius as f64,
            max_steps: settings.max_steps,
            transmissive: settings.transmissive,
            sampler: settings.sampler.name(),
            cache: WosCache::None.name(),
            segments,
            lines: lines.lines.len(),
            max_fade: scene.max_fade,
            ..Default::default()
        };
        Ok(WosPass { kernel, scene, params, steps: 0, slots: 0, limited: 0, walks: 0, figures })
    }

    /// The figures so far.
    pub fn figures(&self) -> WosFigures {
        let mut f = self.figures.clone();
        f.walks = self.walks;
        if self.walks > 0 {
            f.mean_steps = self.steps as f64 / self.walks as f64;
            f.step_limit_fraction = self.limited as f64 / self.walks as f64;
        }
        if self.slots > 0 {
            f.lane_utilization = Some(self.steps as f64 / self.slots as f64);
        }
        f
    }
}

impl Pass for WosPass {
    fn name(&self) -> &'static str {
        "wos"
    }

    fn record(&self, rec: &mut Recorder<'_>, acc: &Accumulator, batch: Batch) -> GpuResult<()> {
        let params = WosParams { row0: batch.row0, rows: batch.rows, s0: batch.s0, s1: batch.s1, ..self.params };
        self.kernel.record(rec, acc, batch, self.scene.binds(), &params)
    }

    fn after_batch(&mut self) -> GpuResult<()> {
        let c = self.kernel.counters()?;
        self.walks += c.walks as u64;
        self.steps += c.steps_lo as u64 | (c.steps_hi as u64) << 32;
        self.slots += c.slots_lo as u64 | (c.slots_hi as u64) << 32;
        self.limited += c.limited as u64;
        Ok(())
    }

    fn encoding(&self) -> Encoding {
        Encoding::Display
    }

    fn channels(&self) -> u32 {
        1
    }

    fn reset_counters(&mut self) {
        (self.walks, self.steps, self.slots, self.limited) = (0, 0, 0, 0);
    }

    fn stats(&self, _run: &RunReport) -> MethodStats {
        MethodStats::Wos(self.figures())
    }
}

impl WosPass {
    /// The boundary as the queries see it.
    pub fn scene(&self) -> &SegmentScene {
        &self.scene
    }
}
