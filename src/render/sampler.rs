//! Where a Monte Carlo method's random numbers come from (`[pt] sampler`,
//! `[wos] sampler`): Owen-scrambled Sobol' points padded by dimension pairs
//! (glsl/sobol.glsl) or independent numbers from the counter hash
//! (glsl/common.glsl's rand4). Either way a sample is a function of (seed,
//! pixel, sample index, dimension) alone, so batches, resumption and
//! schedules give the same bits.

use serde::{Deserialize, Serialize};

/// `sampler` of `[pt]` and `[wos]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sampler {
    /// Owen-scrambled Sobol' points.
    #[default]
    Sobol,
    /// Independent numbers, as Mitsuba's `independent` sampler.
    Independent,
}

impl Sampler {
    /// The name the stats report.
    pub fn name(self) -> &'static str {
        match self {
            Sampler::Sobol => "sobol",
            Sampler::Independent => "independent",
        }
    }
}
