//! Vector output as a user makes it (`flowmc render --method lines -o
//! fig.svg|fig.pdf`, `flowmc streamlines -o lines.svg`), checked by real
//! renderers: the SVG through resvg, the PDF through poppler's pdftoppm
//! (ci/setup --test installs it; without it the PDF rasterization says so
//! and passes, unless FLOWMC_REQUIRE_PDFTOPPM is set, as .ci/run does). Both
//! must put the ink where the tapered raster does, and the SVG's paths must
//! be the lines of the lines file.

use std::path::Path;
use std::process::{Command, Output};

use glam::DVec2;

fn flowmc(args: &[&str]) -> Output {
    let bin = std::env::var_os("FLOWMC_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_flowmc").into());
    Command::new(bin).args(args).env("FLOWMC_VALIDATION", "1").env_remove("RUST_LOG").output().expect("run flowmc")
}

fn ok(o: &Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Gray (0 ink .. 1 white) of an RGBA8 buffer on white.
fn gray_of_rgba(data: &[u8]) -> Vec<f32> {
    data.chunks(4).map(|p| (p[0] as f32 + p[1] as f32 + p[2] as f32) / (3.0 * 255.0)).collect()
}

/// Total ink and the mean absolute difference per unit of ink.
fn compare(a: &[f32], b: &[f32]) -> (f64, f64, f64) {
    assert_eq!(a.len(), b.len());
    let ink = |x: &[f32]| x.iter().map(|v| 1.0 - *v as f64).sum::<f64>();
    let diff = a.iter().zip(b).map(|(x, y)| (x - y).abs() as f64).sum::<f64>();
    (ink(a), ink(b), diff / ink(b))
}

fn scene(dir: &Path) -> std::path::PathBuf {
    // Spiral foci and a saddle: lines of every curvature, faded ends, border ends.
    let p = dir.join("spiral.toml");
    let src = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/spiral_foci.toml")).unwrap();
    std::fs::write(&p, src).unwrap();
    p
}

#[test]
fn svg_and_pdf_draw_the_lines_file_where_the_raster_inks() {
    let dir = tempfile::tempdir().unwrap();
    let s = scene(dir.path());
    let json = dir.path().join("lines.json");
    ok(&flowmc(&["streamlines", s.to_str().unwrap(), "-o", json.to_str().unwrap()]));
    let lines =
        flowmc::streamlines::json::from_json(&json, &std::fs::read_to_string(&json).unwrap(), 0.05, 0.02, 1).unwrap();
    let common = ["--lines", json.to_str().unwrap(), "--method", "lines", "--size", "192x192", "--arrows", "--quiet"];
    let run = |out: &Path, extra: &[&str]| {
        let o = [&["render", s.to_str().unwrap(), "-o", out.to_str().unwrap()][..], &common, extra].concat();
        ok(&flowmc(&o));
    };
    let (svg, pdf, png, stats) =
        (dir.path().join("f.svg"), dir.path().join("f.pdf"), dir.path().join("f.png"), dir.path().join("f.json"));
    run(&svg, &["--stats", stats.to_str().unwrap()]);
    run(&pdf, &[]);
    run(&png, &["--line-ends", "taper"]);
    let raster = flowmc::output::read_image(&png).unwrap();

    // The SVG parses; one path per inked line, in the lines file's order,
    // every vertex within half a line width of its line (in domain units).
    let text = std::fs::read_to_string(&svg).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let group = |id: &str| doc.descendants().find(|n| n.attribute("id") == Some(id)).unwrap();
    let paths: Vec<_> = group("streamlines").children().filter(|n| n.has_tag_name("path")).collect();
    let inked: Vec<usize> = (0..lines.lines.len()).filter(|&i| lines.lines[i].fade.iter().any(|f| *f > 0.0)).collect();
    let indices: Vec<usize> = paths.iter().map(|p| p.attribute("data-line").unwrap().parse().unwrap()).collect();
    assert_eq!(indices, inked);
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    assert_eq!(v["vector"]["paths"], paths.len());
    let arrows = group("arrows").children().filter(|n| n.has_tag_name("path")).count();
    assert_eq!(v["vector"]["arrows"], arrows);
    assert!(arrows > lines.lines.len() / 2, "{arrows} arrows on {} lines", lines.lines.len());
    let px = lines.domain.width() / 192.0;
    let half = 1.5 / 2.0 * px;
    for (path, &i) in paths.iter().zip(&indices) {
        let d = path.attribute("d").unwrap();
        assert!(d.starts_with('M') && d.ends_with('Z'), "one closed path");
        let verts: Vec<DVec2> = d[1..d.len() - 1]
            .split('L')
            .map(|xy| {
                let v: Vec<f64> = xy.split(' ').map(|c| c.parse().unwrap()).collect();
                DVec2::new(v[0], v[1])
            })
            .collect();
        let line = &lines.lines[i].points;
        let to_line = |q: DVec2| {
            line.windows(2)
                .map(|w| {
                    let e = w[1] - w[0];
                    let t = ((q - w[0]).dot(e) / e.length_squared().max(1e-300)).clamp(0.0, 1.0);
                    (w[0] + e * t - q).length()
                })
                .fold(f64::INFINITY, f64::min)
        };
        let worst = verts.iter().map(|q| to_line(*q)).fold(0.0, f64::max);
        assert!(worst <= half * 1.01 + 1e-4, "line {i}: a vertex {worst} from the line (half width {half})");
        assert!(verts.len() < 2 * line.len(), "line {i}: simplified ({} vertices, {} points)", verts.len(), line.len());
        // It follows the whole line: every line point is within half a
        // width of the outline's edges (a simplified outline keeps few
        // vertices on straight stretches).
        let to_outline = |q: DVec2| {
            (0..verts.len())
                .map(|k| {
                    let (a, b) = (verts[k], verts[(k + 1) % verts.len()]);
                    let e = b - a;
                    let t = ((q - a).dot(e) / e.length_squared().max(1e-300)).clamp(0.0, 1.0);
                    (a + e * t - q).length()
                })
                .fold(f64::INFINITY, f64::min)
        };
        let far = line.iter().map(|q| to_outline(*q)).fold(0.0, f64::max);
        assert!(far <= half * 1.01 + 0.05 * px + 1e-4, "line {i}: a point {far} from its outline");
    }

    // resvg draws the SVG where the tapered raster inks.
    let tree = resvg::usvg::Tree::from_data(text.as_bytes(), &resvg::usvg::Options::default()).unwrap();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(192, 192).unwrap();
    resvg::render(&tree, resvg::tiny_skia::Transform::default(), &mut pixmap.as_mut());
    let drawn = gray_of_rgba(pixmap.data());
    let (a, b, mad) = compare(&drawn, &raster.data);
    assert!((a - b).abs() < 0.06 * b && mad < 0.3, "resvg: ink {a:.0} vs raster {b:.0}, differences {mad:.3} of it");
    // A wrong drawing (the lines mirrored) is caught by the same check.
    let mirrored: Vec<f32> = (0..192 * 192).map(|k| drawn[(k / 192) * 192 + 191 - k % 192]).collect();
    let (_, _, bad) = compare(&mirrored, &raster.data);
    assert!(bad > 1.0, "the comparison does not see a mirrored drawing ({bad:.3})");

    // pdftoppm at 72 dpi: one page pixel per image pixel.
    let pdftoppm = Command::new("pdftoppm").arg("-v").output();
    if pdftoppm.is_err() {
        assert!(
            std::env::var_os("FLOWMC_REQUIRE_PDFTOPPM").is_none(),
            "FLOWMC_REQUIRE_PDFTOPPM is set, but no pdftoppm"
        );
        eprintln!("skipped the PDF rasterization: no pdftoppm (bash ci/setup --test installs poppler-utils)");
        return;
    }
    let prefix = dir.path().join("page");
    let o = Command::new("pdftoppm")
        .args(["-r", "72", "-png", "-singlefile", pdf.to_str().unwrap(), prefix.to_str().unwrap()])
        .output()
        .unwrap();
    ok(&o);
    let page = flowmc::output::read_image(&dir.path().join("page.png")).unwrap();
    assert_eq!((page.width, page.height), (192, 192));
    let gray: Vec<f32> =
        page.data.chunks(page.channels as usize).map(|c| c[..3.min(c.len())].iter().sum::<f32>() / 3.0).collect();
    let (a, b, mad) = compare(&gray, &raster.data);
    // poppler's anti-aliasing widens thin fills (8.7 % more ink here).
    assert!((a - b).abs() < 0.12 * b && mad < 0.3, "pdftoppm: ink {a:.0} vs raster {b:.0}, differences {mad:.3} of it");
}

#[test]
fn coloured_lines_are_pieces_without_seams_in_the_rasters_colours() {
    // Speed in colour and width: resvg's drawing of the SVG against the
    // tapered raster, channel by channel; the pieces overlap, so no joint
    // leaves a gap of white.
    let dir = tempfile::tempdir().unwrap();
    let s = scene(dir.path());
    let common = ["--method", "lines", "--size", "160x160", "--color", "speed", "--colormap", "plasma"];
    let common = [&common[..], &["--line-width-by", "speed", "--line-width", "3", "--quiet"]].concat();
    let (svg, png, stats) = (dir.path().join("c.svg"), dir.path().join("c.png"), dir.path().join("c.json"));
    let run = |out: &Path, extra: &[&str]| {
        ok(&flowmc(&[&["render", s.to_str().unwrap(), "-o", out.to_str().unwrap()][..], &common, extra].concat()))
    };
    run(&svg, &["--stats", stats.to_str().unwrap()]);
    run(&png, &["--line-ends", "taper"]);
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    assert_eq!(v["colormap"], "plasma");
    assert!(v["vector"]["paths"].as_u64().unwrap() > 2 * v["lines"].as_u64().unwrap(), "lines in pieces: {v}");
    let raster = flowmc::output::read_image(&png).unwrap();
    assert_eq!(raster.channels, 3);
    let text = std::fs::read_to_string(&svg).unwrap();
    let tree = resvg::usvg::Tree::from_data(text.as_bytes(), &resvg::usvg::Options::default()).unwrap();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(160, 160).unwrap();
    resvg::render(&tree, resvg::tiny_skia::Transform::default(), &mut pixmap.as_mut());
    for c in 0..3 {
        let drawn: Vec<f32> = pixmap.data().chunks(4).map(|p| p[c] as f32 / 255.0).collect();
        let want: Vec<f32> = raster.data.chunks(3).map(|p| p[c]).collect();
        let (a, b, mad) = compare(&drawn, &want);
        assert!((a - b).abs() < 0.08 * b && mad < 0.35, "channel {c}: ink {a:.0} vs {b:.0}, differences {mad:.3}");
    }
}

#[test]
fn streamlines_write_a_drawing_and_pixels_methods_refuse_vector_output() {
    let dir = tempfile::tempdir().unwrap();
    let s = scene(dir.path());
    let svg = dir.path().join("lines.svg");
    ok(&flowmc(&["streamlines", s.to_str().unwrap(), "-o", svg.to_str().unwrap(), "--size", "128x128"]));
    let text = std::fs::read_to_string(&svg).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let root = doc.root_element();
    assert_eq!((root.attribute("width"), root.attribute("height")), (Some("128"), Some("128")));
    assert!(doc.descendants().filter(|n| n.has_tag_name("path")).count() > 20);
    for (args, needle) in [
        (vec!["--method", "wos"], "vector output draws the lines method; wos renders pixels"),
        (vec!["--method", "lines", "--color", "speed", "--colorbar", "append"], "--colorbar append applies to pixels"),
        (vec!["--method", "lines", "--contrast", "clahe"], "--contrast applies to pixels"),
    ] {
        let out = dir.path().join("x.svg");
        let o = flowmc(&[&["render", s.to_str().unwrap(), "-o", out.to_str().unwrap()][..], &args].concat());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.lines().count() == 1 && err.contains(needle), "{err}");
        assert!(!out.exists());
    }
    let o = flowmc(&["render", s.to_str().unwrap(), "--method", "wos", "--arrows", "-o", "x.png"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("the lines method draws arrowheads"));
    let sheet = dir.path().join("sheet.svg");
    let o = flowmc(&["compare", s.to_str().unwrap(), "-o", sheet.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("a sheet is an image of pixels"));
}

#[test]
fn lines_run_with_the_flow_so_arrows_point_downstream() {
    // Point order is the flow's direction on every line, separatrices
    // included, on fields with spiral foci, a limit cycle and many vortices.
    for name in ["spiral_foci", "hopf", "cellular", "vortex_street"] {
        let path = format!("{}/scenes/{name}.toml", env!("CARGO_MANIFEST_DIR"));
        let job = flowmc::scene::load_scene(Path::new(&path), &Default::default()).unwrap();
        let lines = flowmc::job::streamlines_for(&job).unwrap();
        let field = flowmc::job::build_field_of(&job, job.field.as_ref().unwrap()).unwrap();
        let (mut along, mut against) = (0usize, 0usize);
        for l in &lines.lines {
            for w in l.points.windows(2) {
                let Some(v) = field.sample((w[0] + w[1]) / 2.0) else { continue };
                let d = (w[1] - w[0]).dot(v);
                if d > 0.0 {
                    along += 1;
                } else if d < 0.0 {
                    against += 1;
                }
            }
        }
        assert!(against == 0, "{name}: {against} of {} segments run against the flow", along + against);
    }
}
