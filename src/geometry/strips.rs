//! Strips: the path tracer's geometry (paper section 3.3, eq. 9–11). Every
//! streamline, rescaled uniformly into [-1,1]² (the longer side of the
//! domain spans [-1,1], centred), is extruded into a strip of its own
//! height h: per point s_j with unit left normal n_j (of the central
//! difference tangent) and fade f_j, p1 = (s − n f w, 0), p2 = (s − n f w, h),
//! p3 = (s + n f w, h), p4 = (s + n f w, 0) (eq. 9–10), and each pair of
//! consecutive points is joined by two walls and a top, six triangles
//! (eq. 11), flat shaded, no end caps. Triangles wind so that their
//! geometric normal (p1 − p0) × (p2 − p0) faces out of the strip, since
//! the line materials are one-sided (as Mitsuba's are); triangles of zero
//! area (a top where f = 0 at both ends) are dropped.
//!
//! The same mesh goes to the GPU (`render::pathtrace`) and, as a binary
//! PLY, to Mitsuba 3 (`export::mitsuba`): the PLY writer is the few lines
//! below, since the format is a fixed header and two arrays and the PLY
//! crates on crates.io read more than they write.

use std::io::Write;

use glam::{DVec2, DVec3};

use crate::field::Domain;
use crate::streamlines::Streamlines;

/// The map from the domain to the rescaled frame: x' = (x − centre)·scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub centre: DVec2,
    pub scale: f64,
    /// Half the rescaled domain's width and height (the longer is 1).
    pub half_extent: DVec2,
}

impl Frame {
    pub fn of(domain: &Domain) -> Frame {
        let scale = 2.0 / domain.width().max(domain.height());
        Frame {
            centre: DVec2::new(0.5 * (domain.xmin + domain.xmax), 0.5 * (domain.ymin + domain.ymax)),
            scale,
            half_extent: DVec2::new(0.5 * domain.width() * scale, 0.5 * domain.height() * scale),
        }
    }

    pub fn map(&self, p: DVec2) -> DVec2 {
        (p - self.centre) * self.scale
    }
}

/// An indexed triangle mesh in the rescaled frame, z up.
#[derive(Clone, Debug, Default)]
pub struct StripMesh {
    pub positions: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
    /// The line each triangle belongs to.
    pub line_of: Vec<u32>,
    /// Per segment: the index of its p1_j (its eight vertices are the next
    /// eight) and which of its six triangles were kept (bit k: triangle k of
    /// eq. (11) as built here).
    pub segments: Vec<(u32, u32)>,
}

/// The unit left normals of a polyline from its central-difference tangents
/// (one-sided at the ends); a zero tangent takes its neighbour's normal.
fn left_normals(points: &[DVec2]) -> Vec<DVec2> {
    let n = points.len();
    let mut normals = vec![DVec2::ZERO; n];
    for j in 0..n {
        let t = points[(j + 1).min(n - 1)] - points[j.saturating_sub(1)];
        let len = t.length();
        if len > 0.0 && len.is_finite() {
            normals[j] = DVec2::new(-t.y, t.x) / len;
        }
    }
    for j in 1..n {
        if normals[j] == DVec2::ZERO {
            normals[j] = normals[j - 1];
        }
    }
    for j in (0..n.saturating_sub(1)).rev() {
        if normals[j] == DVec2::ZERO {
            normals[j] = normals[j + 1];
        }
    }
    normals
}

impl StripMesh {
    /// Extrudes every line of `lines` with half-width `half_width` (in the
    /// rescaled frame; the full width at fade 1 is twice it).
    pub fn build(lines: &Streamlines, half_width: f64) -> StripMesh {
        let frame = Frame::of(&lines.domain);
        let mut mesh = StripMesh::default();
        for (li, line) in lines.lines.iter().enumerate() {
            if line.points.len() < 2 {
                continue;
            }
            let pts: Vec<DVec2> = line.points.iter().map(|&p| frame.map(p)).collect();
            let normals = left_normals(&pts);
            let h = line.height;
            let base = mesh.positions.len() as u32;
            for (j, (&s, &n)) in pts.iter().zip(&normals).enumerate() {
                let off = n * (line.fade[j] * half_width);
                let (a, b) = (s - off, s + off);
                // p1, p2, p3, p4 of eq. (10): vertex base + 4j + k.
                for (q, z) in [(a, 0.0), (a, h), (b, h), (b, 0.0)] {
                    mesh.positions.push([q.x as f32, q.y as f32, z as f32]);
                }
            }
            for j in 0..pts.len() as u32 - 1 {
                let v = |k: u32, next: bool| base + 4 * (j + u32::from(next)) + k;
                let (p1, p2, p3, p4) = (0, 1, 2, 3);
                // eq. (11): the wall at s − n f w (outward −n), the top
                // (outward +z), the wall at s + n f w (outward +n).
                let tris = [
                    [v(p1, false), v(p1, true), v(p2, true)],
                    [v(p1, false), v(p2, true), v(p2, false)],
                    [v(p2, false), v(p2, true), v(p3, true)],
                    [v(p2, false), v(p3, true), v(p3, false)],
                    [v(p4, false), v(p3, true), v(p4, true)],
                    [v(p4, false), v(p3, false), v(p3, true)],
                ];
                let mut faces = 0;
                for (k, t) in tris.into_iter().enumerate() {
                    if mesh.area(t) > 0.0 {
                        mesh.triangles.push(t);
                        mesh.line_of.push(li as u32);
                        faces |= 1 << k;
                    }
                }
                if faces != 0 {
                    mesh.segments.push((v(p1, false), faces));
                }
            }
        }
        mesh
    }

    fn vertex(&self, i: u32) -> DVec3 {
        let p = self.positions[i as usize];
        DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
    }

    /// The unnormalized geometric normal (p1 − p0) × (p2 − p0) of `t`, from
    /// the f32 positions (what both renderers see).
    pub fn normal(&self, t: [u32; 3]) -> DVec3 {
        let (a, b, c) = (self.vertex(t[0]), self.vertex(t[1]), self.vertex(t[2]));
        (b - a).cross(c - a)
    }

    /// Twice-area-free measure: the area of `t`.
    pub fn area(&self, t: [u32; 3]) -> f64 {
        0.5 * self.normal(t).length()
    }

    /// Three vertices a triangle, for the rq strip scene
    /// (`render::pathtrace::StripScene`) and the brute-force references.
    pub fn triangle_soup(&self) -> Vec<[f32; 4]> {
        let mut v = Vec::with_capacity(3 * self.triangles.len());
        for t in &self.triangles {
            for &i in t {
                let p = self.positions[i as usize];
                v.push([p[0], p[1], p[2], 0.0]);
            }
        }
        v
    }

    /// Unit geometric normals, one a triangle (xyz; w = 0).
    pub fn unit_normals(&self) -> Vec<[f32; 4]> {
        self.triangles
            .iter()
            .map(|&t| {
                let n = self.normal(t).normalize_or_zero();
                [n.x as f32, n.y as f32, n.z as f32, 0.0]
            })
            .collect()
    }

    /// Every segment as the bvh backend's strip queries see it: a = (a_j,
    /// a_{j+1}), b = (b_j, b_{j+1}) (the walls' ground lines), the height,
    /// the kept triangles.
    pub fn prisms(&self) -> Vec<crate::gpu::shared::StripPrism> {
        let xy = |i: u32| {
            let p = self.positions[i as usize];
            [p[0], p[1]]
        };
        self.segments
            .iter()
            .enumerate()
            .map(|(k, &(i, faces))| {
                let (a0, a1, b0, b1) = (xy(i), xy(i + 4), xy(i + 3), xy(i + 7));
                crate::gpu::shared::StripPrism {
                    a: [a0[0], a0[1], a1[0], a1[1]],
                    b: [b0[0], b0[1], b1[0], b1[1]],
                    height: self.positions[i as usize + 1][2],
                    faces,
                    id: k as u32,
                    _pad0: 0,
                }
            })
            .collect()
    }

    /// Writes a binary little-endian PLY (float x y z; faces as a uchar
    /// count and int indices) that Mitsuba 3's `ply` shape reads.
    pub fn write_ply(&self, out: &mut dyn Write) -> std::io::Result<()> {
        write!(
            out,
            "ply\nformat binary_little_endian 1.0\ncomment flowmc strips (paper eq. 9-11), rescaled frame, z up\n\
             element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
             element face {}\nproperty list uchar int vertex_indices\nend_header\n",
            self.positions.len(),
            self.triangles.len()
        )?;
        let mut buf = Vec::with_capacity(12 * self.positions.len() + 13 * self.triangles.len());
        for p in &self.positions {
            for c in p {
                buf.extend_from_slice(&c.to_le_bytes());
            }
        }
        for t in &self.triangles {
            buf.push(3u8);
            for &i in t {
                buf.extend_from_slice(&(i as i32).to_le_bytes());
            }
        }
        out.write_all(&buf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::streamlines::{LineKind, Streamline};

    fn one_line(points: &[(f64, f64)], fade: &[f64], height: f64, domain: Domain) -> Streamlines {
        Streamlines {
            domain,
            periodic: [false, false],
            lines: vec![Streamline {
                points: points.iter().map(|&(x, y)| DVec2::new(x, y)).collect(),
                fade: fade.to_vec(),
                g_left: 0.0,
                g_right: 1.0,
                height,
                kind: LineKind::Streamline,
            }],
        }
    }

    #[test]
    fn frame_maps_the_longer_side_onto_minus_one_one() {
        let f = Frame::of(&Domain { xmin: 0.0, xmax: 4.0, ymin: 1.0, ymax: 3.0 });
        assert_eq!(f.map(DVec2::new(0.0, 1.0)), DVec2::new(-1.0, -0.5));
        assert_eq!(f.map(DVec2::new(4.0, 3.0)), DVec2::new(1.0, 0.5));
        assert_eq!(f.half_extent, DVec2::new(1.0, 0.5));
    }

    #[test]
    fn straight_line_has_the_expected_vertices_and_outward_normals() {
        // A line along +x through the centre of [-1,1]²: left normal +y.
        let d = Domain { xmin: -1.0, xmax: 1.0, ymin: -1.0, ymax: 1.0 };
        let lines = one_line(&[(-0.5, 0.0), (0.0, 0.0), (0.5, 0.0)], &[1.0, 1.0, 1.0], 0.05, d);
        let m = StripMesh::build(&lines, 0.01);
        assert_eq!(m.positions.len(), 12);
        assert_eq!(m.triangles.len(), 12);
        let p = |i: usize| m.positions[i];
        assert_eq!(p(0), [-0.5, -0.01, 0.0]); // p1 = s − n f w at the ground
        assert_eq!(p(1), [-0.5, -0.01, 0.05]); // p2
        assert_eq!(p(2), [-0.5, 0.01, 0.05]); // p3
        assert_eq!(p(3), [-0.5, 0.01, 0.0]); // p4
        // Per segment: two walls facing −y, a top facing +z, two walls facing +y.
        let dirs: Vec<[i32; 3]> = m
            .triangles
            .iter()
            .map(|&t| {
                let n = m.normal(t).normalize();
                [n.x.round() as i32, n.y.round() as i32, n.z.round() as i32]
            })
            .collect();
        for seg in dirs.chunks(6) {
            assert_eq!(seg, [[0, -1, 0], [0, -1, 0], [0, 0, 1], [0, 0, 1], [0, 1, 0], [0, 1, 0]]);
        }
        // Every normal points away from the strip's centre line.
        for &t in &m.triangles {
            let c = (m.vertex(t[0]) + m.vertex(t[1]) + m.vertex(t[2])) / 3.0;
            let n = m.normal(t);
            let axis = DVec3::new(c.x, 0.0, 0.0);
            assert!(n.dot(c - axis) > 0.0, "triangle {t:?} faces inward");
        }
        assert!((m.area(m.triangles[2]) - 0.5 * 0.5 * 0.02).abs() < 1e-9);
    }

    #[test]
    fn zero_fade_drops_the_degenerate_tops_and_keeps_the_walls() {
        let d = Domain { xmin: -1.0, xmax: 1.0, ymin: -1.0, ymax: 1.0 };
        let lines = one_line(&[(-0.5, 0.0), (0.0, 0.0), (0.5, 0.0)], &[0.0, 0.0, 1.0], 0.05, d);
        let m = StripMesh::build(&lines, 0.01);
        // Segment 0: f = 0 at both ends: the top's two triangles have zero
        // area; segment 1: f = 0 at one end: one top triangle is a line.
        assert_eq!(m.triangles.len(), 6 - 2 + 6 - 1);
        assert!(m.triangles.iter().all(|&t| m.area(t) > 0.0));
        // The prisms say which: segment 0 lacks its top, segment 1 one top triangle.
        let faces: Vec<u32> = m.prisms().iter().map(|p| p.faces).collect();
        assert_eq!(faces, [0b110011, 0b110111]);
    }

    #[test]
    fn rescales_into_the_unit_frame_and_curved_normals_use_central_differences() {
        // A quarter circle of radius 2 on a [0,4]×[0,4] domain.
        let d = Domain { xmin: 0.0, xmax: 4.0, ymin: 0.0, ymax: 4.0 };
        let pts: Vec<(f64, f64)> = (0..=8)
            .map(|k| {
                let a = std::f64::consts::FRAC_PI_2 * k as f64 / 8.0;
                (2.0 + 2.0 * a.cos(), 2.0 + 2.0 * a.sin())
            })
            .collect();
        let lines = one_line(&pts, &[1.0; 9], 0.1, d);
        let m = StripMesh::build(&lines, 0.02);
        // Rescaled: a circle of radius 1 about the origin; counter-clockwise,
        // so the left normal points inward: p1 at r = 1 + w, p3 at r = 1 − w.
        for j in 1..8 {
            let r = |i: usize| (m.positions[i][0] as f64).hypot(m.positions[i][1] as f64);
            assert!((r(4 * j) - 1.02).abs() < 1e-6, "{}", r(4 * j));
            assert!((r(4 * j + 2) - 0.98).abs() < 1e-6);
        }
    }

    #[test]
    fn ply_header_and_sizes() {
        let d = Domain { xmin: -1.0, xmax: 1.0, ymin: -1.0, ymax: 1.0 };
        let lines = one_line(&[(-0.5, 0.0), (0.5, 0.0)], &[1.0, 1.0], 0.05, d);
        let m = StripMesh::build(&lines, 0.01);
        let mut out = Vec::new();
        m.write_ply(&mut out).unwrap();
        let end = out.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        let header = std::str::from_utf8(&out[..end]).unwrap();
        assert!(header.contains("element vertex 8\n") && header.contains("element face 6\n"));
        assert_eq!(out.len() - end, 8 * 12 + 6 * 13);
        assert_eq!(f32::from_le_bytes(out[end..end + 4].try_into().unwrap()), -0.5);
    }
}
