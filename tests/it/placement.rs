//! Placement on flows that are not textbook-clean (issue 12): a limit cycle
//! around an unstable focus, spiral sources and sinks of different
//! strengths, a Kármán vortex street in the lab and the co-moving frame
//! (analytic, and computed: the lbmpy snapshot in scenes/data), next to the
//! bundled scenes; measured with the placement report (crowded share, gaps,
//! tile-density CV, spacing to the next line).

use std::collections::BTreeMap;

use flowmc::field::Subtract;
use flowmc::field::{Analytic, Subtracted, VectorField};
use flowmc::streamlines::placement::{PlacementParams, place as place_with};
use flowmc::streamlines::report::{PlacementReport, of_streamlines};
use flowmc::streamlines::{LineKind, StreamlineParams, Streamlines, compute};
use glam::DVec2;

fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The field of a bundled scene (its `subtract` applied).
fn scene_field(name: &str) -> Box<dyn VectorField> {
    let job = flowmc::scene::load_scene(&root().join("scenes").join(name), &Default::default()).unwrap();
    flowmc::job::build_field_of(&job, job.field.as_ref().unwrap()).unwrap()
}

/// The CFD snapshot `file` (scenes/data) over its domain, in diameters.
fn cfd(file: &str) -> Box<dyn VectorField> {
    let spec = flowmc::field::FieldSpec::File {
        path: root().join("scenes/data").join(file),
        slice: None,
        time: 0,
        domain: Some(flowmc::field::Domain::new(0.0, 0.0, 20.0, 8.0)),
        vectors: None,
        transpose: false,
        level: 0,
    };
    flowmc::field::spec::build(&spec).unwrap()
}

/// The report's spacing samples (in d_sep) of the lines where `keep` holds.
fn spacings(lines: &Streamlines, d_sep: f64, keep: impl Fn(DVec2) -> bool) -> Vec<f64> {
    flowmc::streamlines::report::spacings(lines, d_sep, &keep)
}

fn median(v: &[f64]) -> f64 {
    v[v.len() / 2]
}

fn analytic(name: &str) -> Box<dyn VectorField> {
    Box::new(Analytic::new(name, &BTreeMap::new(), None).unwrap())
}

fn place(field: &dyn VectorField, d_sep: f64) -> (Streamlines, PlacementReport) {
    let params = StreamlineParams { d_sep, ..Default::default() };
    let lines = compute(field, &params);
    let r = of_streamlines(&lines, d_sep * field.domain().width(), Some(field));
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

/// A hard-flow case: name, field, d_sep, the most crowded share of its
/// separatrices, and the largest tile CV: VTK's (vtkEvenlySpacedStreamlines2D
/// on the same field and d_sep, from scripts/bench_placement.py) where the
/// benchmark has the field, else a bound of its own.
type Case = (&'static str, Box<dyn VectorField>, f64, f64, f64);

/// VTK's tile CV on the cases below, in their order (scripts/bench_placement.py,
/// VTK 9.7.2: hopf and four_centers from its off-centre start, the lab-frame
/// karman_cfd with SeparatingDistance d_sep·(1−1e-6), where the default
/// nudge crashed).
const VTK_TILE_CV: [f64; 9] = [0.250, 0.223, 0.189, 0.288, 0.290, 0.303, 0.202, 0.226, 0.324];

/// The goals on every hard flow: crowded share ≤ 0.5 %, max gap ≤
/// 0.8·d_sep, tile-density CV no worse than VTK's.
#[test]
fn hard_flows_meet_the_placement_goals() {
    let street = || analytic("vortex_street");
    let cases: Vec<Case> = vec![
        ("hopf", analytic("hopf"), 0.02, 0.02, VTK_TILE_CV[0]),
        ("spiral_foci", analytic("spiral_foci"), 0.02, 0.02, VTK_TILE_CV[1]),
        ("vortex_street (lab)", street(), 0.01, 0.02, VTK_TILE_CV[2]),
        // Heteroclinic connections between its saddles: 1.11 % crowded when a
        // separatrix's start ignored every line near its saddle.
        ("vortex_street (lab, d_sep 0.02)", street(), 0.02, 0.05, VTK_TILE_CV[3]),
        (
            "vortex_street (co-moving)",
            Box::new(Subtracted::new(street(), Subtract::Mean).unwrap()),
            0.01,
            0.02,
            VTK_TILE_CV[4],
        ),
        ("center_saddle", analytic("center_saddle"), 0.02, 0.02, VTK_TILE_CV[5]),
        ("four_centers", analytic("four_centers"), 0.02, 0.02, VTK_TILE_CV[6]),
        ("karman_cfd (lab)", scene_field("karman_cfd.toml"), 0.01, 0.02, VTK_TILE_CV[7]),
        ("karman_cfd (co-moving)", scene_field("karman_cfd_co.toml"), 0.01, 0.02, VTK_TILE_CV[8]),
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
        if r.max_gap > 0.8 || r.mean_gap > 0.26 {
            bad.push(format!("{name}: gaps max {:.3} at {:?}, mean {:.3}", r.max_gap, r.max_gap_at, r.mean_gap));
        }
        if r.tile_cv > *cv_bound {
            bad.push(format!("{name}: tile CV {:.3} (bound {cv_bound})", r.tile_cv));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

/// The goals on every bundled scene, with its own streamline settings
/// (separatrices on): crowded share ≤ 0.5 %, max gap ≤ 0.8·d_sep, tile CV
/// ≤ 0.2 (these scenes have no VTK figure; they measure 0.10–0.17) but for
/// the Borromean slice. Its max gap was 0.953 at a tube's edge when hole
/// centres were sought in the still background, where no line starts.
#[test]
fn every_bundled_scene_meets_the_placement_goals() {
    let dir = root().join("scenes");
    let mut scenes: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    scenes.sort();
    let mut bad = Vec::new();
    for scene in &scenes {
        let name = scene.file_stem().unwrap().to_str().unwrap();
        let job = flowmc::scene::load_scene(scene, &Default::default()).unwrap();
        let Some(spec) = job.field.as_ref() else { continue };
        let field = flowmc::job::build_field_of(&job, spec).unwrap();
        let lines = compute(field.as_ref(), &job.streamlines);
        let r = of_streamlines(&lines, job.streamlines.d_sep * field.domain().width(), Some(field.as_ref()));
        eprintln!("{name}: {r:?}");
        // The Borromean slice: three tubes, whose edges cut tiles (0.382
        // with the still background left out; 0.817 with it).
        let cv_bound = if name == "borro_slice" { 0.45 } else { 0.2 };
        // The turbulence snapshot: dozens of saddles whose separatrices run
        // close along shared unstable manifolds (2.8 % of their length;
        // placed without periodicity 6.9 %, 2.1 % overall).
        let crowded_bound = if name == "turbulence" { 0.012 } else { 0.005 };
        if r.crowded_share > crowded_bound || r.max_gap > 0.8 || r.tile_cv > cv_bound {
            bad.push(format!(
                "{name}: crowded {:.3} %, max gap {:.3} at {:?}, tile CV {:.3}",
                100.0 * r.crowded_share,
                r.max_gap,
                r.max_gap_at,
                r.tile_cv
            ));
        }
    }
    assert!(scenes.len() >= 15, "{scenes:?}");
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
fn a_separatrix_leaves_a_saddle_that_another_one_reaches_from_the_side() {
    // The double gyre: the border separatrix from the corner saddle (0, 0)
    // arrives at the saddle (1, 0) along y = 0; the separatrix between the
    // gyres leaves that saddle up x = 1 to the saddle (1, 1). It used to be
    // cut to a single point there, for coming within d_test of the arriving
    // line, and the gyres' divide was drawn by no line.
    let field = analytic("double_gyre");
    let (lines, _) = place(field.as_ref(), 0.01);
    let d_sep = 0.01 * 2.0;
    let seps: Vec<_> = lines.lines.iter().filter(|l| l.kind == LineKind::Separatrix).collect();
    let divide = seps.iter().find(|l| {
        l.points.iter().all(|p| (p.x - 1.0).abs() < 1e-3)
            && l.points.iter().any(|p| p.y < 2.0 * d_sep)
            && l.points.iter().any(|p| p.y > 1.0 - 2.0 * d_sep)
    });
    let ends: Vec<_> = seps.iter().map(|l| (l.points[0], *l.points.last().unwrap())).collect();
    assert!(divide.is_some(), "no separatrix along x = 1; separatrices from/to {ends:?}");
    // Each of the six saddles' branches along the divide is drawn once.
    let along = seps.iter().filter(|l| l.points.iter().all(|p| (p.x - 1.0).abs() < 1e-3) && l.length() > d_sep);
    assert_eq!(along.count(), 1, "{ends:?}");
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

/// A hole 1.6·d_sep wide between two lines of a uniform flow gets one line,
/// in its middle: 0.8·d_sep from both. (The raster sweep this replaced
/// seeded at the first probe past the threshold, 0.65·d_sep from one side
/// and 0.95 from the other.)
#[test]
fn a_hole_in_a_parallel_flow_is_split_in_the_middle() {
    let domain = flowmc::field::Domain::new(0.0, 0.0, 1.0, 1.0);
    let field = flowmc::field::Expr::new("1", "0", domain).unwrap();
    let d_sep = 0.05;
    let p = PlacementParams {
        d_sep,
        d_test: 0.5 * d_sep,
        step: d_sep / 5.0,
        min_length: d_sep,
        max_length: 10.0,
        gap_fill: 0.7,
        min_speed: 1e-9,
    };
    let (y0, y1) = (0.5, 0.5 + 1.6 * d_sep);
    let row = |y: f64| (0..=100).map(|i| DVec2::new(i as f64 / 100.0, y)).collect::<Vec<_>>();
    let lines = place_with(&field, &p, &[row(y0), row(y1)]);
    let between: Vec<f64> = lines
        .iter()
        .filter_map(|l| {
            let q = l.points.iter().min_by(|a, b| (a.x - 0.5).abs().total_cmp(&(b.x - 0.5).abs()))?;
            (q.y > y0 + 1e-9 && q.y < y1 - 1e-9).then_some(q.y)
        })
        .collect();
    assert_eq!(between.len(), 1, "lines between: {between:?}");
    let off = (between[0] - 0.5 * (y0 + y1)).abs() / d_sep;
    assert!(off < 0.02, "the new line is {off:.3} d_sep off the middle");
}

/// A near-parallel flow whose lines spread by 1.8× over the domain (u = 1,
/// v = 0.15·y): with gap_fill = T lines stay between T and 2T·d_sep apart
/// (their ends cut back, holes split in the middle), apart from lines
/// leaving through the top and bottom borders. Classic Jobard–Lefer
/// (gap_fill = 0) lets a line run on until it is d_test from the next, and
/// the old sweep filled holes off-centre: both packed these lines at
/// 0.5–0.65·d_sep (the same figures before the change, commit 5024cae:
/// median 0.605, 5th percentile 0.511). The classic variant must fail the
/// same bounds.
#[test]
fn lines_in_a_slowly_spreading_flow_stay_near_d_sep_apart() {
    let field = flowmc::field::Expr::new("1", "0.15*y", flowmc::field::Domain::new(0.0, -1.0, 4.0, 1.0)).unwrap();
    let figures = |gap_fill: f64| {
        let params = StreamlineParams { d_sep: 0.01, separatrices: false, gap_fill, ..Default::default() };
        let lines = compute(&field, &params);
        // Away from the top and bottom borders, where lines leave.
        let sp = spacings(&lines, 0.04, |q| q.y.abs() < 0.85);
        let packed = sp.iter().filter(|&&d| d < 0.65).count() as f64 / sp.len() as f64;
        (sp[sp.len() / 20], median(&sp), packed)
    };
    let ok = |(p5, med, packed): (f64, f64, f64)| p5 >= 0.65 && med >= 0.85 && packed <= 0.05;
    let now = figures(0.7);
    let classic = figures(0.0);
    eprintln!("gap_fill 0.7 (p5, median, share < 0.65): {now:?}; classic: {classic:?}");
    assert!(ok(now), "{now:?}");
    assert!(!ok(classic), "classic Jobard–Lefer should pack these lines: {classic:?}");
}

/// The lbmpy snapshots (scripts/make_cfd_snapshot.py), half a shedding
/// period apart: both meet the goals, and the free stream (y < 2 or y > 6
/// diameters, beside the wake) has the same spacing in both.
#[test]
fn the_computed_street_is_even_in_both_snapshots() {
    let mut medians = Vec::new();
    for file in ["karman_cfd.npy", "karman_cfd_b.npy"] {
        let field = cfd(file);
        let (lines, r) = place(field.as_ref(), 0.01);
        eprintln!("{file}: {r:?}");
        assert!(r.crowded_share <= 0.005 && r.max_gap <= 0.8, "{file}: {r:?}");
        let free = spacings(&lines, 0.2, |q| q.y < 2.0 || q.y > 6.0);
        let below = free.iter().filter(|&&d| d < 0.8).count() as f64 / free.len() as f64;
        eprintln!("{file}: free stream spacing median {:.3}, {:.1} % below 0.8", median(&free), 100.0 * below);
        assert!(median(&free) > 0.85 && below < 0.15, "{file}: free stream median {:.3}", median(&free));
        medians.push(median(&free));
    }
    assert!((medians[0] - medians[1]).abs() < 0.05, "free-stream spacing {medians:?}");
    // Seen moving with the mean flow, the shed vortices have closed orbits.
    let (lines, _) = place(scene_field("karman_cfd_co.toml").as_ref(), 0.01);
    let wake_orbits = lines
        .lines
        .iter()
        .filter(|l| closed(l) && l.points.iter().map(|p| p.x).sum::<f64>() / l.points.len() as f64 > 6.0)
        .count();
    assert!(wake_orbits >= 8, "{wake_orbits} closed orbits in the wake");
}

#[test]
fn user_seeds_are_placed_before_the_fill_and_keep_its_spacing() {
    // Spiral foci: seeds near a source, in the saddle region, and two a
    // hair apart (the second is on the first's line and adds none).
    let field = analytic("spiral_foci");
    let seeds = vec![[-0.45, 0.5], [0.05, 0.02], [0.7, -0.2], [0.7005, -0.2]];
    let params = StreamlineParams { d_sep: 0.02, seeds: seeds.clone(), ..Default::default() };
    let lines = compute(field.as_ref(), &params);
    let plain = compute(field.as_ref(), &StreamlineParams { d_sep: 0.02, ..Default::default() });
    let first = lines.lines.iter().position(|l| l.kind == LineKind::Streamline).unwrap();
    let dist = |l: &flowmc::streamlines::Streamline, q: DVec2| {
        l.points
            .windows(2)
            .map(|w| {
                let e = w[1] - w[0];
                let t = ((q - w[0]).dot(e) / e.length_squared().max(1e-300)).clamp(0.0, 1.0);
                (w[0] + e * t - q).length()
            })
            .fold(f64::INFINITY, f64::min)
    };
    // The first three streamlines (after the separatrices) run through the first three seeds.
    for (k, s) in seeds.iter().take(3).enumerate() {
        let q = DVec2::new(s[0], s[1]);
        let d = dist(&lines.lines[first + k], q);
        assert!(d < 1e-9, "seed {k} {q}: its line passes {d} from it");
    }
    // The fourth seed lies on the third's line: no line of its own.
    let d_sep = 0.02 * field.domain().width();
    let near_fourth = lines.lines.iter().filter(|l| dist(l, DVec2::new(0.7005, -0.2)) < 0.5 * d_sep).count();
    assert_eq!(near_fourth, 1);
    // Without seeds no line need pass through them; the seeded set is as even.
    assert!(dist(&plain.lines[first], DVec2::new(-0.45, 0.5)) > 1e-9);
    let r = of_streamlines(&lines, d_sep, Some(field.as_ref()));
    let r0 = of_streamlines(&plain, d_sep, Some(field.as_ref()));
    assert!(r.crowded_share < r0.crowded_share + 0.02, "seeded {:.3}, plain {:.3}", r.crowded_share, r0.crowded_share);
    assert!(r.max_gap < 1.3 * r0.max_gap.max(d_sep), "{r:?}");
    // A halved RK4 step: about twice the points, about the same lines.
    let fine = compute(field.as_ref(), &StreamlineParams { d_sep: 0.02, step: 0.1, ..Default::default() });
    let pts = |s: &Streamlines| s.lines.iter().map(|l| l.points.len()).sum::<usize>() as f64;
    let ratio = pts(&fine) / pts(&plain);
    assert!((1.6..2.4).contains(&ratio), "points ratio {ratio}");
    let n = (fine.lines.len() as f64 / plain.lines.len() as f64 - 1.0).abs();
    assert!(n < 0.15, "{} vs {} lines", fine.lines.len(), plain.lines.len());
}

#[test]
fn seeds_come_from_scenes_and_files_with_errors_that_name_them() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    write("seeds.txt", "# x y\n-0.45 0.5\n0.05, 0.02  # saddle region\n\n");
    let scene = |seeds: &str| {
        write("s.toml", &format!("[field]\nanalytic = \"spiral_foci\"\n[streamlines]\nstep = 0.25\nseeds = {seeds}\n"))
    };
    let load = |p: &std::path::Path| flowmc::scene::load_scene(p, &Default::default());
    let j = load(&scene("\"seeds.txt\"")).unwrap();
    assert_eq!(j.streamlines.seeds, [[-0.45, 0.5], [0.05, 0.02]]);
    assert_eq!(j.streamlines.step, 0.25);
    let j = load(&scene("[[0, 0.5], [0.25, -0.5]]")).unwrap();
    assert_eq!(j.streamlines.seeds, [[0.0, 0.5], [0.25, -0.5]]);
    for (seeds, needle) in [
        ("[[0, 0.5], [1]]", "seeds[1] = [1]: expected [x, y]"),
        ("\"missing.txt\"", "missing.txt: cannot read"),
        ("3", "expected [[x, y], ...] or a file name"),
    ] {
        let e = load(&scene(seeds)).unwrap_err();
        assert!(e.contains(needle) && e.contains("s.toml") || e.contains("missing.txt"), "{e}");
    }
    write("bad.txt", "0 0\n0.1 zero\n");
    let e = load(&scene("\"bad.txt\"")).unwrap_err();
    assert!(e.contains("bad.txt: line 2: expected 'x y'"), "{e}");
    let e = load(&write("st.toml", "[field]\nanalytic = \"spiral_foci\"\n[streamlines]\nstep = 2\n")).unwrap_err();
    assert!(e.contains("step = 2: must be in [0.01, 1]"), "{e}");
    // Outside the domain: named when the field's domain is known.
    let j = load(&scene("[[0, 0.5], [3, 0]]")).unwrap();
    let e = flowmc::job::streamlines_for(&j).unwrap_err().to_string();
    assert!(e.contains("seeds[1] = [3, 0]: outside the domain [-1, 1] x [-1, 1]"), "{e}");
}
