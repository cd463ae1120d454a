//! Golden images: the `lines` baseline of the default scene at 128², against
//! a committed reference, with a tolerance for floating-point differences
//! between machines. `FLOWMC_BLESS=1 cargo test --test golden` rewrites the
//! reference after an intended change; a failure writes `*-actual.png` and
//! `*-diff.png` under target/test-output/.

use std::path::PathBuf;

use flowmc::output::{Encoding, WriteOptions, read_image, write_image};
use flowmc::raster::Raster;
use flowmc::scene::{Overrides, load_scene};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn lines_default_scene_matches_golden() {
    let o = Overrides { size: Some([128, 128]), ..Default::default() };
    let job = load_scene(&root().join("scenes/default.toml"), &o).unwrap();
    let lines = flowmc::job::streamlines_for(&job).unwrap();
    let img = flowmc::render::lines::render_lines(&lines, 128, 128, &job.line_style(&lines.domain));
    let golden = root().join("tests/golden/lines_default_128.png");
    if std::env::var_os("FLOWMC_BLESS").is_some() {
        write_image(&golden, &img, Encoding::Display, WriteOptions::default()).unwrap();
    }
    let want = read_image(&golden).expect("golden image (FLOWMC_BLESS=1 writes it)");
    assert_eq!((want.width, want.height), (128, 128));
    let got: Vec<f32> = img.data.iter().map(|v| (v.clamp(0.0, 1.0) * 255.0).round() / 255.0).collect();
    let diffs: Vec<f32> = got.iter().zip(&want.data).map(|(a, b)| (a - b).abs()).collect();
    let mean = diffs.iter().sum::<f32>() / diffs.len() as f32;
    let big = diffs.iter().filter(|d| **d > 0.1).count();
    if mean > 2e-3 || big > 16 {
        let dir = root().join("target/test-output");
        std::fs::create_dir_all(&dir).unwrap();
        let actual = Raster { width: 128, height: 128, channels: 1, data: got };
        let diff = Raster { width: 128, height: 128, channels: 1, data: diffs.iter().map(|d| 1.0 - d).collect() };
        write_image(&dir.join("lines_default_128-actual.png"), &actual, Encoding::Display, WriteOptions::default())
            .unwrap();
        write_image(&dir.join("lines_default_128-diff.png"), &diff, Encoding::Display, WriteOptions::default())
            .unwrap();
        panic!(
            "lines image differs from the golden one: mean |diff| {mean}, {big} pixels off by > 0.1 (see target/test-output/)"
        );
    }
}
