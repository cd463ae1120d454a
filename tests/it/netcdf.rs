//! NetCDF as ocean and atmosphere tools write it: the files of
//! tests/data/netcdf were written by netCDF4-python 1.7 on libnetcdf
//! (scripts/make_netcdf_data.py), not by flowmc: NetCDF-4 with zlib, packed
//! int16 and fill values, a north-to-south latitude, a time and a depth
//! axis; classic NetCDF-3; a curvilinear grid on 2D coordinates. Each carries
//! U = (x + 2y + 0.5 + t, 3x − y) (the ocean file's v divided by 10 to fit
//! its int16 packing), reproduced exactly by bilinear interpolation.

use std::path::{Path, PathBuf};

use flowmc::field::{FieldSpec, VectorField};
use glam::DVec2;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/netcdf").join(name)
}

fn build(name: &str, time: usize, vectors: Option<&str>) -> Result<Box<dyn VectorField>, String> {
    build_at(name, time, 0, vectors)
}

fn build_at(name: &str, time: usize, level: usize, vectors: Option<&str>) -> Result<Box<dyn VectorField>, String> {
    let spec = FieldSpec::File {
        path: data(name),
        slice: None,
        time,
        domain: None,
        vectors: vectors.map(str::to_owned),
        transpose: false,
        level,
    };
    flowmc::field::spec::build(&spec).map_err(|e| e.to_string())
}

fn u(p: DVec2, t: f64) -> DVec2 {
    DVec2::new(p.x + 2.0 * p.y + 0.5 + t, 3.0 * p.x - p.y)
}

#[test]
fn ocean_netcdf4_with_standard_names_packing_fill_values_and_time() {
    for t in [0usize, 1] {
        let f = build("ocean_nc4.nc", t, None).unwrap();
        let d = f.domain();
        assert_eq!((d.xmin, d.xmax, d.ymin, d.ymax), (-10.0, -6.0, 42.0, 44.0));
        let mut inside = 0;
        for k in 0..300 {
            let p = DVec2::new(-10.0 + 4.0 * (k as f64 * 0.618034).fract(), 42.0 + 2.0 * (k as f64 * 0.754877).fract());
            let land = (p - DVec2::new(-7.0, 43.0)).length();
            match f.sample(p) {
                Some(v) => {
                    let w = u(p, t as f64);
                    // u as float32; v packed at 0.001 and divided by 10.
                    assert!((v.x - w.x).abs() < 1e-4 && (v.y - w.y / 10.0).abs() < 2e-3, "t {t} at {p}: {v} vs {w}");
                    inside += 1;
                }
                // Masked land: only near the disc of radius 0.6 (cells touching it are left out).
                None => assert!(land < 0.6 + 0.4, "t {t}: no field at {p}, {land} from the land"),
            }
        }
        assert!(inside > 180, "{inside}");
        // The land itself has no field.
        assert_eq!(f.sample(DVec2::new(-7.0, 43.0)), None);
    }
    let e = build("ocean_nc4.nc", 2, None).err().unwrap();
    assert!(e.contains("time step 2 out of range: 'time' has 2"), "{e}");
    // Deeper levels hold 10 u (their packed v overflows int16: not compared).
    let f = build_at("ocean_nc4.nc", 1, 2, None).unwrap();
    let p = DVec2::new(-9.5, 42.5);
    let v = f.sample(p).unwrap();
    assert!((v.x - 10.0 * u(p, 1.0).x).abs() < 1e-3, "{v} vs 10 x {}", u(p, 1.0));
    let e = build_at("ocean_nc4.nc", 0, 3, None).err().unwrap();
    assert!(e.contains("level 3 out of range: 'depth' has 3"), "{e}");
    let e = build_at("classic_cdf1.nc", 0, 1, None).err().unwrap();
    assert!(e.contains("has no depth or level dimension"), "{e}");
}

#[test]
fn classic_netcdf3_and_curvilinear_coordinates() {
    let f = build("classic_cdf1.nc", 0, None).unwrap();
    assert_eq!(f.resolution(), Some([7, 4]), "a stretched y axis stays rectilinear");
    for p in [DVec2::new(0.3, 0.2), DVec2::new(2.9, 1.9), DVec2::new(1.0, 1.0)] {
        assert!((f.sample(p).unwrap() - u(p, 0.0)).length() < 1e-5, "{p}");
    }
    // Named explicitly, both ways of writing it.
    assert!(build("classic_cdf1.nc", 0, Some("u,v")).is_ok());
    let e = build("classic_cdf1.nc", 0, Some("u,w")).err().unwrap();
    assert!(e.contains("no variables 'u' and 'w' (variables: 'u', 'v')"), "{e}");
    let e = build("classic_cdf1.nc", 0, Some("u")).err().unwrap();
    assert!(e.contains("a NetCDF velocity is two variables"), "{e}");
    let e = build("classic_cdf1.nc", 1, None).err().unwrap();
    assert!(e.contains("has no time dimension"), "{e}");
    // The curvilinear grid: lon = 1 + 0.3 i + 0.1 j, lat = 2 - 0.05 i + 0.25 j.
    let f = build("curvilinear_nc4c.nc", 0, None).unwrap();
    for (i, j) in [(0.5, 0.5), (4.2, 3.3), (7.9, 4.9)] {
        let p = DVec2::new(1.0 + 0.3 * i + 0.1 * j, 2.0 - 0.05 * i + 0.25 * j);
        assert!((f.sample(p).unwrap() - u(p, 0.0)).length() < 1e-4, "{p}");
    }
    assert_eq!(f.sample(DVec2::new(1.0, 3.2)), None, "outside the sheared grid");
}

#[test]
fn netcdf_renders_from_a_scene_and_bad_files_say_why() {
    let dir = tempfile::tempdir().unwrap();
    let body = format!(
        "[field]\nfile = {:?}\nvectors = [\"uo\", \"vo\"]\n[render]\nmethod = \"lines\"\nsize = [96, 0]\n",
        data("ocean_nc4.nc").display().to_string()
    );
    let out = crate::common::render_scene_file(dir.path(), &body);
    assert!(out.exists());
    // Garbage and a truncated file: one line naming the file.
    let bytes = std::fs::read(data("ocean_nc4.nc")).unwrap();
    for (name, b) in [("cut.nc", &bytes[..bytes.len() / 2]), ("junk.nc", &b"CDF\x01 not really"[..])] {
        let p = dir.path().join(name);
        std::fs::write(&p, b).unwrap();
        let spec = FieldSpec::of_file(&p);
        let e = flowmc::field::spec::build(&spec).err().expect("refused").to_string();
        assert!(e.starts_with(&p.display().to_string()) && !e.contains('\n'), "{e}");
    }
}
