//! VTK XML ImageData files (`.vti`), after the "VTK File Formats" document
//! (XML part): `<ImageData WholeExtent Origin Spacing [Direction]>` with one
//! `<Piece>`, and a `<DataArray type="Float32|Float64">` of 2 or 3
//! components: the one `[field] vectors` names, else the one `Vectors="..."`
//! declares, else the only one (vtkxml::pick); cell data as samples at the
//! cell centres. The encodings, the XML parser and the array reading are
//! vtkxml.rs's, shared with the mesh types.

use std::path::Path;

use roxmltree::Node;

use super::Options;
use super::common::{self, show};
use super::uniform_bbox;
use super::vtkxml::{self, Xml};
use crate::field::{FieldError, RawGrid};

/// Loads a `.vti` file as a grid (`[field] vectors` not given).
pub(super) fn load(path: &Path) -> Result<RawGrid, FieldError> {
    vtkxml::with_doc(path, |x| match x.kind()? {
        "ImageData" => image(x, &Options::default()),
        t => Err(x.err(format!("VTKFile type '{}' is not supported (ImageData needed)", show(t.as_bytes())))),
    })
}

/// The grid of an ImageData file.
pub(super) fn image(x: &Xml, opts: &Options) -> Result<RawGrid, FieldError> {
    let path = x.path;
    let err = |m: String| FieldError::file(path, m);
    let line = |n| x.line(n);
    let image = x.dataset("ImageData")?;
    let at = line(image);
    let attr = |name: &str, len: usize| -> Result<Option<Vec<f64>>, FieldError> {
        let Some(v) = image.attribute(name) else { return Ok(None) };
        match common::numbers(v) {
            Some(x) if x.len() == len && x.iter().all(|x| x.is_finite()) => Ok(Some(x)),
            _ => Err(err(format!(
                "line {at}: ImageData {name}=\"{}\": expected {len} finite numbers",
                show(v.as_bytes())
            ))),
        }
    };
    let extent = attr("WholeExtent", 6)?.ok_or_else(|| err(format!("line {at}: ImageData has no WholeExtent")))?;
    let origin = attr("Origin", 3)?.unwrap_or(vec![0.0; 3]);
    let mut spacing = attr("Spacing", 3)?.unwrap_or(vec![1.0; 3]);
    if let Some(d) = attr("Direction", 9)? {
        // Axis flips are fine (orient() reorders the nodes); rotations are not.
        for (a, s) in spacing.iter_mut().enumerate() {
            for b in 0..3 {
                let v = d[b * 3 + a];
                if (a == b && v.abs() != 1.0) || (a != b && v != 0.0) {
                    return Err(err(format!(
                        "line {at}: ImageData Direction is not axis-aligned (rotated images are not supported)"
                    )));
                }
            }
            *s *= d[a * 4];
        }
    }
    let mut dims = [0usize; 3];
    for a in 0..3 {
        let (lo, hi) = (extent[2 * a], extent[2 * a + 1]);
        if lo.fract() != 0.0 || hi.fract() != 0.0 || hi < lo || hi - lo >= usize::MAX as f64 / 2.0 {
            return Err(err(format!("line {at}: WholeExtent {extent:?} is not a valid index range")));
        }
        dims[a] = (hi - lo) as usize + 1;
    }
    let pieces: Vec<Node> = image.children().filter(|n| n.has_tag_name("Piece")).collect();
    let piece = match pieces.as_slice() {
        [p] => *p,
        [] => return Err(err(format!("line {at}: ImageData has no <Piece>"))),
        _ => {
            return Err(err(format!(
                "line {at}: ImageData has {} pieces (only single-piece files are supported)",
                pieces.len()
            )));
        }
    };
    if let Some(e) = piece.attribute("Extent")
        && common::numbers(e).as_deref() != Some(&extent[..])
    {
        return Err(err(format!(
            "line {}: Piece Extent \"{}\" differs from WholeExtent (partial pieces are not supported)",
            line(piece),
            show(e.as_bytes())
        )));
    }
    let (array, cell) = vtkxml::pick(x, piece, opts)?;
    let mut nodes = dims;
    let mut first: Vec<f64> = (0..3).map(|a| origin[a] + spacing[a] * extent[2 * a]).collect();
    if cell {
        for a in 0..3 {
            if dims[a] > 1 {
                nodes[a] = dims[a] - 1;
                first[a] += 0.5 * spacing[a];
            }
        }
    }
    let count = common::product(path, &nodes)?;
    let name = array.attribute("Name").unwrap_or("");
    let label = format!("line {}: DataArray '{name}'", line(array));
    let components = x.components(array)?;
    if !(2..=3).contains(&components) {
        return Err(err(format!("{label}: expected 2 or 3 components, got {components}")));
    }
    match array.attribute("type") {
        Some("Float32" | "Float64") => {}
        t => {
            return Err(err(format!("{label} has type '{}': Float32 or Float64 needed", t.unwrap_or("(none)"))));
        }
    }
    let values = common::mul(path, count, components)?;
    let data: Vec<f32> = x.values(array, Some(values))?.into_iter().map(|v| v as f32).collect();
    let spacing3 = [spacing[0], spacing[1], spacing[2]];
    let mut raw = RawGrid {
        dims: [nodes[0], nodes[1], nodes[2], 1],
        bbox: uniform_bbox(nodes, [first[0], first[1], first[2]], spacing3),
        components,
        data,
    };
    common::orient(path, &mut raw)?;
    raw.check(path)?;
    Ok(raw)
}
