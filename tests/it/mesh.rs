//! Meshes as CFD tools write them: the files of tests/data/mesh were written
//! by meshio 5.3.5 and by VTK 9.7.2's own XML writers
//! (scripts/make_mesh_data.py), not by flowmc, in every encoding those
//! tools offer. Each carries U = (x + 2y + 0.5, 3x − y), which barycentric
//! and bilinear interpolation reproduce exactly, so every sample is
//! compared with the formula; the files with cell data carry (1, −2).

use std::path::{Path, PathBuf};

use flowmc::field::{Domain, FieldSpec, VectorField};
use glam::DVec2;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/mesh").join(name)
}

fn spec(name: &str, vectors: Option<&str>) -> FieldSpec {
    FieldSpec::File { path: data(name), slice: None, time: 0, domain: None, vectors: vectors.map(str::to_owned) }
}

fn build(name: &str) -> Box<dyn VectorField> {
    flowmc::field::spec::build(&spec(name, None)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn u(p: DVec2) -> DVec2 {
    DVec2::new(p.x + 2.0 * p.y + 0.5, 3.0 * p.x - p.y)
}

/// Points spread over the lattice files' domain [-1, 2] x [0.5, 2.5].
fn probes() -> impl Iterator<Item = DVec2> {
    (0..400).map(|k| DVec2::new(-1.0 + 3.0 * (k as f64 * 0.618034).fract(), 0.5 + 2.0 * (k as f64 * 0.754877).fract()))
}

/// Every probe is found and matches U to f32 precision.
fn assert_linear(name: &str, f: &dyn VectorField, points: impl Iterator<Item = DVec2>) {
    let mut n = 0;
    for p in points {
        let v = f.sample(p).unwrap_or_else(|| panic!("{name}: no cell holds {p}"));
        assert!((v - u(p)).length() < 1e-5 * (1.0 + u(p).length()), "{name} at {p}: {v} vs {}", u(p));
        n += 1;
    }
    assert!(n > 0);
}

#[test]
fn meshio_and_vtk_files_read_exactly_in_every_encoding() {
    for name in [
        "meshio_tri_ascii.vtu",
        "meshio_tri_raw.vtu",
        "meshio_tri_zlib.vtu",
        "meshio_triangle6.vtu",
        "vtk_quad_ascii.vtu",
        "vtk_quad_binary_zlib.vtu",
        "vtk_quad_appended_raw64.vtu",
        "vtk_quad_appended_zlib.vtu",
        "vtk_polys_bigendian.vtp",
        "vtk_hex_one_layer.vtu",
        "vtk_blocks.vtm",
        "vtk_stretched.vtr",
    ] {
        let f = build(name);
        let d = f.domain();
        assert!((d.xmin + 1.0).abs() < 1e-12 && (d.xmax - 2.0).abs() < 1e-12, "{name}: {d:?}");
        assert!((d.ymin - 0.5).abs() < 1e-12 && (d.ymax - 2.5).abs() < 1e-12, "{name}: {d:?}");
        assert_linear(name, f.as_ref(), probes());
        assert_eq!(f.sample(DVec2::new(2.01, 1.0)), None, "{name}");
    }
}

#[test]
fn stretched_rectilinear_grids_keep_their_nodes() {
    let f = build("vtk_stretched.vtr");
    assert_eq!(f.resolution(), Some([12, 6]));
    // The stretched y nodes: a value at a node is the node's.
    let p = DVec2::new(0.3, 0.9);
    assert!((f.sample(p).unwrap() - u(p)).length() < 1e-5);
}

#[test]
fn curvilinear_grids_read_on_their_own_cells() {
    let f = build("vtk_annulus.vts");
    let d = f.domain();
    assert!(d.xmax <= 2.0 && d.ymax <= 2.0 && d.xmin < -1.5, "{d:?}");
    // Inside the annulus sector r in [1, 2], t in [0.1, 2.6] (the chords of
    // the outer arc cut it at r ~ 1.99).
    let pts = (0..300).map(|k| {
        let r = 1.0 + 0.98 * (k as f64 * 0.618034).fract();
        let t = 0.1 + 2.5 * (k as f64 * 0.754877).fract();
        DVec2::new(r * t.cos(), r * t.sin())
    });
    assert_linear("vtk_annulus.vts", f.as_ref(), pts);
    // The centre of the annulus is not in the mesh.
    assert_eq!(f.sample(DVec2::new(0.0, 0.5)), None);
}

#[test]
fn cell_data_holes_and_named_arrays() {
    let f = build("meshio_quad_cell_data.vtu");
    for p in probes() {
        assert!((f.sample(p).unwrap() - DVec2::new(1.0, -2.0)).length() < 1e-6);
    }
    // The hole: the middle quad (cell 4, 3 of the 8 x 6 cells) is missing.
    let f = build("meshio_hole.vtu");
    let (hx, hy) = (3.0 / 8.0, 2.0 / 6.0);
    let mid = DVec2::new(-1.0 + 4.5 * hx, 0.5 + 3.5 * hy);
    assert_eq!(f.sample(mid), None);
    assert_linear(
        "meshio_hole.vtu",
        f.as_ref(),
        probes().filter(|p| (*p - mid).abs().max_element() > 0.6 * hx.max(hy)),
    );
    // Two vector arrays: the error names both; `vectors` picks one.
    let e = flowmc::field::spec::build(&spec("meshio_mixed_two_arrays.vtu", None)).err().unwrap().to_string();
    assert!(e.contains("meshio_mixed_two_arrays.vtu: several vector arrays ('U', 'W')"), "{e}");
    assert!(e.contains("[field] vectors"), "{e}");
    let f = flowmc::field::spec::build(&spec("meshio_mixed_two_arrays.vtu", Some("U"))).unwrap();
    assert_linear("mixed U", f.as_ref(), probes());
    let w = flowmc::field::spec::build(&spec("meshio_mixed_two_arrays.vtu", Some("W"))).unwrap();
    let p = DVec2::new(0.25, 1.25);
    assert!((w.sample(p).unwrap() - DVec2::new(p.y, -p.x)).length() < 1e-6);
    let e = flowmc::field::spec::build(&spec("meshio_mixed_two_arrays.vtu", Some("V"))).err().unwrap().to_string();
    assert!(e.contains("no array named 'V' (arrays: 'U' (point 3), 'W' (point 3))"), "{e}");
    // `domain` is for uniform grids only.
    let mut s = spec("meshio_tri_zlib.vtu", None);
    if let FieldSpec::File { domain, .. } = &mut s {
        *domain = Some(Domain::new(0.0, 0.0, 1.0, 1.0));
    }
    let e = flowmc::field::spec::build(&s).err().unwrap().to_string();
    assert!(e.contains("domain: only for uniform grids"), "{e}");
}

#[test]
fn a_mesh_renders_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("m.toml");
    std::fs::write(
        &scene,
        format!(
            "[field]\nfile = {:?}\nvectors = \"U\"\n[render]\nmethod = \"lines\"\nsize = [96, 64]\n",
            data("meshio_mixed_two_arrays.vtu").display().to_string()
        ),
    )
    .unwrap();
    let out = dir.path().join("m.png");
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_flowmc"))
        .args(["render"])
        .arg(&scene)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let img = image::open(&out).unwrap().to_luma8();
    assert_eq!(img.dimensions(), (96, 64));
    assert!(img.pixels().any(|p| p.0[0] < 128), "no ink");
}
