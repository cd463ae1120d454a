//! What a render did: the `--stats` file, the `--json` report and the
//! summary a batch keeps of each job.

use crate::gpu::Backend;
use crate::render::Method;
use crate::render::MethodStats;
use crate::render::runner::StoppedBy;
use crate::streamlines;

/// Seconds spent on the steps of `job::streamlines_for`.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct StreamlineTimes {
    /// Building the field (loading and checking a grid file).
    pub field_s: f64,
    /// Critical points and separatrices.
    pub topology_s: f64,
    /// Placement and fading (or reading a lines file).
    pub placement_s: f64,
}

/// What a render did: the `--stats` file and the `--json` report.
#[derive(Debug, serde::Serialize)]
pub struct RenderReport {
    /// flowmc's version (a checkpoint or a comparison names what made it).
    pub version: &'static str,
    pub output: String,
    pub method: Method,
    /// The geometry-query backend (GPU methods).
    pub backend: Option<Backend>,
    pub device: Option<String>,
    /// The Vulkan driver: name and version string (GPU methods).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub driver: Option<String>,
    pub size: [u32; 2],
    pub lines: usize,
    /// Samples per pixel done (Monte Carlo methods).
    pub spp: Option<u32>,
    /// Where `--time` stopped a pass part-way: the samples of its first
    /// rows (the rest have `spp`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spp_max: Option<u32>,
    pub seed: u32,
    pub stopped_by: Option<StoppedBy>,
    /// Field, topology and placement together (0 where a batch reused them).
    pub streamlines_s: f64,
    /// Its stages: building the field (loading a grid), critical points and
    /// separatrices, placement and fading.
    pub stages: StreamlineTimes,
    /// Uploading geometry and building its acceleration structure.
    pub build_s: f64,
    pub render_s: f64,
    pub total_s: f64,
    pub batches: Option<u32>,
    pub samples_per_s: Option<f64>,
    pub mean_std_error: Option<f64>,
    /// The method's own figures, under its name (`"wos": {...}`).
    #[serde(flatten)]
    pub method_stats: Option<MethodStats>,
    /// GPU time of the pass's batches (timestamps).
    pub gpu_s: Option<f64>,
    /// Device memory in use during the render (allocated, and the memory
    /// blocks reserved for it), read when the passes ended.
    pub gpu_memory_bytes: Option<[u64; 2]>,
    /// The samples per pixel a resumed render started from.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resumed_from_spp: Option<u32>,
    /// The placement report of the streamlines (with `--stats`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub placement: Option<streamlines::report::PlacementReport>,
    /// The batch's hash of the job (`keys::JobKeys::output`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub job_hash: Option<String>,
    /// A batch took the streamlines / the GPU scene from an earlier job.
    pub reused_streamlines: bool,
    pub reused_geometry: bool,
    /// The checkpoint sidecar this render wrote.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint: Option<String>,
    /// The contrast enhancement and the RMS contrast before and after.
    pub contrast: Option<crate::render::post::ContrastReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub color: Option<crate::render::color::ColorBy>,
    /// Its colormap.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub colormap: Option<String>,
    /// The attribute values at the colormap's ends.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub color_range: Option<[f64; 2]>,
    /// The colour bar (`--colorbar`): its range, and where it was drawn.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub colorbar: Option<crate::figure::ColorBar>,
    /// Vector output (`-o .svg|.pdf`): what it holds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vector: Option<VectorReport>,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct VectorReport {
    /// One closed path per line.
    pub paths: usize,
    pub arrows: usize,
    pub bytes: u64,
}

impl RenderReport {
    /// An empty report of `job`'s render under `options`.
    pub fn for_job(job: &crate::scene::RenderJob, options: &super::RenderOptions) -> RenderReport {
        RenderReport {
            output: job.output.display().to_string(),
            method: job.method,
            seed: job.seed,
            job_hash: options.job_hash.clone(),
            ..RenderReport::default()
        }
    }
}

impl Default for RenderReport {
    fn default() -> Self {
        RenderReport {
            version: env!("CARGO_PKG_VERSION"),
            output: String::new(),
            method: Method::Lines,
            backend: None,
            device: None,
            driver: None,
            size: [0, 0],
            lines: 0,
            spp: None,
            spp_max: None,
            seed: 0,
            stopped_by: None,
            streamlines_s: 0.0,
            stages: StreamlineTimes::default(),
            build_s: 0.0,
            render_s: 0.0,
            total_s: 0.0,
            batches: None,
            samples_per_s: None,
            mean_std_error: None,
            method_stats: None,
            gpu_s: None,
            gpu_memory_bytes: None,
            resumed_from_spp: None,
            placement: None,
            job_hash: None,
            reused_streamlines: false,
            reused_geometry: false,
            checkpoint: None,
            contrast: None,
            color: None,
            colormap: None,
            color_range: None,
            colorbar: None,
            vector: None,
        }
    }
}
