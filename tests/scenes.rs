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
        let job = load_scene(&scene, &o).unwrap_or_else(|e| panic!("{e}"));
        let options = flowmc::job::RenderOptions {
            gpu: flowmc::gpu::ContextOptions { validation: true, ..Default::default() },
            quiet: true,
            ..Default::default()
        };
        let report = flowmc::job::render(&job, &options).unwrap_or_else(|e| panic!("{}: {e}", scene.display()));
        assert!(report.lines > 10, "{name}: {} lines", report.lines);
        let img = flowmc::output::read_image(&out.path().join(format!("{name}.png"))).unwrap();
        assert_eq!(img.width, 96);
    }
}
