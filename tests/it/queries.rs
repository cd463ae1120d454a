//! GPU geometry queries (glsl/queries.glsl) on both backends against the CPU
//! references of src/reference/queries.rs: nearest closed segment at a walk
//! height (capped and uncapped, plain and with mirrored image borders),
//! closest-hit and any-hit rays through the path tracer's strips (against
//! brute force over their triangles); the height semantics; degenerate
//! input. All with the validation layer on (tests/it/common).

use crate::common;

use common::Gpu;
use flowmc::field::Domain;
use flowmc::geometry::strips::StripMesh;
use flowmc::gpu::queries::{SegmentScene, query_segments};
use flowmc::gpu::shared::Segment;
use flowmc::gpu::{Backend, BackendRequest};
use flowmc::reference::queries as reference;
use flowmc::render::pathtrace::{PtSettings, StripScene, query_strips, strip_mesh};
use flowmc::rng::rand4;
use flowmc::streamlines::{LineKind, Streamline, Streamlines};
use glam::DVec2;

fn soup(n: usize, seed: u32) -> Vec<Segment> {
    (0..n as u32)
        .map(|i| {
            let r = rand4(seed, i, 0, 0);
            let s = rand4(seed, i, 1, 0);
            let (ax, ay) = (r[0], r[1]);
            let len = 0.02 * s[2];
            let ang = s[3] * std::f32::consts::TAU;
            // Every 50th segment has zero length; fades: a quarter fully closed.
            let len = if i % 50 == 0 { 0.0 } else { len };
            let (fa, fb) = if i % 4 == 0 { (1.0, 1.0) } else { (r[2], r[3]) };
            // Inside the unit square, as streamlines are inside their domain.
            let (bx, by) = ((ax + len * ang.cos()).clamp(0.0, 1.0), (ay + len * ang.sin()).clamp(0.0, 1.0));
            Segment { ax, ay, bx, by, fade_a: fa, fade_b: fb, line: i / 10, id: 0 }
        })
        .collect()
}

fn points(n: usize, seed: u32) -> Vec<[f32; 3]> {
    (0..n as u32)
        .map(|i| {
            let r = rand4(seed, i, 7, 0);
            [-0.05 + 1.1 * r[0], -0.05 + 1.1 * r[1], r[2]]
        })
        .collect()
}

/// Compares GPU answers with the reference; returns the fraction that agree
/// on the segment (ties, equal distance to two segments, count as agreeing).
fn check_segments(
    segs: &[Segment],
    qs: &[[f32; 3]],
    cap: Option<f64>,
    gpu: &[flowmc::gpu::queries::SegmentAnswer],
    what: &str,
    mirrored: Option<[f64; 4]>,
) {
    let mut mismatched = 0;
    for (k, (q, g)) in qs.iter().zip(gpu).enumerate() {
        let p = [q[0] as f64, q[1] as f64];
        let want = match mirrored {
            Some(d) => reference::nearest_segment_mirrored(segs, p, q[2], cap, d),
            None => reference::nearest_segment(segs, p, q[2], cap),
        };
        match (want, g.segment) {
            (None, None) => {}
            (Some(w), Some(s)) => {
                let tol = 1e-5 * w.distance.max(1e-2);
                assert!(
                    (g.distance as f64 - w.distance).abs() <= tol,
                    "{what}: query {k} at {p:?} h {}: gpu {} ref {}",
                    q[2],
                    g.distance,
                    w.distance
                );
                if s != w.segment {
                    // A tie: the GPU's segment must be as close.
                    let d =
                        reference::segment_distance(&segs[s as usize], p, q[2]).map(|x| x.0).unwrap_or(f64::INFINITY);
                    if (d - w.distance).abs() > tol {
                        mismatched += 1;
                    }
                } else if w.distance > 1e-4
                    // Outside the domain a segment on the border is as far from p as from
                    // its mirror image, seen from opposite sides: a tie with no right side.
                    && mirrored.is_none_or(|d| p[0] > d[0] && p[0] < d[2] && p[1] > d[1] && p[1] < d[3])
                {
                    assert_eq!(
                        g.left,
                        w.left,
                        "{what}: query {k} side at {p:?} h {} dist {} seg {s} plain {:?}",
                        q[2],
                        w.distance,
                        reference::nearest_segment(segs, p, q[2], cap)
                    );
                }
            }
            (Some(w), None) => {
                // Only allowed at the cap boundary itself.
                assert!(
                    cap.is_some_and(|c| (w.distance - c).abs() < 1e-5),
                    "{what}: query {k} missed a hit at {}",
                    w.distance
                );
            }
            (None, Some(s)) => {
                assert!(
                    cap.is_some_and(|c| (g.distance as f64 - c).abs() < 1e-5),
                    "{what}: query {k} found {s} where the reference found none"
                );
            }
        }
    }
    assert!(mismatched * 10_000 <= qs.len(), "{what}: {mismatched} of {} disagree", qs.len());
}

#[test]
fn segment_queries_match_brute_force_on_both_backends() {
    for (req, backend) in [(BackendRequest::Bvh, Backend::Bvh), (BackendRequest::Rq, Backend::Rq)] {
        let gpu = Gpu::new(req);
        let ctx = gpu.ctx();
        for n in [1_000usize, 10_000] {
            let segs = soup(n, n as u32);
            let qs = points(4_000, 3);
            let cap = 0.05f32;
            let scene = SegmentScene::new(ctx, &segs, cap).unwrap();
            let (got, _) = query_segments(ctx, &scene, &qs, cap, None).unwrap();
            check_segments(&segs, &qs, Some(cap as f64), &got, &format!("{backend} n={n} capped"), None);
            let domain = [0.0f32, 0.0, 1.0, 1.0];
            let (got, _) = query_segments(ctx, &scene, &qs, cap, Some(domain)).unwrap();
            check_segments(
                &segs,
                &qs,
                Some(cap as f64),
                &got,
                &format!("{backend} n={n} mirrored"),
                Some([0.0, 0.0, 1.0, 1.0]),
            );
            if backend == Backend::Bvh {
                let (got, _) = query_segments(ctx, &scene, &qs, 0.0, None).unwrap();
                check_segments(&segs, &qs, None, &got, &format!("bvh n={n} uncapped"), None);
                // Caps below the scene radius start at the entry grid, above
                // it at the root.
                for other in [0.02f32, 0.08] {
                    let (got, _) = query_segments(ctx, &scene, &qs, other, None).unwrap();
                    check_segments(&segs, &qs, Some(other as f64), &got, &format!("bvh n={n} cap {other}"), None);
                }
            }
        }
    }
}

#[test]
fn cell_lists_answer_like_brute_force() {
    // A small entry radius gives short cell lists, which the bvh backend
    // then searches instead of the entry subtrees; caps below, at and above
    // the entry radius, and none.
    let gpu = Gpu::new(BackendRequest::Bvh);
    let ctx = gpu.ctx();
    let segs = soup(10_000, 17);
    let qs = points(4_000, 9);
    let grays: Vec<flowmc::gpu::shared::LineGray> =
        (0..1000).map(|_| flowmc::gpu::shared::LineGray { left: 0.0, right: 1.0 }).collect();
    let entry = 0.004f32;
    let scene = SegmentScene::with_grays(ctx, &segs, &grays, 0.05, entry).unwrap();
    assert!(scene.cell_lists, "short lists are used");
    for cap in [0.002f32, entry, 0.02, 0.05] {
        let (got, _) = query_segments(ctx, &scene, &qs, cap, None).unwrap();
        check_segments(&segs, &qs, Some(cap as f64), &got, &format!("cell lists, cap {cap}"), None);
    }
    let (got, _) = query_segments(ctx, &scene, &qs, 0.0, None).unwrap();
    check_segments(&segs, &qs, None, &got, "cell lists, uncapped", None);
    // The scene radius itself gives long lists here: the entry subtrees.
    let coarse = SegmentScene::with_grays(ctx, &segs, &grays, 0.05, 0.05).unwrap();
    assert!(!coarse.cell_lists, "long lists are not used");
}

#[test]
fn large_soup_matches_the_cpu_bvh_reference() {
    // 100k segments: brute force is too slow here, so the reference is the CPU
    // traversal (itself tested against brute force in src/reference).
    let gpu = Gpu::new(BackendRequest::Bvh);
    let segs = soup(100_000, 11);
    let qs = points(5_000, 5);
    // A capsule radius of a few segment spacings, as WoS uses: the entry
    // grid then has about 2 cells per segment.
    let radius = 0.01f32;
    let scene = SegmentScene::new(gpu.ctx(), &segs, radius).unwrap();
    let boxes = flowmc::bvh::segment_boxes(&segs, 0.0);
    let bvh = flowmc::bvh::build(&boxes, 4);
    for cap in [None, Some(radius)] {
        let (got, _) = query_segments(gpu.ctx(), &scene, &qs, cap.unwrap_or(0.0), None).unwrap();
        let (mut found, mut same, mut tied) = (0, 0, 0);
        for (k, (q, g)) in qs.iter().zip(&got).enumerate() {
            let want =
                reference::bvh_nearest_segment(&bvh, &segs, [q[0] as f64, q[1] as f64], q[2], cap.map(f64::from));
            match (want, g.segment) {
                (Some(w), Some(id)) => {
                    found += 1;
                    assert!(
                        (g.distance as f64 - w.distance).abs() <= 1e-5 * w.distance.max(1e-2),
                        "cap {cap:?}, query {k}: {} vs {}",
                        g.distance,
                        w.distance
                    );
                    // The same segment and side, unless another is as near
                    // (a tie within f32 rounding: then its side is its own).
                    let p = [q[0] as f64, q[1] as f64];
                    if id != w.segment {
                        let other = reference::segment_distance(&segs[id as usize], p, q[2]);
                        let d = other.expect("the GPU's segment is closed at h").0;
                        assert!(
                            (d - w.distance).abs() <= 1e-6,
                            "cap {cap:?}, query {k}: segment {id} vs {}",
                            w.segment
                        );
                        tied += 1;
                    } else {
                        assert_eq!(g.left, w.left, "cap {cap:?}, query {k}: side of segment {id}");
                        same += 1;
                    }
                    assert_eq!(g.line, Some(segs[id as usize].line), "cap {cap:?}, query {k}: line of segment {id}");
                }
                (None, None) => assert!(cap.is_some(), "uncapped query {k} found nothing"),
                (w, s) => panic!("cap {cap:?}, query {k}: reference {w:?}, GPU {s:?} at {}", g.distance),
            }
        }
        assert!(found > qs.len() / 2, "cap {cap:?}: only {found} found");
        assert!(tied * 100 <= found, "cap {cap:?}: {tied} ties of {found} (same segment: {same})");
    }
}

#[test]
fn height_semantics_open_and_close_the_right_sub_segment() {
    // One segment along y = 0.5 from x = 0.2 to 0.8 whose fade ramps 0 -> 1:
    // at height h it exists for x in [0.2 + 0.6 h, 0.8].
    let seg = Segment { ax: 0.2, ay: 0.5, bx: 0.8, by: 0.5, fade_a: 0.0, fade_b: 1.0, line: 0, id: 0 };
    for req in [BackendRequest::Bvh, BackendRequest::Rq] {
        let gpu = Gpu::new(req);
        let scene = SegmentScene::new(gpu.ctx(), &[seg], 0.5).unwrap();
        let qs = [[0.3, 0.6, 0.5], [0.3, 0.6, 0.0], [0.6, 0.4, 0.25], [0.5, 0.7, 1.0], [0.79, 0.5, 0.999]];
        let (got, _) = query_segments(gpu.ctx(), &scene, &qs, 0.5, None).unwrap();
        let close = |a: f32, b: f64| (a as f64 - b).abs() < 1e-6;
        // h = 0.5: the closed part starts at x = 0.5.
        assert!(close(got[0].distance, (0.04f64 + 0.01).sqrt()) && got[0].left, "{:?}", got[0]);
        // h = 0: f > 0 everywhere except the very start.
        assert!(close(got[1].distance, 0.1), "{:?}", got[1]);
        // Below the line, right side.
        assert!(close(got[2].distance, 0.1) && !got[2].left, "{:?}", got[2]);
        // h = 1: invisible.
        assert_eq!(got[3].segment, None);
        // h just below 1: only the tip x in [0.7994, 0.8] exists.
        assert!(close(got[4].distance, (0.2 + 0.6 * 0.999) - 0.79), "{:?}", got[4]);
    }
}

#[test]
fn degenerate_segment_input_is_handled() {
    for req in [BackendRequest::Bvh, BackendRequest::Rq] {
        let gpu = Gpu::new(req);
        let ctx = gpu.ctx();
        // Empty set: nothing is found.
        let empty = SegmentScene::new(ctx, &[], 0.1).unwrap();
        let (got, _) = query_segments(ctx, &empty, &[[0.5, 0.5, 0.0]], 0.1, None).unwrap();
        assert_eq!(got[0].segment, None);
        // Collinear, overlapping and zero-length segments.
        let s = |ax, bx| Segment { ax, ay: 0.5, bx, by: 0.5, fade_a: 1.0, fade_b: 1.0, line: 0, id: 0 };
        let segs = [s(0.1, 0.3), s(0.2, 0.4), s(0.4, 0.4), s(0.3, 0.3)];
        let scene = SegmentScene::new(ctx, &segs, 0.2).unwrap();
        let (got, _) = query_segments(ctx, &scene, &[[0.4, 0.6, 0.0], [0.25, 0.5, 0.0]], 0.2, None).unwrap();
        assert!((got[0].distance - 0.1).abs() < 1e-6);
        assert!(got[1].distance.abs() < 1e-6, "a point on a segment is at distance 0");
        // Non-finite query points find nothing, capped or not, and never
        // read outside the scene (the bvh entry grid guards its index).
        let odd = [
            [f32::NAN, 0.5, 0.5],
            [0.5, f32::INFINITY, 0.5],
            [-1e30, 1e30, 0.5],
            [0.3, 0.5, f32::NAN],
            [-1e4, 1e4, 0.5],
        ];
        // A NaN height closes nothing.
        let (got, _) = query_segments(ctx, &scene, &odd, 0.2, None).unwrap();
        assert!(got.iter().all(|a| a.segment.is_none() && a.line.is_none()), "capped: {got:?}");
        if req == BackendRequest::Bvh {
            // Uncapped (up to 1e19): a far point finds its nearest segment;
            // non-finite ones, one beyond 1e19 and a NaN height find nothing.
            let (got, _) = query_segments(ctx, &scene, &odd, 0.0, None).unwrap();
            assert_eq!(got[4].segment, Some(0), "uncapped far point: {got:?}");
            for k in [0, 1, 2, 3] {
                assert_eq!(got[k].segment, None, "uncapped query {k}: {got:?}");
            }
        }
        // NaN coordinates are refused before anything reaches the GPU.
        let bad = [Segment { ax: f32::NAN, ..segs[0] }];
        let e = SegmentScene::new(ctx, &bad, 0.1).err().expect("refused").to_string();
        assert!(e.contains("segment 0"), "{e}");
    }
}

/// Wavy lines across [-1,1]² at heights 0.02–0.1 (as pt maps them), with
/// faded ends (the strips narrow to zero width there) and a second family
/// crossing the first: the path tracer's strips.
fn strip_lines() -> Streamlines {
    let mut lines = Vec::new();
    for k in 0..16 {
        let crossing = k % 2 == 1;
        let c = -0.9 + 1.8 * (k / 2) as f64 / 7.0;
        let points: Vec<DVec2> = (0..=60)
            .map(|i| {
                let s = -0.95 + 1.9 * i as f64 / 60.0;
                let w = c + 0.08 * (4.0 * s + k as f64).sin();
                if crossing { DVec2::new(w, s) } else { DVec2::new(s, w) }
            })
            .collect();
        let n = points.len();
        let fade = (0..n).map(|i| flowmc::streamlines::fading::fade(i.min(n - 1 - i) as f64 / 10.0)).collect();
        let height = 0.02 + 0.08 * rand4(8, k, 0, 0)[0] as f64;
        lines.push(Streamline { points, fade, g_left: 0.0, g_right: 1.0, height, kind: LineKind::Streamline });
    }
    Streamlines { domain: Domain { xmin: -1.0, xmax: 1.0, ymin: -1.0, ymax: 1.0 }, lines, periodic: [false, false] }
}

/// Rays `(origin, tmin, direction, tmax)` as pt traces them: straight down
/// from above (the camera), from the ground or a strip's height up towards
/// a light above, and nearly level through the slab (the walls).
fn strip_rays(n: usize, seed: u32) -> Vec<[f32; 8]> {
    (0..n as u32)
        .map(|i| {
            let a = rand4(seed, i, 0, 9);
            let b = rand4(seed, i, 1, 9);
            let (o, target) = match i % 3 {
                0 => ([2.0 * a[0] - 1.0, 2.0 * a[1] - 1.0, 1.0], [2.0 * a[0] - 1.0, 2.0 * a[1] - 1.0, -1.0]),
                1 => ([2.0 * a[0] - 1.0, 2.0 * a[1] - 1.0, 0.1 * a[2]], [2.6 * b[0] - 1.3, 2.6 * b[1] - 1.3, 1.0]),
                _ => {
                    ([2.0 * a[0] - 1.0, 2.0 * a[1] - 1.0, 0.1 * a[2]], [2.0 * b[0] - 1.0, 2.0 * b[1] - 1.0, 0.1 * b[2]])
                }
            };
            let d = [target[0] - o[0], target[1] - o[1], target[2] - o[2]];
            let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            [o[0], o[1], o[2], 1e-5, d[0] / l, d[1] / l, d[2] / l, 10.0]
        })
        .collect()
}

#[test]
fn strip_rays_match_brute_force_triangles_on_both_backends() {
    let lines = strip_lines();
    let mesh = strip_mesh(&lines, &PtSettings::default(), 0.12);
    let soup = mesh.triangle_soup();
    let normals = mesh.unit_normals();
    let rs = strip_rays(6_000, 4);
    for req in [BackendRequest::Bvh, BackendRequest::Rq] {
        let gpu = Gpu::new(req);
        let scene = StripScene::new(gpu.ctx(), &mesh).unwrap();
        let (hits, _) = query_strips(gpu.ctx(), &scene, &rs, false).unwrap();
        let (shadow, _) = query_strips(gpu.ctx(), &scene, &rs, true).unwrap();
        let (mut disagree, mut hits_seen, mut walls) = (0, 0, 0);
        for (k, r) in rs.iter().enumerate() {
            let o = [r[0] as f64, r[1] as f64, r[2] as f64];
            let d = [r[4] as f64, r[5] as f64, r[6] as f64];
            let want = reference::closest_hit(&soup, o, d, r[3] as f64, r[7] as f64);
            let any = reference::any_hit(&soup, o, d, r[3] as f64, r[7] as f64);
            let g = hits[k];
            match (want, g.normal) {
                (Some(w), Some(n)) => {
                    hits_seen += 1;
                    let m = normals[w.prim as usize];
                    walls += usize::from(m[2].abs() < 0.5);
                    let cos = n[0] * m[0] + n[1] * m[1] + n[2] * m[2];
                    if (g.t as f64 - w.t).abs() > 1e-4 * w.t.max(1.0) || cos < 0.999 {
                        disagree += 1;
                    }
                }
                (None, None) => assert_eq!(g.t, r[7], "ray {k}: a miss reports tmax"),
                _ => disagree += 1,
            }
            if shadow[k].normal.is_some() != any {
                disagree += 1;
            }
        }
        assert!(hits_seen > 2000 && walls > 200, "the test rays hit tops and walls: {hits_seen}, {walls} walls");
        // >= 99.98% agree (edge ties allowed).
        assert!(disagree * 10_000 <= 2 * rs.len(), "{req:?}: {disagree} of {} rays disagree", rs.len());
    }
}

#[test]
fn empty_and_bad_strip_meshes() {
    for req in [BackendRequest::Bvh, BackendRequest::Rq] {
        let gpu = Gpu::new(req);
        let empty = StripScene::new(gpu.ctx(), &StripMesh::default()).unwrap();
        let (h, _) = query_strips(gpu.ctx(), &empty, &strip_rays(12, 1), false).unwrap();
        assert!(h.iter().all(|h| h.normal.is_none() && h.t == 10.0));
        let mut bad = strip_mesh(&strip_lines(), &PtSettings::default(), 0.12);
        bad.positions[5][1] = f32::NAN;
        let e = StripScene::new(gpu.ctx(), &bad).err().expect("refused").to_string();
        assert!(e.contains("strip vertex 5"), "{e}");
    }
}
