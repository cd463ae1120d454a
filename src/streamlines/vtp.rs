//! The placed streamlines as VTK XML PolyData (`flowmc streamlines -o
//! lines.vtp`), which ParaView opens as is: one polyline cell per streamline,
//! point data `fade`, cell data `g_left`, `g_right`, `height` and `kind`
//! (0 streamline, 1 separatrix), points at z = 0 in the domain's units, and
//! the domain as field data. After the "VTK File Formats" document (XML
//! part), ASCII encoding, Float64 values printed with Rust's shortest
//! round-trip formatting, so reading a file back gives the same numbers.
//!
//! Written by hand: vtkio's XML writer is in a release candidate (0.7.0-rc2;
//! 0.6 predates it) and would add its serde XML stack for one small
//! document; the loaders already read VTK XML with roxmltree.

use std::fmt::Write as _;

use super::{LineKind, Streamlines};

fn array<T: std::fmt::Display>(
    out: &mut String,
    ty: &str,
    name: &str,
    components: usize,
    values: impl Iterator<Item = T>,
) {
    let comps = if components > 1 { format!(" NumberOfComponents=\"{components}\"") } else { String::new() };
    let _ = write!(out, "        <DataArray type=\"{ty}\" Name=\"{name}\"{comps} format=\"ascii\">");
    for (k, v) in values.enumerate() {
        if k % 12 == 0 {
            out.push_str("\n          ");
        } else {
            out.push(' ');
        }
        let _ = write!(out, "{v}");
    }
    out.push_str("\n        </DataArray>\n");
}

/// The VTP document of `lines`.
pub fn to_vtp(lines: &Streamlines) -> String {
    let points: usize = lines.lines.iter().map(|l| l.points.len()).sum();
    let d = lines.domain;
    let mut s = String::from("<?xml version=\"1.0\"?>\n");
    s += "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n";
    s += "  <PolyData>\n    <FieldData>\n";
    let mut fd = String::new();
    array(&mut fd, "Float64", "domain", 1, [d.xmin, d.ymin, d.xmax, d.ymax].into_iter());
    s += &fd.replace(
        "<DataArray type=\"Float64\" Name=\"domain\"",
        "<DataArray type=\"Float64\" Name=\"domain\" NumberOfTuples=\"4\"",
    );
    s += "    </FieldData>\n";
    let _ = writeln!(
        s,
        "    <Piece NumberOfPoints=\"{points}\" NumberOfVerts=\"0\" NumberOfLines=\"{}\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">",
        lines.lines.len()
    );
    s += "      <PointData Scalars=\"fade\">\n";
    array(&mut s, "Float64", "fade", 1, lines.lines.iter().flat_map(|l| l.fade.iter().copied()));
    s += "      </PointData>\n      <CellData Scalars=\"g_left\">\n";
    array(&mut s, "Float64", "g_left", 1, lines.lines.iter().map(|l| l.g_left));
    array(&mut s, "Float64", "g_right", 1, lines.lines.iter().map(|l| l.g_right));
    array(&mut s, "Float64", "height", 1, lines.lines.iter().map(|l| l.height));
    let kind = |l: &super::Streamline| if l.kind == LineKind::Separatrix { 1 } else { 0 };
    array(&mut s, "Int32", "kind", 1, lines.lines.iter().map(kind));
    s += "      </CellData>\n      <Points>\n";
    let xyz = lines.lines.iter().flat_map(|l| l.points.iter().flat_map(|p| [p.x, p.y, 0.0]));
    array(&mut s, "Float64", "Points", 3, xyz);
    s += "      </Points>\n      <Lines>\n";
    array(&mut s, "Int64", "connectivity", 1, 0..points as u64);
    let offsets = lines.lines.iter().scan(0u64, |acc, l| {
        *acc += l.points.len() as u64;
        Some(*acc)
    });
    array(&mut s, "Int64", "offsets", 1, offsets);
    s += "      </Lines>\n    </Piece>\n  </PolyData>\n</VTKFile>\n";
    s
}

#[cfg(test)]
mod tests {
    use glam::DVec2;

    use super::*;
    use crate::field::Domain;
    use crate::streamlines::Streamline;

    /// Points, fades, offsets, and the cell and field arrays by name.
    type Arrays = (Vec<f64>, Vec<f64>, Vec<u64>, std::collections::HashMap<String, Vec<f64>>);

    /// Reads what `to_vtp` wrote back with roxmltree.
    fn read_back(text: &str) -> Arrays {
        let doc = roxmltree::Document::parse(text).expect("well-formed XML");
        let root = doc.root_element();
        assert_eq!(root.attribute("type"), Some("PolyData"));
        let values = |n: roxmltree::Node| -> Vec<f64> {
            n.text().unwrap_or("").split_whitespace().map(|v| v.parse().unwrap()).collect()
        };
        let mut cells = std::collections::HashMap::new();
        let (mut pts, mut fade, mut offsets) = (vec![], vec![], vec![]);
        for a in root.descendants().filter(|n| n.has_tag_name("DataArray")) {
            let name = a.attribute("Name").unwrap().to_owned();
            match (a.parent().unwrap().tag_name().name(), name.as_str()) {
                ("Points", _) => pts = values(a),
                ("PointData", "fade") => fade = values(a),
                ("Lines", "offsets") => offsets = values(a).into_iter().map(|v| v as u64).collect(),
                ("CellData", _) | ("FieldData", _) => {
                    cells.insert(name, values(a));
                }
                _ => {}
            }
        }
        (pts, fade, offsets, cells)
    }

    #[test]
    fn vtp_holds_exactly_the_lines() {
        let line = |pts: &[(f64, f64)], kind| Streamline {
            points: pts.iter().map(|&(x, y)| DVec2::new(x, y)).collect(),
            fade: (0..pts.len()).map(|k| k as f64 / 3.0).collect(),
            g_left: 0.125,
            g_right: 0.1 + 0.2,
            height: 0.07,
            kind,
        };
        let lines = Streamlines {
            domain: Domain::new(-1.0, -2.0, 1.0, 2.0),
            periodic: [false, false],
            lines: vec![
                line(&[(0.1, 0.2), (0.3, 0.4), (1.0 / 3.0, -0.5)], LineKind::Streamline),
                line(&[(-0.9, 1.9), (-0.8, 1.8)], LineKind::Separatrix),
            ],
        };
        let (pts, fade, offsets, cells) = read_back(&to_vtp(&lines));
        assert_eq!(offsets, [3, 5]);
        assert_eq!(pts.len(), 15);
        assert_eq!((pts[6], pts[7], pts[8]), (1.0 / 3.0, -0.5, 0.0), "exact round trip");
        assert_eq!(fade, [0.0, 1.0 / 3.0, 2.0 / 3.0, 0.0, 1.0 / 3.0]);
        assert_eq!(cells["g_right"], [0.1 + 0.2, 0.1 + 0.2]);
        assert_eq!(cells["kind"], [0.0, 1.0]);
        assert_eq!(cells["height"], [0.07, 0.07]);
        assert_eq!(cells["domain"], [-1.0, -2.0, 1.0, 2.0]);
    }
}
