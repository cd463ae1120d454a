//! The keys that say when two jobs make the same thing: the streamlines a
//! batch may reuse, the GPU pass it may reuse, the accumulation a
//! checkpoint holds, the output file a batch may skip.
//!
//! A job is split by what each part decides ([`JobParts`]): the geometry
//! (what the streamlines are made from), the sampling (what the
//! accumulation is made from besides them), the stop rules, and the
//! post-processing and encoding. Each key hashes the serialized parts it
//! depends on, and the bytes of the data files the job reads, which are read
//! once per job ([`JobKeys::of`]). [`JobParts::of`] takes the job apart with
//! no `..`: a new `RenderJob` field does not compile until it is put in a
//! part, so no key can silently forget it.
//!
//! The hash is 64-bit FNV-1a: it tells a changed scene from the same one;
//! nothing cryptographic is asked of it, so no hashing crate is pulled in.

use std::path::Path;

use serde::Serialize;

use crate::Error;
use crate::field::{FieldSpec, Subtract};
use crate::render::Method;
use crate::render::color::{ColorBy, Colorbar};
use crate::render::grid::GridSettings;
use crate::render::lic::LicSettings;
use crate::render::lines::LineEnds;
use crate::render::pathtrace::PtSettings;
use crate::render::post::Contrast;
use crate::render::wos::WosSettings;
use crate::scene::RenderJob;
use crate::streamlines::StreamlineParams;

/// 64-bit FNV-1a.
#[derive(Clone, Copy, Debug)]
pub struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    pub(crate) fn update(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    }
    pub fn finish(self) -> u64 {
        self.0
    }
    pub fn of(bytes: &[u8]) -> u64 {
        let mut h = Fnv::default();
        h.update(bytes);
        h.finish()
    }
}

/// What the streamlines are made from.
#[derive(Serialize)]
pub struct Geometry<'a> {
    pub field: &'a Option<FieldSpec>,
    pub subtract: &'a Option<Subtract>,
    #[serde(skip_serializing_if = "crate::field::not_periodic")]
    pub periodic: [bool; 2],
    /// The lines file (its bytes are hashed too).
    pub lines: Option<String>,
    pub streamlines: &'a StreamlineParams,
    /// Line grays and heights.
    pub seed: u32,
}

/// The settings of the job's own method (another method's are not read).
#[derive(Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Settings<'a> {
    Wos(&'a WosSettings),
    Pt(&'a PtSettings),
    Lic(&'a LicSettings),
    Lines { line_width_px: f64, line_ends: LineEnds, line_width_by: ColorBy, arrows: bool, arrow_spacing: f64 },
    Grid(&'a GridSettings),
}

/// What the accumulation is made from, besides the streamlines (the image
/// size is added where it is known: a 0 side follows the domain).
#[derive(Serialize)]
pub struct Sampling<'a> {
    pub method: Method,
    pub seed: u32,
    pub settings: Settings<'a>,
}

/// When the render stops.
#[derive(Serialize)]
pub struct Stopping {
    pub spp: Option<u32>,
    pub time_s: Option<f64>,
    pub target_error: Option<f64>,
}

/// What happens to the image after the render.
#[derive(Serialize)]
pub struct Post {
    pub contrast: Contrast,
    pub color: ColorBy,
    pub colormap: Option<String>,
    pub color_range: Option<[f64; 2]>,
    pub colorbar: Colorbar,
    pub png_bits: u8,
    pub linear: bool,
}

/// A job split by what each part decides.
#[derive(Serialize)]
pub struct JobParts<'a> {
    pub geometry: Geometry<'a>,
    pub sampling: Sampling<'a>,
    /// The requested size (a 0 side: from the domain).
    pub size: [u32; 2],
    pub stopping: Stopping,
    pub post: Post,
}

impl<'a> JobParts<'a> {
    pub fn of(job: &'a RenderJob) -> JobParts<'a> {
        // No `..`: every field is placed (or named as deciding nothing).
        let RenderJob {
            source: _, // where the scene was read from: its content decides
            field,
            subtract,
            periodic,
            lines,
            streamlines,
            method,
            size,
            spp,
            seed,
            output: _, // where the image goes: the output's own stats hold its key
            line_width_px,
            line_ends,
            line_width_by,
            arrows,
            arrow_spacing,
            png_bits,
            linear,
            time_s,
            target_error,
            wos,
            lic,
            pt,
            grid,
            contrast,
            color,
            colormap,
            color_range,
            colorbar,
        } = job;
        let settings = match method {
            Method::Wos => Settings::Wos(wos),
            Method::Pt => Settings::Pt(pt),
            Method::Lic => Settings::Lic(lic),
            Method::Lines => Settings::Lines {
                line_width_px: *line_width_px,
                line_ends: *line_ends,
                line_width_by: *line_width_by,
                // Spacing decides nothing without arrows.
                arrows: *arrows,
                arrow_spacing: if *arrows { *arrow_spacing } else { 0.0 },
            },
            Method::Grid => Settings::Grid(grid),
        };
        JobParts {
            geometry: Geometry {
                field,
                subtract,
                periodic: *periodic,
                lines: lines.as_ref().map(|p| p.to_string_lossy().into_owned()),
                streamlines,
                seed: *seed,
            },
            sampling: Sampling { method: *method, seed: *seed, settings },
            size: *size,
            stopping: Stopping { spp: *spp, time_s: *time_s, target_error: *target_error },
            post: Post {
                contrast: *contrast,
                color: *color,
                colormap: colormap.map(|m| m.name()),
                color_range: *color_range,
                colorbar: *colorbar,
                png_bits: *png_bits,
                linear: *linear,
            },
        }
    }
}

/// The hash of `part`'s JSON.
fn hash_of(h: &mut Fnv, part: &impl Serialize) -> Result<(), Error> {
    let text = serde_json::to_vec(part).map_err(|e| Error::Internal(format!("job key: {e}")))?;
    h.update(&(text.len() as u64).to_le_bytes());
    h.update(&text);
    Ok(())
}

/// A job's keys, with its data files read once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct JobKeys {
    lines: u64,
    sampling: u64,
    size: [u32; 2],
    rest: u64,
}

impl JobKeys {
    /// Reads the job's data files (a grid field, a lines file) and hashes
    /// every part.
    pub fn of(job: &RenderJob) -> Result<JobKeys, Error> {
        let parts = JobParts::of(job);
        let mut h = Fnv::default();
        hash_of(&mut h, &parts.geometry)?;
        let files = [job.field.as_ref().and_then(FieldSpec::file), job.lines.as_deref()];
        for f in files.into_iter().flatten() {
            hash_file(&mut h, f)?;
        }
        let lines = h.finish();
        let mut h = Fnv::default();
        hash_of(&mut h, &parts.sampling)?;
        let sampling = h.finish();
        let mut h = Fnv::default();
        hash_of(&mut h, &parts.stopping)?;
        hash_of(&mut h, &parts.post)?;
        Ok(JobKeys { lines, sampling, size: parts.size, rest: h.finish() })
    }

    /// What the streamlines are made from (a batch reuses a set).
    pub fn lines(&self) -> u64 {
        self.lines
    }

    /// What the accumulation of a `size` image is made from (a checkpoint
    /// holds one; a batch reuses a pass): the streamlines, the method and
    /// its settings, the seed, the size; not the sample count, the stop
    /// rules or the post-processing.
    pub fn render(&self, size: [u32; 2]) -> u64 {
        let mut h = Fnv::default();
        for v in [self.lines, self.sampling] {
            h.update(&v.to_le_bytes());
        }
        h.update(&size[0].to_le_bytes());
        h.update(&size[1].to_le_bytes());
        h.finish()
    }

    /// Everything that decides the output file (a batch skips a job whose
    /// output was made with the same key).
    pub fn output(&self) -> u64 {
        let mut h = Fnv::default();
        h.update(&self.render(self.size).to_le_bytes());
        h.update(&self.rest.to_le_bytes());
        h.finish()
    }
}

/// A data file's length and bytes.
fn hash_file(h: &mut Fnv, f: &Path) -> Result<(), Error> {
    let bytes = std::fs::read(f).map_err(|e| Error::Input(format!("{}: cannot read: {e}", f.display())))?;
    h.update(&(bytes.len() as u64).to_le_bytes());
    h.update(&bytes);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::lic::Kernel;
    use crate::render::pathtrace::{LightSampling, LineMaterial, Sampler};

    fn base(dir: &Path) -> RenderJob {
        let data = dir.join("f.npy");
        std::fs::write(&data, b"grid bytes").unwrap();
        std::fs::write(dir.join("l.json"), b"lines bytes").unwrap();
        RenderJob { field: Some(FieldSpec::of_file(data)), ..RenderJob::default() }
    }

    /// A named change of a job.
    type Change = Box<dyn Fn(&mut RenderJob)>;

    /// Which keys a change moved: (lines, render, output).
    fn moved(job: &RenderJob, change: impl FnOnce(&mut RenderJob)) -> (bool, bool, bool) {
        let a = JobKeys::of(job).unwrap();
        let mut other = job.clone();
        change(&mut other);
        let b = JobKeys::of(&other).unwrap();
        (a.lines() != b.lines(), a.render([64, 64]) != b.render([64, 64]), a.output() != b.output())
    }

    #[test]
    fn every_field_of_each_part_moves_its_keys() {
        let dir = tempfile::tempdir().unwrap();
        let job = base(dir.path());
        let l = dir.path().join("l.json");
        // Geometry: every key moves.
        let geometry: Vec<(&str, Change)> = vec![
            (
                "field",
                Box::new(|j| {
                    j.field = Some(FieldSpec::Expr {
                        u: "x".into(),
                        v: "y".into(),
                        domain: crate::field::Domain::new(0.0, 0.0, 1.0, 1.0),
                    })
                }),
            ),
            (
                "field.time",
                Box::new(|j| {
                    if let Some(FieldSpec::File { time, .. }) = &mut j.field {
                        *time = 1
                    }
                }),
            ),
            ("subtract", Box::new(|j| j.subtract = Some(Subtract::Mean))),
            ("lines", Box::new(move |j| j.lines = Some(l.clone()))),
            ("d_sep", Box::new(|j| j.streamlines.d_sep *= 1.5)),
            ("d_test", Box::new(|j| j.streamlines.d_test *= 0.5)),
            ("fade", Box::new(|j| j.streamlines.fade *= 2.0)),
            ("separatrices", Box::new(|j| j.streamlines.separatrices ^= true)),
            ("gap_fill", Box::new(|j| j.streamlines.gap_fill = 0.0)),
            ("step", Box::new(|j| j.streamlines.step *= 0.5)),
            ("seeds", Box::new(|j| j.streamlines.seeds.push([0.1, 0.2]))),
            ("streamlines.seed", Box::new(|j| j.streamlines.seed += 1)),
            ("seed", Box::new(|j| j.seed += 1)),
        ];
        for (name, change) in &geometry {
            assert_eq!(moved(&job, change), (true, true, true), "{name}");
        }
        // The data file's bytes.
        let data = dir.path().join("f.npy");
        let before = JobKeys::of(&job).unwrap();
        std::fs::write(&data, b"other bytes").unwrap();
        let after = JobKeys::of(&job).unwrap();
        assert_ne!(before.lines(), after.lines(), "the data file's bytes");
        std::fs::write(&data, b"grid bytes").unwrap();
        // Sampling: the render and output keys move, the streamlines stay.
        let wos = RenderJob { method: Method::Wos, ..job.clone() };
        let pt = RenderJob { method: Method::Pt, ..job.clone() };
        let lic = RenderJob { method: Method::Lic, ..job.clone() };
        let grid = RenderJob { method: Method::Grid, ..job.clone() };
        let sampling: Vec<(&str, &RenderJob, Change)> = vec![
            ("method", &job, Box::new(|j| j.method = Method::Wos)),
            ("line_width", &job, Box::new(|j| j.line_width_px = 2.0)),
            ("line_ends", &job, Box::new(|j| j.line_ends = LineEnds::Taper)),
            ("arrows", &job, Box::new(|j| j.arrows = true)),
            ("line_width_by", &job, Box::new(|j| j.line_width_by = ColorBy::Speed)),
            ("wos.epsilon", &wos, Box::new(|j| j.wos.epsilon *= 2.0)),
            ("wos.radius", &wos, Box::new(|j| j.wos.radius = Some(0.1))),
            ("wos.max_steps", &wos, Box::new(|j| j.wos.max_steps += 1)),
            ("wos.transmissive", &wos, Box::new(|j| j.wos.transmissive ^= true)),
            ("wos.sampler", &wos, Box::new(|j| j.wos.sampler = Sampler::Independent)),
            ("wos.cache", &wos, Box::new(|j| j.wos.cache = crate::render::wos::WosCache::MeanValue)),
            ("wos.strata", &wos, Box::new(|j| j.wos.strata += 1)),
            ("wos.reach", &wos, Box::new(|j| j.wos.reach *= 0.5)),
            ("pt.half_width", &pt, Box::new(|j| j.pt.half_width *= 0.5)),
            ("pt.height", &pt, Box::new(|j| j.pt.height[1] *= 0.5)),
            ("pt.material", &pt, Box::new(|j| j.pt.material = LineMaterial::Diffuse)),
            ("pt.alpha", &pt, Box::new(|j| j.pt.alpha *= 0.5)),
            ("pt.diffuse", &pt, Box::new(|j| j.pt.diffuse *= 0.5)),
            ("pt.specular", &pt, Box::new(|j| j.pt.specular *= 0.5)),
            ("pt.int_ior", &pt, Box::new(|j| j.pt.int_ior += 0.1)),
            ("pt.ext_ior", &pt, Box::new(|j| j.pt.ext_ior += 0.1)),
            ("pt.ground", &pt, Box::new(|j| j.pt.ground *= 0.5)),
            ("pt.radiance", &pt, Box::new(|j| j.pt.radiance *= 0.5)),
            ("pt.max_depth", &pt, Box::new(|j| j.pt.max_depth += 1)),
            ("pt.rr_depth", &pt, Box::new(|j| j.pt.rr_depth += 1)),
            ("pt.light_sampling", &pt, Box::new(|j| j.pt.light_sampling = LightSampling::Area)),
            ("pt.sampler", &pt, Box::new(|j| j.pt.sampler = Sampler::Independent)),
            ("lic.length", &lic, Box::new(|j| j.lic.length += 1)),
            ("lic.kernel", &lic, Box::new(|j| j.lic.kernel = Kernel::Hann)),
            ("lic.speed", &lic, Box::new(|j| j.lic.speed ^= true)),
            ("lic.noise", &lic, Box::new(|j| j.lic.noise = crate::render::lic::Noise::Sparse)),
            ("lic.density", &lic, Box::new(|j| j.lic.density *= 0.5)),
            ("grid.levels", &grid, Box::new(|j| j.grid.levels += 1)),
            ("grid.supersample", &grid, Box::new(|j| j.grid.supersample += 1)),
            ("grid.tolerance", &grid, Box::new(|j| j.grid.tolerance *= 0.5)),
            ("grid.transmissive", &grid, Box::new(|j| j.grid.transmissive ^= true)),
        ];
        for (name, job, change) in &sampling {
            assert_eq!(moved(job, change), (false, true, true), "{name}");
        }
        // Another method's settings decide nothing.
        assert_eq!(moved(&wos, |j| j.pt.alpha *= 0.5), (false, false, false));
        // Size, stop rules, post-processing: the output key only.
        let rest: Vec<(&str, Change)> = vec![
            ("size", Box::new(|j| j.size = [256, 0])),
            ("spp", Box::new(|j| j.spp = Some(65))),
            ("time", Box::new(|j| j.time_s = Some(3.0))),
            ("target_error", Box::new(|j| j.target_error = Some(0.01))),
            ("contrast", Box::new(|j| j.contrast = Contrast::Histeq)),
            ("color", Box::new(|j| j.color = ColorBy::Speed)),
            ("colormap", Box::new(|j| j.colormap = "magma".parse().ok())),
            ("color_range", Box::new(|j| j.color_range = Some([0.0, 2.0]))),
            ("colorbar", Box::new(|j| j.colorbar = Colorbar::Append)),
            ("png_bits", Box::new(|j| j.png_bits = 16)),
            ("linear", Box::new(|j| j.linear ^= true)),
        ];
        for (name, change) in &rest {
            assert_eq!(moved(&job, change), (false, false, true), "{name}");
        }
        // Where the scene and the image live decides nothing.
        assert_eq!(
            moved(&job, |j| {
                j.source = "elsewhere.toml".into();
                j.output = "other.png".into();
            }),
            (false, false, false)
        );
        // The render key follows the size it is given.
        let k = JobKeys::of(&job).unwrap();
        assert_ne!(k.render([64, 64]), k.render([64, 32]));
    }
}
