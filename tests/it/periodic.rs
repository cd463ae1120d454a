//! Periodic domains (`[field] periodic`): placement across the seam, WoS
//! and LIC on the GPU against their CPU references (which see across the
//! seam their own way: the WoS reference by brute force over the shifted
//! query points, not the copies the GPU files), each also against the
//! non-periodic answer, which must fail; every method through the CLI on
//! the pyqg turbulence snapshot; and the refusals.

use crate::common;

use common::{Gpu, z_test_failures};
use flowmc::field::{Domain, Expr, Periodic, VectorField};
use flowmc::gpu::BackendRequest;
use flowmc::reference::wos::Variant;
use flowmc::render::lic::{LicInput, LicPass, LicSettings};
use flowmc::render::wos::WosSettings;
use flowmc::streamlines::{StreamlineParams, Streamlines};
use glam::DVec2;
use std::f64::consts::TAU;
use std::process::Command;

/// Cells with a drift and a divergent part over one period [0, 2π)²: not
/// Hamiltonian, with foci and closed orbits that cross the borders.
fn swirl(periodic: [bool; 2]) -> Box<dyn VectorField> {
    let f = Expr::new(
        "sin(x)*cos(y) + 0.35*sin(y) + 0.15*cos(x + y)",
        "-cos(x)*sin(y) + 0.25*cos(x) + 0.2*sin(2*x)",
        Domain::new(0.0, 0.0, TAU, TAU),
    )
    .unwrap();
    if periodic == [false, false] {
        return Box::new(f);
    }
    Box::new(Periodic::analytic(Box::new(f), periodic).unwrap())
}

/// Pieces that end on a periodic border, and how many of them go on from
/// the opposite border (a piece starting or ending there at the same
/// point a period over, with the same grays).
fn continued(lines: &Streamlines) -> (usize, usize) {
    let d = lines.domain;
    let on = |p: DVec2| (p.x - d.xmin).abs() < 1e-9 || (p.x - d.xmax).abs() < 1e-9;
    let ends: Vec<(DVec2, usize)> = lines
        .lines
        .iter()
        .enumerate()
        .flat_map(|(i, l)| [(l.points[0], i), (*l.points.last().unwrap(), i)])
        .filter(|(p, _)| on(*p))
        .collect();
    let mut matched = 0;
    for &(p, i) in &ends {
        let q = if (p.x - d.xmin).abs() < 1e-9 { DVec2::new(d.xmax, p.y) } else { DVec2::new(d.xmin, p.y) };
        let l = &lines.lines[i];
        if ends.iter().any(|&(e, j)| {
            (e - q).length() < 1e-9 && lines.lines[j].g_left == l.g_left && lines.lines[j].g_right == l.g_right
        }) {
            matched += 1;
        }
    }
    (ends.len(), matched)
}

#[test]
fn lines_go_on_across_the_seam_and_keep_their_distance_there() {
    let params = StreamlineParams { d_sep: 0.03, ..StreamlineParams::default() };
    let lines = flowmc::streamlines::compute(swirl([true, true]).as_ref(), &params);
    assert_eq!(lines.periodic, [true, true]);
    let (ends, matched) = continued(&lines);
    eprintln!("periodic: {ends} piece ends on the x borders, {matched} continued");
    assert!(ends >= 20, "{ends}");
    assert_eq!(matched, ends, "every line crossing the seam goes on from the other side");
    // Distances across the seam: no two lines closer than the placement's d_test.
    let d = lines.domain;
    let d_sep = params.d_sep_len(&d);
    // Lines converge at critical points (separatrices at their saddle): not there.
    let field = swirl([true, true]);
    let cps: Vec<DVec2> = flowmc::topology::critical_points(field.as_ref()).iter().map(|c| c.pos).collect();
    let near_cp = |p: DVec2| {
        cps.iter().any(|c| {
            let mut dx = (p.x - c.x).abs();
            dx = dx.min(d.width() - dx);
            let mut dy = (p.y - c.y).abs();
            dy = dy.min(d.height() - dy);
            dx.hypot(dy) < 2.0 * d_sep
        })
    };
    let crowded = |lines: &Streamlines| {
        let pts: Vec<(DVec2, f64)> = lines
            .lines
            .iter()
            .flat_map(|l| l.points.iter().map(move |p| (*p, l.g_left)))
            .filter(|(p, _)| (p.x < d.xmin + d_sep || p.x > d.xmax - d_sep) && !near_cp(*p))
            .collect();
        let mut n = 0;
        for (a, ga) in &pts {
            for (b, gb) in &pts {
                let mut dx = (a.x - b.x).abs();
                dx = dx.min(d.width() - dx);
                if ga != gb
                    && (dx * dx + (a.y - b.y).powi(2)).sqrt() < 0.4 * d_sep
                    && (a.x - b.x).abs() > 0.5 * d.width()
                {
                    n += 1;
                }
            }
        }
        n
    };
    let c = crowded(&lines);
    assert_eq!(c, 0, "{c} point pairs crowd across the seam");
    // The same flow placed without periodicity: lines stop at the borders,
    // nothing goes on, and lines crowd across the (unseen) seam.
    let plain = flowmc::streamlines::compute(swirl([false, false]).as_ref(), &params);
    let (ends, matched) = continued(&plain);
    let c = crowded(&plain);
    eprintln!("not periodic: {ends} ends on the x borders, {matched} continued, {c} crowded pairs");
    assert!(matched * 2 < ends && c > 0, "the checks must fail on a non-periodic placement");
}

#[test]
fn wos_wraps_like_its_reference_and_unlike_the_mirrored_one() {
    let params = StreamlineParams { d_sep: 0.1, fade: 0.5, seed: 3, ..StreamlineParams::default() };
    let lines = flowmc::streamlines::compute(swirl([true, true]).as_ref(), &params);
    let segs = flowmc::geometry::segments::boundary(&lines);
    assert!((20..800).contains(&segs.len()), "{} segments", segs.len());
    let d_sep = params.d_sep_len(&lines.domain);
    let size = [10, 10];
    let settings = WosSettings { epsilon: 1e-3, ..WosSettings::default() };
    let spp = 768;
    let cpu = flowmc::reference::wos::render(&lines, size, &settings, d_sep, spp, 77, Variant::Correct);
    let mirrored = Streamlines { periodic: [false, false], ..lines.clone() };
    let wrong = flowmc::reference::wos::render(&mirrored, size, &settings, d_sep, spp, 78, Variant::Correct);
    // Both backends with the paper's estimator; the mean-value cache (its
    // balls lent across the seam to the pixels repeated there) on one.
    let [plain, cached] = crate::wos::estimators(settings, spp);
    for (req, (s, n)) in [(BackendRequest::Bvh, plain), (BackendRequest::Rq, plain), (BackendRequest::Bvh, cached)] {
        let gpu = Gpu::new(req);
        let img = crate::wos::gpu_render(&gpu, &lines, size, &s, d_sep, n, 5, |_| {});
        let what = format!("{req:?} {:?}", s.cache);
        let (fails, worst) = z_test_failures(&img.mean, &img.std_error, &cpu.mean, &cpu.std_error);
        eprintln!("{what} vs the periodic reference: {fails} pixels beyond the threshold, worst z {worst:.2}");
        assert_eq!(fails, 0, "{what}: worst z {worst:.2}");
        let (fails, worst) = z_test_failures(&img.mean, &img.std_error, &wrong.mean, &wrong.std_error);
        eprintln!("{what} vs Neumann borders: {fails} pixels beyond the threshold, worst z {worst:.2}");
        assert!(fails >= 3, "{what}: the test misses mirrored borders ({fails} pixels, worst z {worst:.2})");
    }
}

#[test]
fn lic_wraps_its_lookups_like_its_reference() {
    let field = swirl([true, false]);
    let settings = LicSettings::default();
    let input = LicInput::new(field.as_ref(), [48, 40], 9).with_noise(&settings);
    assert_eq!(input.periodic, [true, false]);
    let cpu = flowmc::reference::lic::render(&input, &settings);
    let flat = flowmc::reference::lic::render(&LicInput { periodic: [false, false], ..input.clone() }, &settings);
    let gpu = Gpu::new(BackendRequest::Auto);
    let ctx = gpu.ctx();
    let mut pass = LicPass::new(ctx, &input, &settings).unwrap();
    let acc = flowmc::render::accumulate::Accumulator::new(ctx, 48, 40).unwrap();
    let o = flowmc::render::runner::RunOptions::new(flowmc::render::runner::StopRules {
        spp: 1,
        time_s: None,
        target_error: None,
    });
    flowmc::render::runner::run(ctx, &mut pass, &acc, &o).unwrap();
    let img: Vec<f64> = acc.save().unwrap().iter().map(|s| (s[0] / s[3]) as f64).collect();
    let worst = img.iter().zip(&cpu).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(worst < 2e-3, "GPU vs reference: {worst}");
    // Near the x borders the wrapped kernel reads other noise than the clamped one.
    let border = |img: &[f64], other: &[f64]| {
        (0..40).flat_map(|j| [j * 48, j * 48 + 47]).map(|k| (img[k] - other[k]).abs()).fold(0.0, f64::max)
    };
    assert!(border(&img, &flat) > 0.05, "the wrap changes the border columns");
}

#[test]
fn a_global_netcdf_grid_is_periodic_in_longitude_only() {
    // Longitudes 0..357.5 every 2.5, each once; stretched latitudes.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/netcdf/global_winds_nc4.nc");
    let spec = flowmc::field::FieldSpec::of_file(path);
    let f = flowmc::field::spec::build_periodic(&spec, [true, false]).unwrap();
    let d = f.domain();
    assert_eq!((d.xmin, d.xmax), (0.0, 360.0));
    // The seam cell: halfway between lon 357.5 and lon 0 (= 360).
    let y = 10.0;
    let (a, b, m) = (
        f.sample(DVec2::new(357.5, y)).unwrap(),
        f.sample(DVec2::new(0.0, y)).unwrap(),
        f.sample(DVec2::new(358.75, y)).unwrap(),
    );
    assert!((m - 0.5 * (a + b)).length() < 1e-9 * a.length().max(1.0), "{a} {b} {m}");
    assert_eq!(f.sample(DVec2::new(-1.25, y)), f.sample(DVec2::new(358.75, y)));
    let lines = flowmc::streamlines::compute(f.as_ref(), &StreamlineParams::default());
    let (ends, matched) = continued(&lines);
    assert!(ends >= 10 && matched == ends, "{ends} ends on the seam, {matched} continued");
    // Across latitude it does not repeat (v changes sign from pole to pole).
    let e = flowmc::field::spec::build_periodic(&spec, [false, true]).err().unwrap().to_string();
    assert!(e.contains("does not repeat along y"), "{e}");
}

fn flowmc(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_flowmc")).args(args).output().unwrap()
}

#[test]
fn the_turbulence_snapshot_renders_with_every_method_and_bad_periods_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/turbulence.toml");
    for (method, spp) in [("lines", "1"), ("lic", "1"), ("wos", "4"), ("pt", "2")] {
        let out = dir.path().join(format!("{method}.png"));
        let o = flowmc(
            &["render", scene, "--method", method, "--spp", spp, "--size", "64x64", "-q", "-o"]
                .iter()
                .copied()
                .chain([out.to_str().unwrap()])
                .collect::<Vec<_>>(),
        );
        assert!(o.status.success(), "{method}: {}", String::from_utf8_lossy(&o.stderr));
        assert!(out.exists());
    }
    // The lines file says it is periodic, and renders from there too.
    let json = dir.path().join("lines.json");
    let o = flowmc(&["streamlines", scene, "-o", json.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&json).unwrap();
    assert!(text.contains("\"periodic\":[true,true]"), "{}", &text[..200.min(text.len())]);
    let s = dir.path().join("from_lines.toml");
    std::fs::write(&s, format!("lines = {:?}\n[render]\nmethod = \"wos\"\nsize = [32, 32]\nspp = 2\n", json)).unwrap();
    let o = flowmc(&["render", s.to_str().unwrap(), "-q", "-o", dir.path().join("l.png").to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // Refusals: one line, exit 2, no output.
    let data = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/data/turbulence_pyqg.npy");
    let cases: &[(&str, &str)] = &[
        // A formula over 5/(2π) of its period along x.
        (
            "[field]\nexpr = [\"sin(x)\", \"cos(y)\"]\ndomain = [0, 0, 5, 6.283185307179586]\nperiodic = [true, false]\n",
            "does not repeat along x",
        ),
        (
            &*format!("[field]\nfile = {data:?}\nperiodic = [true, true]\n[render]\nmethod = \"grid\"\n"),
            "grid method does not solve over a periodic domain",
        ),
        (
            concat!(
                "[field]\nfile = \"",
                env!("CARGO_MANIFEST_DIR"),
                "/scenes/data/cylinder_fem.vtu\"\nperiodic = [true, false]\n"
            ),
            "periodic: only for grids",
        ),
        ("[field]\nanalytic = \"cellular\"\nperiodic = [1, 0]\n", "expected [x, y] as two booleans"),
    ];
    for (k, (body, expect)) in cases.iter().enumerate() {
        let s = dir.path().join(format!("bad{k}.toml"));
        std::fs::write(&s, body).unwrap();
        let out = dir.path().join(format!("bad{k}.png"));
        let o = flowmc(&["render", s.to_str().unwrap(), "-o", out.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{body}: {err}");
        assert!(err.contains(expect) && err.trim().lines().count() == 1, "{body}: {err}");
        assert!(!out.exists());
    }
    // The field file given directly, periodic from the command line.
    let o = flowmc(&[
        "render",
        data,
        "--periodic",
        "xy",
        "--size",
        "32x32",
        "-q",
        "-o",
        dir.path().join("d.png").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = flowmc(&["render", data, "--periodic", "z", "-o", dir.path().join("z.png").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    // A grid cut out of a periodic flow (its left 3/4) is refused.
    let (shape, values) = crate::wos::read_npy_f32(std::path::Path::new(data));
    let (h, w) = (shape[0], shape[1]);
    let cut: Vec<f32> = (0..h).flat_map(|j| values[j * w * 2..(j * w + 96) * 2].to_vec()).collect();
    let npy = dir.path().join("cut.npy");
    write_npy_f32(&npy, &[h, 96, 2], &cut);
    let s = dir.path().join("cut.toml");
    std::fs::write(&s, format!("[field]\nfile = {npy:?}\nperiodic = [true, false]\n")).unwrap();
    let o = flowmc(&["render", s.to_str().unwrap(), "-o", dir.path().join("cut.png").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("cut.npy: [field] periodic: the field does not repeat along x"), "{err}");
    // Periodic along y it is whole.
    std::fs::write(&s, format!("[field]\nfile = {npy:?}\nperiodic = [false, true]\n[render]\nsize = [48, 64]\n"))
        .unwrap();
    let o = flowmc(&["render", s.to_str().unwrap(), "-q", "-o", dir.path().join("cut.png").to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A little-endian float32 `.npy` file (C order).
fn write_npy_f32(path: &std::path::Path, shape: &[usize], data: &[f32]) {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({}), }}", dims.join(", "));
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in data {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(path, bytes).unwrap();
}
