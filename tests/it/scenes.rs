//! Every example scene in scenes/ loads, places its streamlines and renders
//! (at a small size, so the whole set takes seconds).

use std::path::PathBuf;

use flowmc::scene::{Overrides, load_scene};

#[test]
fn every_example_scene_renders() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut scenes: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    scenes.sort();
    assert!(scenes.len() >= 6, "{scenes:?}");
    let out = tempfile::tempdir().unwrap();
    for scene in scenes {
        let name = scene.file_stem().unwrap().to_str().unwrap().to_owned();
        let o = Overrides {
            size: Some([96, 0]),
            spp: Some(4),
            output: Some(out.path().join(format!("{name}.png"))),
            ..Default::default()
        };
        let mut job = load_scene(&scene, &o).unwrap_or_else(|e| panic!("{e}"));
        // Lines at least 2 pixels apart at 96 px (the channel of
        // cylinder_fem.toml, 5.4 : 1, is drawn at d_sep 0.004 of its width).
        job.streamlines.d_sep = job.streamlines.d_sep.max(2.0 / 96.0);
        let options = flowmc::job::RenderOptions {
            gpu: flowmc::gpu::ContextOptions { validation: true, ..Default::default() },
            quiet: true,
            ..Default::default()
        };
        let report = flowmc::job::render(&job, &options).unwrap_or_else(|e| panic!("{}: {e}", scene.display()));
        assert!(report.lines > 10, "{name}: {} lines", report.lines);
        let img = flowmc::output::read_image(&out.path().join(format!("{name}.png"))).unwrap();
        assert_eq!(img.width, 96);
        // A picture, not a blank: a black, white or flat image fails.
        let c = img.channels as usize;
        let gray: Vec<f64> = img
            .data
            .chunks_exact(c)
            .map(|p| p[..c.min(3)].iter().map(|&v| v as f64).sum::<f64>() / c.min(3) as f64)
            .collect();
        let mean = gray.iter().sum::<f64>() / gray.len() as f64;
        let std = (gray.iter().map(|g| (g - mean) * (g - mean)).sum::<f64>() / gray.len() as f64).sqrt();
        assert!(std > 0.03 && (0.02..0.98).contains(&mean), "{name}: mean {mean:.3}, std {std:.3}: a blank image");
    }
}
