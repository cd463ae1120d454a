//! Placement on flows that are not textbook-clean (issue 12): a limit cycle
//! around an unstable focus, spiral sources and sinks of different
//! strengths, a Kármán vortex street in the lab and the co-moving frame,
//! next to the bundled scenes; measured with the placement report (crowded
//! share, gaps, tile-density CV).

use std::collections::BTreeMap;

use flowmc::field::{Analytic, Subtracted, VectorField};
use flowmc::scene::Subtract;
use flowmc::streamlines::report::{PlacementReport, of_streamlines};
use flowmc::streamlines::{LineKind, StreamlineParams, Streamlines, compute};
use glam::DVec2;

fn analytic(name: &str) -> Box<dyn VectorField> {
    Box::new(Analytic::new(name, &BTreeMap::new(), None).unwrap())
}

fn place(field: &dyn VectorField, d_sep: f64) -> (Streamlines, PlacementReport) {
    let params = StreamlineParams { d_sep, ..Default::default() };
    let lines = compute(field, &params);
    let critical: Vec<DVec2> = flowmc::topology::critical_points(field).iter().map(|c| c.pos).collect();
    let r = of_streamlines(&lines, d_sep * field.domain().width(), &critical);
    (lines, r)
}

/// Whether the closed polyline `pts` winds around `p`.
fn encloses(pts: &[DVec2], p: DVec2) -> bool {
    let mut inside = false;
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            inside = !inside;
        }
    }
    inside
}

fn closed(l: &flowmc::streamlines::Streamline) -> bool {
    l.points.len() > 2 && l.points.first() == l.points.last()
}

/// A hard-flow case: name, field, d_sep and two bounds (see below).
type Case = (&'static str, Box<dyn VectorField>, f64, f64, f64);

#[test]
fn hard_flows_are_not_crowded() {
    let street = || analytic("vortex_street");
    // (name, field, d_sep, the most crowded share of its separatrices, the
    // largest tile CV): the overall crowded share must meet the 0.5 %.
    let cases: Vec<Case> = vec![
        ("hopf", analytic("hopf"), 0.02, 0.02, 0.2),
        ("spiral_foci", analytic("spiral_foci"), 0.02, 0.02, 0.2),
        ("vortex_street (lab)", street(), 0.01, 0.02, 0.2),
        // Heteroclinic connections between its saddles: 1.11 % crowded when a
        // separatrix's start ignored every line near its saddle. Its tiles
        // hold few lines at this d_sep (VTK's tile CV here: 0.288).
        ("vortex_street (lab, d_sep 0.02)", street(), 0.02, 0.05, 0.25),
        ("vortex_street (co-moving)", Box::new(Subtracted::new(street(), Subtract::Mean).unwrap()), 0.01, 0.02, 0.2),
        ("center_saddle", analytic("center_saddle"), 0.025, 0.02, 0.2),
        ("source_sink", analytic("source_sink"), 0.02, 0.02, 0.2),
        ("cellular", analytic("cellular"), 0.02, 0.02, 0.2),
    ];
    let mut bad = Vec::new();
    for (name, field, d_sep, sep_bound, cv_bound) in &cases {
        let (_, r) = place(field.as_ref(), *d_sep);
        eprintln!("{name}: {r:?}");
        if r.crowded_share > 0.005 || r.separatrix_crowded_share > *sep_bound {
            bad.push(format!(
                "{name}: crowded {:.3} %, separatrices {:.3} %",
                100.0 * r.crowded_share,
                100.0 * r.separatrix_crowded_share
            ));
        }
        // Not the goal of 0.8 yet (see the issue note): no hole wider than a d_sep.
        if r.max_gap > 1.05 || r.mean_gap > 0.26 {
            bad.push(format!("{name}: gaps max {:.3}, mean {:.3}", r.max_gap, r.mean_gap));
        }
        if r.tile_cv > *cv_bound {
            bad.push(format!("{name}: tile CV {:.3}", r.tile_cv));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn separatrices_end_where_they_meet_placed_lines() {
    // Before the placement rule, the lab-frame street's separatrices wound
    // into its foci: 19 % of the line length, 81 % of it crowded.
    let (lines, r) = place(analytic("vortex_street").as_ref(), 0.01);
    assert!(r.separatrix_share < 0.1, "{r:?}");
    let d_sep = 0.01 * 4.0;
    for l in lines.lines.iter().filter(|l| l.kind == LineKind::Separatrix) {
        // Never dropped for being short, never unboundedly long.
        assert!(l.points.len() >= 2);
        assert!(l.length() < 200.0 * d_sep, "a separatrix of {} d_sep", l.length() / d_sep);
    }
}

#[test]
fn a_homoclinic_loop_still_closes_at_its_saddle() {
    // center_saddle: the saddle at (0.3, 0) has a homoclinic loop around the
    // center at (-0.3, 0); its separatrix returns to the saddle.
    let (lines, _) = place(analytic("center_saddle").as_ref(), 0.025);
    let saddle = DVec2::new(0.3, 0.0);
    let d_sep = 0.025 * 2.0;
    let loops: Vec<_> = lines
        .lines
        .iter()
        .filter(|l| l.kind == LineKind::Separatrix)
        .filter(|l| {
            (l.points[0] - saddle).length() < d_sep && (*l.points.last().unwrap() - saddle).length() < 2.0 * d_sep
        })
        .collect();
    assert!(!loops.is_empty(), "no separatrix returns to the saddle");
    assert!(loops.iter().any(|l| encloses(&[&l.points[..], &[l.points[0]]].concat(), DVec2::new(-0.3, 0.0))));
}

#[test]
fn the_co_moving_street_has_closed_orbits_around_its_vortices() {
    let field = Subtracted::new(analytic("vortex_street"), Subtract::Mean).unwrap();
    let (lines, _) = place(&field, 0.01);
    // Vortices at x = k (y = 0.1405) and k + 1/2 (y = -0.1405); those well
    // inside the domain [0, 4] x [-1, 1].
    let vortices: Vec<DVec2> = (1..4)
        .map(|k| DVec2::new(k as f64, 0.1405))
        .chain((0..4).map(|k| DVec2::new(k as f64 + 0.5, -0.1405)))
        .collect();
    for v in vortices {
        let around = lines.lines.iter().filter(|l| closed(l) && encloses(&l.points, v)).count();
        assert!(around >= 2, "{around} closed orbits around the vortex at {v}");
    }
    // A uniform flow minus itself is a zero field: refused.
    let uniform = flowmc::field::Expr::new("1", "0.5", flowmc::field::Domain::new(0.0, 0.0, 1.0, 1.0)).unwrap();
    let e = Subtracted::new(Box::new(uniform), Subtract::Mean).err().unwrap();
    assert!(e.contains("zero field"), "{e}");
}

#[test]
fn the_borromean_slice_shows_centers_and_saddles() {
    let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/borro_slice.toml");
    let job = flowmc::scene::load_scene(&scene, &Default::default()).unwrap();
    let field = flowmc::job::build_field_of(&job, job.field.as_ref().unwrap()).unwrap();
    // The slice is the z = 0.52 plane of [-π, π]³.
    let d = field.domain();
    assert!((d.xmin + std::f64::consts::PI).abs() < 1e-12 && (d.ymax - std::f64::consts::PI).abs() < 1e-12);
    use flowmc::topology::CriticalKind::*;
    let cps = flowmc::topology::critical_points(field.as_ref());
    let count = |k: &[flowmc::topology::CriticalKind]| cps.iter().filter(|c| k.contains(&c.kind)).count();
    let (centers, saddles) = (count(&[Center, SpiralSource, SpiralSink]), count(&[Saddle]));
    assert!(
        centers >= 4 && saddles >= 2,
        "{centers} centers/foci, {saddles} saddles: {:?}",
        cps.iter().map(|c| (c.kind, c.pos)).collect::<Vec<_>>()
    );
    // Where the two other rings cross the slice, (0, ±2.5) and (±1, 0),
    // there is a center or focus.
    for p in [DVec2::new(0.0, 2.5), DVec2::new(0.0, -2.5), DVec2::new(1.0, 0.0), DVec2::new(-1.0, 0.0)] {
        assert!(
            cps.iter().any(|c| matches!(c.kind, Center | SpiralSource | SpiralSink) && (c.pos - p).length() < 0.3),
            "no center near {p}"
        );
    }
    let (_, r) = place(field.as_ref(), job.streamlines.d_sep);
    eprintln!("borro_slice: {r:?}");
    assert!(r.crowded_share < 0.005, "{r:?}");
}

/// A tight spiral sink: near it a winding is shorter than the own-points
/// window (3·d_test of arclength). No regular line may come back within
/// d_test of itself after turning (chord < arc / 3), as it did when only
/// the window decided.
#[test]
fn lines_do_not_wind_into_a_tight_focus() {
    let mut bad = Vec::new();
    for (swirl, core) in [(2.0, "0.0001"), (4.0, "0.0001"), (8.0, "0.0004"), (1.0, "0.00001")] {
        let field = flowmc::field::Expr::new(
            &format!("(-x - {swirl}*y) / (x^2 + y^2 + {core})"),
            &format!("({swirl}*x - y) / (x^2 + y^2 + {core})"),
            flowmc::field::Domain::new(-1.0, -1.0, 1.0, 1.0),
        )
        .unwrap();
        for d_sep_frac in [0.02, 0.04] {
            let params = StreamlineParams { d_sep: d_sep_frac, separatrices: false, ..Default::default() };
            let lines = compute(&field, &params);
            let d_sep = d_sep_frac * 2.0;
            let d_test = 0.5 * d_sep;
            let mut worst: Option<(f64, f64)> = None;
            for l in lines.lines.iter().filter(|l| !closed(l)) {
                let mut s = vec![0.0];
                for w in l.points.windows(2) {
                    s.push(s.last().unwrap() + (w[1] - w[0]).length());
                }
                for i in 0..l.points.len() {
                    for j in i + 1..l.points.len() {
                        let (chord, arc) = ((l.points[j] - l.points[i]).length(), s[j] - s[i]);
                        if arc > 3.0 * d_sep / 5.0 && chord < arc / 3.0 && chord < 0.9 * d_test {
                            worst = Some(worst.map_or((chord, arc), |w| if chord < w.0 { (chord, arc) } else { w }));
                        }
                    }
                }
            }
            if let Some(w) = worst {
                bad.push(format!(
                    "swirl {swirl}, d_sep {d_sep_frac}: a line returns to {:.4} of itself after {:.4}",
                    w.0, w.1
                ));
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}
