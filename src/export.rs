//! `flowmc export-mitsuba`: the path tracer's scene (render::pathtrace) as a
//! Mitsuba 3 scene, `scene.xml` + `strips.ply`, so that `mitsuba scene.xml`
//! renders what `flowmc render --method pt` renders, in expectation: the
//! same strips (binary PLY, the rescaled frame, z up, flat shaded), camera
//! (orthographic, straight down, the film exactly on the domain, box
//! filter), light (a rectangle at z = 1, 1.3× the domain, facing down; an
//! emitter's default BSDF in Mitsuba is black), ground (a Lambertian
//! rectangle at z = 0, 100× the domain: Mitsuba has no unbounded plane),
//! materials and integrator (`path`, the same max_depth and rr_depth).
//! Mitsuba samples its light by area; flowmc by solid angle unless
//! `[pt] light_sampling = "area"`: the same expectation, another noise.
//!
//! Mitsuba's conventions this relies on (3.9.1, read in its source and
//! checked by rendering): roughplastic's distribution defaults to beckmann,
//! so ggx is named; the orthographic sensor spans x ∈ [-1, 1] and
//! y ∈ [-1/aspect, 1/aspect] before to_world; hdrfilm writes float16
//! unless told float32; a PLY without normals gets smooth normals unless
//! face_normals is set.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::Error;
use crate::geometry::strips::Frame;
use crate::render::pathtrace::{LIGHT_SCALE, LIGHT_Z, LineMaterial, PtSettings, strip_mesh};
use crate::scene::{RenderJob, resolve_size};

/// The ground rectangle's half-size over the domain's.
const GROUND_SCALE: f64 = 100.0;

#[derive(Clone, Debug, Serialize)]
pub struct ExportReport {
    pub scene: PathBuf,
    pub ply: PathBuf,
    pub size: [u32; 2],
    pub spp: u32,
    pub lines: usize,
    pub triangles: usize,
    pub vertices: usize,
}

/// Writes `dir/scene.xml` and `dir/strips.ply` for `job` (its pt settings).
pub fn export_mitsuba(job: &RenderJob, dir: &Path) -> Result<ExportReport, Error> {
    let lines = crate::job::streamlines_for(job)?;
    let size = resolve_size(job.size, &lines.domain);
    let d_sep = job.streamlines.d_sep_len(&lines.domain);
    let mesh = strip_mesh(&lines, &job.pt, d_sep);
    if mesh.triangles.is_empty() {
        return Err(Error::Input(format!(
            "{}: export-mitsuba: the scene has no strips (no streamlines with two points)",
            job.source.display()
        )));
    }
    if dir.exists() && !dir.is_dir() {
        return Err(Error::Input(format!("{}: not a directory", dir.display())));
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| Error::Input(format!("{}: cannot create the directory: {e}", dir.display())))?;
    let frame = Frame::of(&lines.domain);
    let top = mesh.positions.iter().fold(0.0f32, |m, p| m.max(p[2])) as f64;
    let xml = scene_xml(&job.pt, frame, size, job.spp.unwrap_or(crate::scene::DEFAULT_SPP), job.seed, top);
    let scene = dir.join("scene.xml");
    let ply = dir.join("strips.ply");
    crate::output::write_atomic(&ply, |f| mesh.write_ply(f).map_err(|e| ("PLY", e.to_string())))?;
    crate::output::write_atomic(&scene, |f| {
        use std::io::Write;
        f.write_all(xml.as_bytes()).map_err(|e| ("XML", e.to_string()))
    })?;
    Ok(ExportReport {
        scene,
        ply,
        size,
        spp: job.spp.unwrap_or(crate::scene::DEFAULT_SPP),
        lines: lines.lines.len(),
        triangles: mesh.triangles.len(),
        vertices: mesh.positions.len(),
    })
}

fn gray(v: f64) -> String {
    format!("{v}, {v}, {v}")
}

/// The scene.xml text; `top` is the highest strip point.
pub(crate) fn scene_xml(pt: &PtSettings, frame: Frame, size: [u32; 2], spp: u32, seed: u32, top: f64) -> String {
    let (hx, hy) = (frame.half_extent.x, frame.half_extent.y);
    let aspect = size[0] as f64 / size[1] as f64;
    // Between the strips and the light, so that the light never blocks the
    // view (the sensor's rays start on its near plane).
    let camera_z = top + 0.5 * (LIGHT_Z - top);
    let near = (0.25 * (LIGHT_Z - top)).clamp(1e-5, 0.01);
    let bsdf = match pt.material {
        LineMaterial::Plastic => format!(
            r#"    <bsdf type="roughplastic" id="lines">
        <string name="distribution" value="ggx"/>
        <float name="alpha" value="{}"/>
        <float name="int_ior" value="{}"/>
        <float name="ext_ior" value="{}"/>
        <rgb name="diffuse_reflectance" value="{}"/>
        <rgb name="specular_reflectance" value="{}"/>
        <boolean name="nonlinear" value="false"/>
    </bsdf>"#,
            pt.alpha,
            pt.int_ior,
            pt.ext_ior,
            gray(pt.diffuse),
            gray(pt.specular)
        ),
        LineMaterial::Conductor => format!(
            r#"    <bsdf type="roughconductor" id="lines">
        <string name="distribution" value="ggx"/>
        <string name="material" value="none"/>
        <float name="alpha" value="{}"/>
        <rgb name="specular_reflectance" value="{}"/>
    </bsdf>"#,
            pt.alpha,
            gray(pt.specular)
        ),
        LineMaterial::Diffuse => format!(
            r#"    <bsdf type="diffuse" id="lines">
        <rgb name="reflectance" value="{}"/>
    </bsdf>"#,
            gray(pt.diffuse)
        ),
    };
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<?xml version="1.0" encoding="utf-8"?>
<!-- flowmc's strip scene (paper section 3.3, eq. 9-11) for Mitsuba 3:
     mitsuba -m scalar_rgb -o out.exr scene.xml   (-D spp=N -D seed=S -D max_depth=D)
     Units: the streamlines rescaled into [-1,1]^2 (the longer side), z up. -->
<scene version="3.0.0">
    <default name="spp" value="{spp}"/>
    <default name="seed" value="{seed}"/>
    <default name="max_depth" value="{max_depth}"/>
    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
        <integer name="rr_depth" value="{rr_depth}"/>
    </integrator>
    <sensor type="orthographic">
        <float name="near_clip" value="{near}"/>
        <transform name="to_world">
            <scale x="{hx}" y="{sy}"/>
            <lookat origin="0, 0, {camera_z}" target="0, 0, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
            <integer name="seed" value="$seed"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="{w}"/>
            <integer name="height" value="{h}"/>
            <string name="pixel_format" value="rgb"/>
            <string name="component_format" value="float32"/>
            <rfilter type="box"/>
        </film>
    </sensor>
{bsdf}
    <shape type="ply">
        <string name="filename" value="strips.ply"/>
        <boolean name="face_normals" value="true"/>
        <ref id="lines"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world">
            <scale x="{gx}" y="{gy}"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="{ground}"/>
        </bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world">
            <scale x="{lx}" y="{ly}"/>
            <rotate x="1" angle="180"/>
            <translate z="{lz}"/>
        </transform>
        <emitter type="area">
            <rgb name="radiance" value="{radiance}"/>
        </emitter>
    </shape>
</scene>
"#,
        max_depth = pt.max_depth,
        rr_depth = pt.rr_depth,
        sy = hy * aspect,
        w = size[0],
        h = size[1],
        gx = GROUND_SCALE * hx,
        gy = GROUND_SCALE * hy,
        ground = gray(pt.ground),
        lx = LIGHT_SCALE * hx,
        ly = LIGHT_SCALE * hy,
        lz = LIGHT_Z,
        radiance = gray(pt.radiance),
    );
    s
}

#[cfg(test)]
mod tests {
    use glam::DVec2;

    use super::*;

    #[test]
    fn xml_names_ggx_the_film_and_the_domain() {
        let frame = Frame { centre: DVec2::ZERO, scale: 1.0, half_extent: DVec2::new(1.0, 0.5) };
        let x = scene_xml(&PtSettings::default(), frame, [256, 128], 64, 3, 0.1);
        for needle in [
            r#"<string name="distribution" value="ggx"/>"#,
            r#"<string name="component_format" value="float32"/>"#,
            r#"<rfilter type="box"/>"#,
            r#"<boolean name="face_normals" value="true"/>"#,
            r#"<integer name="width" value="256"/>"#,
            // y spans [-1/aspect, 1/aspect] = [-0.5, 0.5] before the scale: 0.5 · 2.
            r#"<scale x="1" y="1"/>"#,
            r#"<default name="max_depth" value="8"/>"#,
            r#"<scale x="1.3" y="0.65"/>"#,
        ] {
            assert!(x.contains(needle), "missing {needle}");
        }
    }
}
