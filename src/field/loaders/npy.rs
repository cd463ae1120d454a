//! NumPy arrays (`.npy`, format versions 1 to 3, after numpy.lib.format):
//! float32 or float64, either byte order, C or Fortran memory order, of
//! shape (H, W, C), (C, H, W) or (D, H, W, C) with C = 2 or 3 components.
//! When both the first and the last axis could be components, (H, W, C)
//! wins. Row 0 is y = ymin (the array is not flipped like an image would be:
//! index [j, i] is the node at x = i, y = j), and a .npy file has no
//! coordinates, so the bounding box is unit node spacing from the origin,
//! [0, 0, 0, W-1, H-1, D-1]; the scene's `domain` key may rescale it.
//! Hand-written: the header is one short Python dict literal, and the crate
//! that reads it (npyz 0.9) multiplies the shape without overflow checks (a
//! panic in debug builds, a wrong size in release) and allocates the header
//! length it reads before checking it against the file; here every number
//! from the header is checked against the file size first.

use std::path::Path;

use super::common::{self, Endian, Scalar, show};
use crate::field::{FieldError, RawGrid};

/// Memory order of the array.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Order {
    C,
    Fortran,
}

/// What each array axis is.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Role {
    X,
    Y,
    Z,
    C,
}

/// A `.npy` array of any shape, as float32 in the file's memory order.
pub struct NpyArray {
    pub shape: Vec<usize>,
    /// Fortran (column-major) order; else C order.
    pub fortran: bool,
    pub data: Vec<f32>,
}

/// The header of a `.npy` file in `buf`: its dict, where the data start, and
/// the data's scalar type and byte order; every number checked.
fn header(path: &Path, buf: &[u8]) -> Result<(Header, usize, Scalar, Endian), FieldError> {
    let err = |m: String| FieldError::file(path, m);
    if buf.len() < 10 || &buf[..6] != b"\x93NUMPY" {
        return Err(err("not a NumPy .npy file (no \\x93NUMPY magic)".into()));
    }
    let (len, start): (usize, usize) = match buf[6] {
        1 => (u16::from_le_bytes([buf[8], buf[9]]) as usize, 10),
        2 | 3 => {
            let b = buf.get(8..12).ok_or_else(|| err("truncated: the file ends inside the header".into()))?;
            (u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize, 12)
        }
        v => return Err(err(format!("npy format version {v} is not supported (1, 2 or 3)"))),
    };
    let header = buf
        .get(start..start.saturating_add(len))
        .ok_or_else(|| err(format!("truncated: the header claims {len} bytes, the file has {}", buf.len() - start)))?;
    let text = std::str::from_utf8(header).map_err(|_| err("header is not text".into()))?;
    let head = parse_header(text).map_err(|m| err(format!("bad header: {m} in {}", show(text.trim().as_bytes()))))?;
    let (scalar, endian) = match head.descr.as_bytes() {
        [e @ (b'<' | b'>' | b'='), b'f', b'4'] => (Scalar::F32, byte_order(*e)),
        [e @ (b'<' | b'>' | b'='), b'f', b'8'] => (Scalar::F64, byte_order(*e)),
        _ => return Err(err(format!("dtype '{}': float32 or float64 needed", show(head.descr.as_bytes())))),
    };
    Ok((head, start + len, scalar, endian))
}

/// The data after the header, as float32 in the file's order.
fn data(
    path: &Path,
    buf: &[u8],
    shape: &[usize],
    start: usize,
    scalar: Scalar,
    endian: Endian,
) -> Result<Vec<f32>, FieldError> {
    let total = common::product(path, shape)?;
    let bytes = common::mul(path, total, scalar.size())?;
    Ok(common::decode(common::take(path, buf, start, bytes, "")?, scalar, endian))
}

/// Reads any float32/float64 `.npy` array, every header number checked
/// against the file first (the field loader below and the tests' reference
/// images read through this).
pub fn read_array(path: &Path) -> Result<NpyArray, FieldError> {
    let buf = common::read_file(path)?;
    let (head, start, scalar, endian) = header(path, &buf)?;
    let data = data(path, &buf, &head.shape, start, scalar, endian)?;
    Ok(NpyArray { shape: head.shape, fortran: head.fortran, data })
}

pub(super) fn load(path: &Path) -> Result<RawGrid, FieldError> {
    let err = |m: String| FieldError::file(path, m);
    let buf = common::read_file(path)?;
    let (head, start, scalar, endian) = header(path, &buf)?;
    let (shape, fortran) = (head.shape, head.fortran);
    let comp = |n: usize| (2..=3).contains(&n);
    let roles: Vec<Role> = match shape[..] {
        [_, _, c] if comp(c) => vec![Role::Y, Role::X, Role::C],
        [c, _, _] if comp(c) => vec![Role::C, Role::Y, Role::X],
        [_, _, _, c] if comp(c) => vec![Role::Z, Role::Y, Role::X, Role::C],
        _ => {
            return Err(err(format!(
                "shape {shape:?}: expected (H, W, 2|3), (2|3, H, W) or (D, H, W, 2|3) (component axis first or last)"
            )));
        }
    };
    let size_of = |r: Role| roles.iter().position(|&q| q == r).map_or(1, |i| shape[i]);
    let (nx, ny, nz, nc) = (size_of(Role::X), size_of(Role::Y), size_of(Role::Z), size_of(Role::C));
    let flat = data(path, &buf, &shape, start, scalar, endian)?;
    let order = if fortran { Order::Fortran } else { Order::C };
    let identity = order == Order::C && roles.last() == Some(&Role::C);
    let data = if identity { flat } else { reorder(&flat, &shape, &roles, order, [nx, ny, nz, nc]) };
    let raw = RawGrid {
        dims: [nx, ny, nz, 1],
        bbox: [0.0, 0.0, 0.0, nx.saturating_sub(1) as f64, ny.saturating_sub(1) as f64, nz.saturating_sub(1) as f64],
        components: nc,
        data,
    };
    raw.check(path)?;
    Ok(raw)
}

/// Copies the array into x-fastest, components-interleaved order.
fn reorder(flat: &[f32], shape: &[usize], roles: &[Role], order: Order, [nx, ny, nz, nc]: [usize; 4]) -> Vec<f32> {
    let n = shape.len();
    let mut stride = vec![1usize; n];
    match order {
        Order::C => {
            for k in (0..n.saturating_sub(1)).rev() {
                stride[k] = stride[k + 1] * shape[k + 1];
            }
        }
        Order::Fortran => {
            for k in 1..n {
                stride[k] = stride[k - 1] * shape[k - 1];
            }
        }
    }
    let step = |r: Role| roles.iter().position(|&q| q == r).map_or(0, |i| stride[i]);
    let (sx, sy, sz, sc) = (step(Role::X), step(Role::Y), step(Role::Z), step(Role::C));
    let mut out = Vec::with_capacity(flat.len());
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                for c in 0..nc {
                    out.push(flat[z * sz + y * sy + x * sx + c * sc]);
                }
            }
        }
    }
    out
}

fn byte_order(e: u8) -> Endian {
    match e {
        b'>' => Endian::Big,
        b'<' => Endian::Little,
        _ if cfg!(target_endian = "big") => Endian::Big,
        _ => Endian::Little,
    }
}

/// The three keys of an npy header.
#[derive(Debug)]
struct Header {
    descr: String,
    fortran: bool,
    shape: Vec<usize>,
}

/// One token of the header's Python literal.
#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Str(String),
    Word(String),
    Punct(char),
}

fn tokens(text: &str) -> Result<Vec<Tok>, String> {
    let mut out = Vec::new();
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            c if c.is_whitespace() => {}
            '{' | '}' | '(' | ')' | '[' | ']' | ':' | ',' => out.push(Tok::Punct(c)),
            '\'' | '"' => {
                let mut s = String::new();
                loop {
                    match chars.next() {
                        Some(d) if d == c => break,
                        Some(d) => s.push(d),
                        None => return Err("unterminated string".into()),
                    }
                }
                out.push(Tok::Str(s));
            }
            c if c.is_ascii_alphanumeric() || c == '_' => {
                let mut s = c.to_string();
                while let Some(&d) = chars.peek() {
                    if !(d.is_ascii_alphanumeric() || d == '_') {
                        break;
                    }
                    s.push(d);
                    chars.next();
                }
                out.push(Tok::Word(s));
            }
            c => return Err(format!("unexpected '{c}'")),
        }
    }
    Ok(out)
}

/// Parses `{'descr': '<f4', 'fortran_order': False, 'shape': (4, 5, 2), }`.
fn parse_header(text: &str) -> Result<Header, String> {
    let t = tokens(text)?;
    let mut i = 0;
    let mut next = || -> Option<Tok> {
        i += 1;
        t.get(i - 1).cloned()
    };
    if next() != Some(Tok::Punct('{')) {
        return Err("not a dict".into());
    }
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    loop {
        let key = match next() {
            Some(Tok::Punct('}')) => break,
            Some(Tok::Str(k)) => k,
            _ => return Err("expected a quoted key".into()),
        };
        if next() != Some(Tok::Punct(':')) {
            return Err(format!("expected ':' after '{key}'"));
        }
        match key.as_str() {
            "descr" => match next() {
                Some(Tok::Str(d)) => descr = Some(d),
                _ => return Err("descr is not a simple type string (structured dtypes are not supported)".into()),
            },
            "fortran_order" => match next() {
                Some(Tok::Word(w)) if w == "True" => fortran = Some(true),
                Some(Tok::Word(w)) if w == "False" => fortran = Some(false),
                _ => return Err("fortran_order is not True or False".into()),
            },
            "shape" => {
                let close = match next() {
                    Some(Tok::Punct('(')) => ')',
                    Some(Tok::Punct('[')) => ']',
                    _ => return Err("shape is not a tuple".into()),
                };
                let mut dims = Vec::new();
                loop {
                    match next() {
                        Some(Tok::Punct(c)) if c == close => break,
                        Some(Tok::Punct(',')) if !dims.is_empty() => {}
                        Some(Tok::Word(w)) => {
                            let n = w.strip_suffix('L').unwrap_or(&w);
                            dims.push(n.parse::<usize>().map_err(|_| format!("shape entry '{w}' is not a size"))?);
                        }
                        _ => return Err("shape is not a tuple of sizes".into()),
                    }
                }
                shape = Some(dims);
            }
            k => return Err(format!("unknown key '{k}'")),
        }
        match next() {
            Some(Tok::Punct(',')) => {}
            Some(Tok::Punct('}')) => break,
            _ => return Err("expected ',' or '}'".into()),
        }
    }
    match (descr, fortran, shape) {
        (Some(descr), Some(fortran), Some(shape)) => Ok(Header { descr, fortran, shape }),
        _ => Err("descr, fortran_order or shape missing".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_parse_and_bad_ones_are_refused() {
        let h = parse_header("{'descr': '>f8', 'fortran_order': True, 'shape': (3, 4, 5, 3), }  \n").unwrap();
        assert_eq!((h.descr.as_str(), h.fortran, h.shape), (">f8", true, vec![3, 4, 5, 3]));
        let h = parse_header("{\"shape\": [2, 7], \"fortran_order\": False, \"descr\": \"<f4\"}").unwrap();
        assert_eq!(h.shape, vec![2, 7]);
        assert!(
            parse_header("{'descr': [('x', '<f4')], 'fortran_order': False, 'shape': (2,)}")
                .unwrap_err()
                .contains("structured")
        );
        assert!(parse_header("{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999999999999999,)}").is_err());
        assert!(parse_header("{'descr': '<f4'").is_err());
        assert!(parse_header("{'descr': '<f4', 'fortran_order': False}").unwrap_err().contains("missing"));
    }
}
