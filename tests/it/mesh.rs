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
    FieldSpec::File {
        path: data(name),
        slice: None,
        time: 0,
        domain: None,
        vectors: vectors.map(str::to_owned),
        transpose: false,
        level: 0,
    }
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
        "meshio_tri_legacy_ascii.vtk",
        "vtk_quad_legacy42_binary.vtk",
        "vtk_quad_legacy51_ascii.vtk",
        "vtk_polys_legacy.vtk",
        "vtk_stretched_legacy.vtk",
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
    for name in ["vtk_stretched.vtr", "vtk_stretched_legacy.vtk"] {
        assert_eq!(build(name).resolution(), Some([12, 6]), "{name}");
    }
    let f = build("vtk_stretched.vtr");
    // The stretched y nodes: a value at a node is the node's.
    let p = DVec2::new(0.3, 0.9);
    assert!((f.sample(p).unwrap() - u(p)).length() < 1e-5);
}

#[test]
fn curvilinear_grids_read_on_their_own_cells() {
    for name in ["vtk_annulus.vts", "vtk_annulus_legacy.vtk"] {
        let f = build(name);
        let d = f.domain();
        assert!(d.xmax <= 2.0 && d.ymax <= 2.0 && d.xmin < -1.5, "{d:?}");
        // Inside the annulus sector r in [1, 2], t in [0.1, 2.6] (the chords of
        // the outer arc cut it at r ~ 1.99).
        let pts = (0..300).map(|k| {
            let r = 1.001 + 0.978 * (k as f64 * 0.618034).fract();
            let t = 0.101 + 2.498 * (k as f64 * 0.754877).fract();
            DVec2::new(r * t.cos(), r * t.sin())
        });
        assert_linear(name, f.as_ref(), pts);
        // The centre of the annulus is not in the mesh.
        assert_eq!(f.sample(DVec2::new(0.0, 0.5)), None);
    }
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
    // The same from meshio's legacy writer (binary): VECTORS-less FIELD arrays.
    let f = flowmc::field::spec::build(&spec("meshio_mixed_legacy_binary.vtk", Some("U"))).unwrap();
    assert_linear("legacy mixed U", f.as_ref(), probes());
    let w = flowmc::field::spec::build(&spec("meshio_mixed_legacy_binary.vtk", Some("W"))).unwrap();
    let p = DVec2::new(0.25, 1.25);
    assert!((w.sample(p).unwrap() - DVec2::new(p.y, -p.x)).length() < 1e-6);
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
    let body = format!(
        "[field]\nfile = {:?}\nvectors = \"U\"\n[render]\nmethod = \"lines\"\nsize = [96, 64]\n",
        data("meshio_mixed_two_arrays.vtu").display().to_string()
    );
    let out = crate::common::render_scene_file(dir.path(), &body);
    let img = image::open(&out).unwrap().to_luma8();
    assert_eq!(img.dimensions(), (96, 64));
    assert!(img.pixels().any(|p| p.0[0] < 128), "no ink");
}

/// An analytic field on a jittered lattice of nx × nx nodes over its domain,
/// as quads or as triangles (alternating diagonals).
fn jittered_mesh(name: &str, nx: usize, triangles: bool) -> flowmc::field::Mesh {
    use flowmc::field::{Analytic, RawMesh};
    let f = Analytic::new(name, &Default::default(), None).unwrap();
    let d = f.domain();
    let h = DVec2::new(d.width(), d.height()) / (nx - 1) as f64;
    let mut m = RawMesh { components: 2, offsets: vec![0], ..Default::default() };
    for j in 0..nx {
        for i in 0..nx {
            let interior = i > 0 && j > 0 && i + 1 < nx && j + 1 < nx;
            let s = if interior { 0.3 } else { 0.0 };
            let jit = DVec2::new(((i * 7 + j * 3) % 11) as f64 / 10.0 - 0.5, ((i * 5 + j * 13) % 7) as f64 / 6.0 - 0.5);
            let p = d.min() + h * DVec2::new(i as f64, j as f64) + h * jit * s;
            let v = f.sample(p).unwrap();
            m.points.push([p.x, p.y, 0.0]);
            m.vectors.push([v.x, v.y, 0.0]);
        }
    }
    let id = |i: usize, j: usize| (j * nx + i) as u32;
    for j in 0..nx - 1 {
        for i in 0..nx - 1 {
            let q = [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
            let polys: Vec<Vec<u32>> = if !triangles {
                vec![q.to_vec()]
            } else if (i + j) % 2 == 0 {
                vec![vec![q[0], q[1], q[2]], vec![q[0], q[2], q[3]]]
            } else {
                vec![vec![q[0], q[1], q[3]], vec![q[1], q[2], q[3]]]
            };
            for p in polys {
                m.corners.extend(p);
                m.offsets.push(m.corners.len());
            }
        }
    }
    flowmc::field::Mesh::new(Path::new("jittered.vtu"), m).unwrap()
}

#[test]
fn critical_points_on_a_mesh_are_those_of_the_field() {
    use flowmc::topology::critical_points;
    // Spiral sources and sinks with saddles between them, and a center with a saddle.
    for name in ["spiral_foci", "center_saddle"] {
        let exact = critical_points(&flowmc::field::Analytic::new(name, &Default::default(), None).unwrap());
        assert!(exact.len() >= 2, "{name}");
        for triangles in [false, true] {
            let mesh = jittered_mesh(name, 97, triangles);
            assert!(mesh.zero_candidates(DVec2::ZERO).is_some());
            let found = critical_points(&mesh);
            // Every critical point of the field, of the same kind, within a cell.
            for c in &exact {
                let near = found.iter().filter(|f| (f.pos - c.pos).length() < 2.0 / 96.0).collect::<Vec<_>>();
                assert_eq!(near.len(), 1, "{name} (triangles {triangles}): {:?} found {near:?}", c.pos);
                let same = near[0].kind == c.kind
                    || matches!(
                        (near[0].kind, c.kind),
                        (
                            flowmc::topology::CriticalKind::Center,
                            flowmc::topology::CriticalKind::SpiralSource | flowmc::topology::CriticalKind::SpiralSink
                        ) | (
                            flowmc::topology::CriticalKind::SpiralSource | flowmc::topology::CriticalKind::SpiralSink,
                            flowmc::topology::CriticalKind::Center
                        )
                    );
                assert!(same, "{name}: {:?} at {} is {:?} on the mesh", c.kind, c.pos, near[0].kind);
            }
            assert_eq!(found.len(), exact.len(), "{name} (triangles {triangles}): {found:?}");
        }
    }
    // A co-moving frame moves the zeros: u = y - 0.1, v = x² - a² - 0.05.
    let how = flowmc::field::Subtract::Velocity([0.1, 0.05]);
    let a = flowmc::field::Analytic::new("center_saddle", &Default::default(), None).unwrap();
    let exact = critical_points(&flowmc::field::Subtracted::new(Box::new(a), how).unwrap());
    let moved = critical_points(
        &flowmc::field::Subtracted::new(Box::new(jittered_mesh("center_saddle", 97, true)), how).unwrap(),
    );
    assert_eq!(exact.len(), 2);
    assert_eq!(moved.len(), 2, "{moved:?}");
    for (e, m) in exact.iter().zip(&moved) {
        assert!((e.pos - m.pos).length() < 2.0 / 96.0 && e.kind == m.kind, "{e:?} vs {m:?}");
    }
}

#[test]
fn the_default_d_sep_fills_a_channel_as_a_square_and_d_sep_length_is_a_length() {
    // A uniform flow along a 5 : 1 channel: lines are straight, so their
    // count across the height is the height over d_sep.
    let dir = tempfile::tempdir().unwrap();
    let count = |extra: &str, domain: [f64; 4]| {
        let s = dir.path().join("c.toml");
        let body = format!(
            "[field]\nexpr = [\"1\", \"0.0001 * sin(x)\"]\ndomain = {domain:?}\n{extra}[render]\nmethod = \"lines\"\n"
        );
        std::fs::write(&s, body).unwrap();
        let job = flowmc::scene::load_scene(&s, &Default::default()).unwrap_or_else(|e| panic!("{e}"));
        (
            flowmc::job::streamlines_for(&job).unwrap().lines.len(),
            job.streamlines.d_sep_len(&Domain::new(domain[0], domain[1], domain[2], domain[3])),
        )
    };
    let (square, ds) = count("", [0.0, 0.0, 1.0, 1.0]);
    let (channel, dc) = count("", [0.0, 0.0, 5.0, 1.0]);
    assert_eq!(ds, dc, "the default d_sep is a fraction of the shorter side");
    // As many lines across the channel's height as across the square's side.
    assert!((channel as f64 - square as f64).abs() <= 0.1 * square as f64, "{channel} vs {square}");
    // d_sep as a fraction of the width (given) packs 5 times fewer across.
    let (wide, dw) = count("[streamlines]\nd_sep = 0.02\n", [0.0, 0.0, 5.0, 1.0]);
    assert!((dw - 0.1).abs() < 1e-12 && wide * 3 < channel, "{wide} vs {channel}");
    // d_sep_length in domain units.
    let (_, dl) = count("[streamlines]\nd_sep_length = 0.05\n", [0.0, 0.0, 5.0, 1.0]);
    assert_eq!(dl, 0.05);
    let s = dir.path().join("both.toml");
    std::fs::write(&s, "[field]\nanalytic = \"four_centers\"\n[streamlines]\nd_sep = 0.02\nd_sep_length = 0.05\n")
        .unwrap();
    let e = flowmc::scene::load_scene(&s, &Default::default()).err().unwrap();
    assert!(e.contains("d_sep and d_sep_length: give one"), "{e}");
}
