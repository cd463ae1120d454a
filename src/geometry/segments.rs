//! Segments: the diffusion-curve boundary that Walk-on-Spheres queries
//! (docs/architecture.md "The pipeline"): one segment per pair of consecutive streamline
//! points with the fades at its ends (the closed part at walk height h is
//! where the linearly interpolated fade exceeds h, eq. 6) and its line,
//! whose two grays ([`line_grays`]) a walk takes where it ends.

use crate::gpu::shared::{LineGray, Segment};
use crate::streamlines::Streamlines;

/// The boundary the distance queries see (gpu::queries::SegmentScene): one
/// segment per pair of consecutive points of every line, with the fades at
/// its ends and the line's index, in Morton order of the segment centres
/// over the domain (lavapipe's BVH builder needs a spatial order,
/// docs/architecture.md "Lavapipe and shaderc"; the bvh backend reorders them anyway). Coordinates are
/// the domain's, in f32.
pub fn boundary(lines: &Streamlines) -> Vec<Segment> {
    let mut segs = Vec::with_capacity(lines.lines.iter().map(|l| l.points.len().saturating_sub(1)).sum());
    for (i, l) in lines.lines.iter().enumerate() {
        for (w, f) in l.points.windows(2).zip(l.fade.windows(2)) {
            segs.push(Segment {
                ax: w[0].x as f32,
                ay: w[0].y as f32,
                bx: w[1].x as f32,
                by: w[1].y as f32,
                fade_a: f[0] as f32,
                fade_b: f[1] as f32,
                line: i as u32,
                id: 0,
            });
        }
    }
    let d = &lines.domain;
    let centers: Vec<[f32; 3]> = segs.iter().map(|s| [(s.ax + s.bx) / 2.0, (s.ay + s.by) / 2.0, 0.0]).collect();
    let order =
        crate::bvh::morton_order(&centers, [d.xmin as f32, d.ymin as f32, 0.0], [d.xmax as f32, d.ymax as f32, 0.0]);
    order.into_iter().map(|k| segs[k as usize]).collect()
}

/// The grays of every line, indexed like [`Segment::line`].
pub fn line_grays(lines: &Streamlines) -> Vec<LineGray> {
    lines.lines.iter().map(|l| LineGray { left: l.g_left as f32, right: l.g_right as f32 }).collect()
}

#[cfg(test)]
mod tests {
    use glam::DVec2;

    use super::*;
    use crate::field::Domain;
    use crate::streamlines::{LineKind, Streamline};

    #[test]
    fn boundary_covers_every_point_pair_with_its_fades() {
        let line = |pts: &[(f64, f64)], fade: &[f64]| Streamline {
            points: pts.iter().map(|&(x, y)| DVec2::new(x, y)).collect(),
            fade: fade.to_vec(),
            g_left: 0.0,
            g_right: 1.0,
            height: 0.0,
            kind: LineKind::Streamline,
        };
        let lines = Streamlines {
            domain: Domain::new(-1.0, -1.0, 1.0, 1.0),
            periodic: [false, false],
            lines: vec![
                line(&[(-0.9, -0.9), (-0.8, -0.9), (-0.7, -0.8)], &[0.0, 0.5, 1.0]),
                line(&[(0.9, 0.9)], &[1.0]),
                line(&[(0.5, 0.5), (0.6, 0.5)], &[1.0, 0.25]),
            ],
        };
        let segs = boundary(&lines);
        assert_eq!(segs.len(), 3, "one per point pair; a one-point line has none");
        let find = |ax: f32, ay: f32| segs.iter().find(|s| s.ax == ax && s.ay == ay).copied().unwrap();
        let s = find(-0.8, -0.9);
        assert_eq!((s.bx, s.by, s.fade_a, s.fade_b, s.line), (-0.7, -0.8, 0.5, 1.0, 0));
        let s = find(0.5, 0.5);
        assert_eq!((s.bx, s.fade_a, s.fade_b, s.line), (0.6, 1.0, 0.25, 2));
        // Morton order over the domain: the two segments near (-0.85, -0.9)
        // are neighbours, the one at (0.55, 0.5) comes last.
        assert_eq!(segs[2].line, 2);
    }
}
