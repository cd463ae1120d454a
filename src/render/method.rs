//! The render methods and the one factory that makes their GPU passes
//! ([`make_pass`], after pbrt-v4's `Integrator::Create`): a method is a file
//! (wos.rs, pathtrace.rs, lic.rs) plus one arm here, never a branch in the
//! job. `lines` draws on the CPU (no Vulkan needed), so it has no pass.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::field::VectorField;
use crate::gpu::Context;
use crate::render::grid::GridFigures;
use crate::render::lic::{LicFigures, LicInput, LicPass, LicSettings};
use crate::render::pathtrace::{PtFigures, PtPass, PtSettings};
use crate::render::runner::Pass;
use crate::render::wos::{WosFigures, WosPass, WosSettings};
use crate::streamlines::Streamlines;

/// The render methods.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Diffusion curves solved by Walk-on-Spheres.
    Wos,
    /// Path-traced streamline strips.
    Pt,
    /// Line integral convolution (baseline).
    Lic,
    /// Evenly-spaced anti-aliased lines (baseline).
    Lines,
    /// The diffusion curves of `wos` solved deterministically on a grid.
    Grid,
}

impl Method {
    /// d_sep (a fraction of the domain width) where neither the scene nor
    /// the command line gives one: diffusion images read best with fewer
    /// lines than strips, LIC-like densities and plain lines
    /// (docs/architecture.md, "Defaults").
    pub fn default_d_sep(self) -> f64 {
        match self {
            Method::Wos | Method::Grid => 0.025,
            Method::Pt => 0.01,
            _ => 0.02,
        }
    }

    /// Whether the method accumulates samples (and so can checkpoint).
    pub fn is_monte_carlo(self) -> bool {
        matches!(self, Method::Wos | Method::Pt)
    }

    /// Whether the method samples the vector field itself (beside the
    /// streamlines), so that its pass needs [`PassInputs::field`].
    pub fn needs_field(self) -> bool {
        self == Method::Lic
    }

    /// Whether the method renders on a GPU context: through a pass
    /// ([`make_pass`]), or (grid) through its own solver.
    pub fn on_gpu(self) -> bool {
        self != Method::Lines
    }

    pub fn name(self) -> &'static str {
        match self {
            Method::Wos => "wos",
            Method::Pt => "pt",
            Method::Lic => "lic",
            Method::Lines => "lines",
            Method::Grid => "grid",
        }
    }
}

/// The settings of every method (each method reads its own).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MethodSettings<'a> {
    pub wos: &'a WosSettings,
    pub pt: &'a PtSettings,
    pub lic: &'a LicSettings,
}

/// What a pass is made from.
pub struct PassInputs<'a> {
    pub lines: &'a Streamlines,
    /// The field (lic samples it; the others draw the lines only).
    pub field: Option<&'a dyn VectorField>,
    pub size: [u32; 2],
    /// The streamline separation in domain units.
    pub d_sep: f64,
    pub seed: u32,
    pub settings: MethodSettings<'a>,
}

/// A method's own figures for the stats file, typed; serialized under the
/// method's name (`"wos": {...}`).
#[derive(Clone, Debug, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum MethodStats {
    Wos(WosFigures),
    Pt(PtFigures),
    Lic(LicFigures),
    Grid(GridFigures),
}

/// Makes `method`'s GPU pass: its geometry uploaded, its acceleration
/// structure built, its pipeline made. Errors about the input (no lines to
/// diffuse, no field for lic) are [`crate::Error::Input`].
pub fn make_pass(ctx: &Arc<Context>, method: Method, input: &PassInputs<'_>) -> Result<Box<dyn Pass>, crate::Error> {
    let s = input.settings;
    Ok(match method {
        Method::Wos if s.wos.cache == crate::render::wos::WosCache::MeanValue => Box::new(
            crate::render::wos_cache::WosCachePass::new(ctx, input.lines, input.size, s.wos, input.d_sep, input.seed)?,
        ),
        Method::Wos => Box::new(WosPass::new(ctx, input.lines, input.size, s.wos, input.d_sep, input.seed)?),
        Method::Pt => Box::new(PtPass::new(ctx, input.lines, input.size, s.pt, input.d_sep, input.seed)?),
        Method::Lic => {
            let field = input
                .field
                .ok_or_else(|| crate::Error::Input("lic needs a [field] (a lines file has no vectors)".into()))?;
            Box::new(LicPass::new(ctx, &LicInput::new(field, input.size, input.seed).with_noise(s.lic), s.lic)?)
        }
        Method::Lines => {
            return Err(crate::Error::Internal("lines runs on the CPU: it has no GPU pass".into()));
        }
        Method::Grid => {
            return Err(crate::Error::Internal("grid solves through render::grid::solve, not a pass".into()));
        }
    })
}
