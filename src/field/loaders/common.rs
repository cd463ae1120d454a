//! Pieces every grid loader shares: reading the file, a byte cursor that walks
//! text headers line by line or token by token (counting lines for error
//! messages) and can step over binary blocks, checked size arithmetic, raw
//! float decoding in either byte order, ASCII number lists, and zlib/gzip
//! inflation. The size checks are the loaders' guard against hostile headers:
//! every count taken from a header is multiplied with overflow checks and
//! compared with the bytes actually present before anything is allocated, and
//! inflation is bounded by the largest ratio DEFLATE can reach (1032:1), so a
//! header claiming 10^12 nodes is an error, never an out-of-memory abort.

use std::io::Read;
use std::path::Path;

use crate::field::{FieldError, RawGrid};

/// Largest expansion DEFLATE can achieve (a 258-byte match per ~2 bits).
const MAX_DEFLATE_RATIO: usize = 1032;

/// Byte order of binary data.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Endian {
    Little,
    Big,
}

/// Floating-point sample types the loaders accept.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Scalar {
    F32,
    F64,
}

impl Scalar {
    pub(super) fn size(self) -> usize {
        match self {
            Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

/// Reads the whole file, naming it in the error.
pub(super) fn read_file(path: &Path) -> Result<Vec<u8>, FieldError> {
    std::fs::read(path).map_err(|e| FieldError::file(path, format!("cannot read: {e}")))
}

/// A short printable rendering of header bytes for messages (lossy UTF-8,
/// at most 60 characters).
/// Bytes of a file as they may appear in a one-line message: at most 60
/// characters, control characters escaped (binary data read as a keyword
/// can hold line breaks), bytes that are not UTF-8 as `?`.
pub(super) fn show(bytes: &[u8]) -> String {
    let s = String::from_utf8_lossy(bytes);
    let s = s.trim();
    let shown: String = s
        .chars()
        .take(60)
        .flat_map(|c| match c {
            '\u{fffd}' => vec!['?'],
            c if c.is_control() || c == '\u{2028}' || c == '\u{2029}' => c.escape_default().collect(),
            c => vec![c],
        })
        .collect();
    if s.chars().count() > 60 { format!("{shown}...") } else { shown }
}

/// The product of `dims`, or an error if it overflows.
pub(super) fn product(path: &Path, dims: &[usize]) -> Result<usize, FieldError> {
    dims.iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .ok_or_else(|| FieldError::file(path, format!("grid size {dims:?} overflows")))
}

/// `a * b`, or an error naming what overflowed.
pub(super) fn mul(path: &Path, a: usize, b: usize) -> Result<usize, FieldError> {
    a.checked_mul(b).ok_or_else(|| FieldError::file(path, format!("data size {a} x {b} overflows")))
}

/// The `want` bytes starting at `start`, or a "truncated" error.
pub(super) fn take<'a>(
    path: &Path,
    buf: &'a [u8],
    start: usize,
    want: usize,
    what: &str,
) -> Result<&'a [u8], FieldError> {
    let have = buf.len().saturating_sub(start);
    if have < want {
        return Err(FieldError::file(path, format!("truncated: expected {want} bytes of data{what}, found {have}")));
    }
    Ok(&buf[start..start + want])
}

/// Decodes packed floats (`bytes.len()` a multiple of the sample size; any
/// tail is ignored) to f32. Doubles beyond the f32 range become infinite and
/// are then refused by `RawGrid::check`.
pub(super) fn decode(bytes: &[u8], scalar: Scalar, endian: Endian) -> Vec<f32> {
    match scalar {
        Scalar::F32 => bytes
            .chunks_exact(4)
            .map(|c| {
                let b = [c[0], c[1], c[2], c[3]];
                match endian {
                    Endian::Little => f32::from_le_bytes(b),
                    Endian::Big => f32::from_be_bytes(b),
                }
            })
            .collect(),
        Scalar::F64 => bytes
            .chunks_exact(8)
            .map(|c| {
                let b = [c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]];
                (match endian {
                    Endian::Little => f64::from_le_bytes(b),
                    Endian::Big => f64::from_be_bytes(b),
                }) as f32
            })
            .collect(),
    }
}

/// Puts the lattice in increasing coordinate order: an axis whose spacing
/// was negative (bbox min above max) has its nodes reversed, so that node 0
/// sits at the minimum as [`RawGrid`] promises. Vector components are world
/// directions and stay as they are. An axis of several nodes with zero extent
/// is an error.
pub(super) fn orient(path: &Path, raw: &mut RawGrid) -> Result<(), FieldError> {
    let [nx, ny, nz, nt] = raw.dims;
    let c = raw.components;
    for a in 0..3 {
        let n = raw.dims[a];
        if n < 2 {
            continue;
        }
        let (lo, hi) = (raw.bbox[a], raw.bbox[a + 3]);
        if lo == hi {
            let name = ["x", "y", "z"][a];
            return Err(FieldError::file(path, format!("zero node spacing along {name} ({n} nodes at {lo:?})")));
        }
        if lo < hi || raw.data.len() != raw.node_count() * c {
            continue;
        }
        raw.bbox.swap(a, a + 3);
        let stride = [1, nx, nx * ny][a];
        let outer = nx * ny * nz * nt / (stride * n);
        let mut out = raw.data.clone();
        for o in 0..outer {
            for k in 0..n {
                for s in 0..stride {
                    let from = ((o * n + k) * stride + s) * c;
                    let to = ((o * n + (n - 1 - k)) * stride + s) * c;
                    out[to..to + c].copy_from_slice(&raw.data[from..from + c]);
                }
            }
        }
        raw.data = out;
    }
    Ok(())
}

/// Values that must be indices (whole, non-negative, below `max`): the
/// first that is not is an error, "`label` entry K is V, not an index below MAX".
pub(super) fn indices(path: &Path, values: Vec<f64>, max: u64, label: &str) -> Result<Vec<u64>, FieldError> {
    values
        .into_iter()
        .enumerate()
        .map(|(k, v)| {
            if v >= 0.0 && v.fract() == 0.0 && v < max as f64 {
                Ok(v as u64)
            } else {
                Err(FieldError::file(path, format!("{label} entry {k} is {v}, not an index below {max}")))
            }
        })
        .collect()
}

/// Decodes packed floats to f64 (for coordinates, where f32 would round).
pub(super) fn decode_f64(bytes: &[u8], scalar: Scalar, endian: Endian) -> Vec<f64> {
    match scalar {
        Scalar::F32 => decode(bytes, scalar, endian).into_iter().map(f64::from).collect(),
        Scalar::F64 => bytes
            .chunks_exact(8)
            .map(|c| {
                let b = [c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]];
                match endian {
                    Endian::Little => f64::from_le_bytes(b),
                    Endian::Big => f64::from_be_bytes(b),
                }
            })
            .collect(),
    }
}

/// Which zlib-family container compressed bytes are in.
#[derive(Clone, Copy, Debug)]
pub(super) enum Packing {
    Zlib,
    Gzip,
}

/// Inflates `compressed` and checks it gives exactly `want` bytes. The claim
/// is first checked against what DEFLATE could possibly produce from that
/// many bytes, and the output is read through a limit, so neither a lying
/// header nor a decompression bomb can allocate more than `want` + 1 bytes.
pub(super) fn inflate(
    path: &Path,
    compressed: &[u8],
    want: usize,
    packing: Packing,
    what: &str,
) -> Result<Vec<u8>, FieldError> {
    let err = |m: String| FieldError::file(path, m);
    let most = compressed.len().saturating_mul(MAX_DEFLATE_RATIO).saturating_add(64);
    if want > most {
        return Err(err(format!(
            "header claims {want} bytes of data{what}, more than {} compressed bytes can hold",
            compressed.len()
        )));
    }
    let limit = want as u64 + 1;
    let mut out = Vec::with_capacity(want);
    let result = match packing {
        Packing::Zlib => flate2::read::ZlibDecoder::new(compressed).take(limit).read_to_end(&mut out),
        Packing::Gzip => flate2::read::MultiGzDecoder::new(compressed).take(limit).read_to_end(&mut out),
    };
    let name = match packing {
        Packing::Zlib => "zlib",
        Packing::Gzip => "gzip",
    };
    result.map_err(|e| err(format!("{name} data{what} is corrupt: {e}")))?;
    if out.len() != want {
        let found = if out.len() > want { "more".to_string() } else { out.len().to_string() };
        return Err(err(format!("{name} data{what} decompresses to {found} bytes, expected {want}")));
    }
    Ok(out)
}

/// A position in a file with text headers: reads lines and whitespace
/// separated tokens, counting lines, and steps over binary blocks.
pub(super) struct Cursor<'a> {
    pub(super) buf: &'a [u8],
    pub(super) pos: usize,
    /// 1-based line number of `pos` (binary blocks stepped over with
    /// [`Cursor::skip`] do not count).
    pub(super) line: usize,
}

impl<'a> Cursor<'a> {
    pub(super) fn new(buf: &'a [u8]) -> Cursor<'a> {
        Cursor { buf, pos: 0, line: 1 }
    }

    pub(super) fn at_end(&self) -> bool {
        self.pos >= self.buf.len()
    }

    /// The rest of the current line (without `\n` or `\r\n`), moving past it.
    pub(super) fn line(&mut self) -> Option<&'a [u8]> {
        if self.at_end() {
            return None;
        }
        let rest = &self.buf[self.pos..];
        let (text, step) = match rest.iter().position(|&b| b == b'\n') {
            Some(i) => (&rest[..i], i + 1),
            None => (rest, rest.len()),
        };
        self.pos += step;
        self.line += 1;
        Some(text.strip_suffix(b"\r").unwrap_or(text))
    }

    /// The next line that is not blank, with its line number.
    pub(super) fn content_line(&mut self) -> Option<(usize, &'a [u8])> {
        loop {
            let n = self.line;
            let l = self.line()?;
            if !l.iter().all(u8::is_ascii_whitespace) {
                return Some((n, l));
            }
        }
    }

    /// The next line that is not blank, without moving.
    pub(super) fn peek_content_line(&self) -> Option<&'a [u8]> {
        let mut c = Cursor { buf: self.buf, pos: self.pos, line: self.line };
        c.content_line().map(|(_, l)| l)
    }

    /// The next whitespace-separated token, with its line number.
    pub(super) fn token(&mut self) -> Option<(usize, &'a [u8])> {
        while let Some(&b) = self.buf.get(self.pos) {
            if !b.is_ascii_whitespace() {
                break;
            }
            if b == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
        if self.at_end() {
            return None;
        }
        let start = self.pos;
        while self.buf.get(self.pos).is_some_and(|b| !b.is_ascii_whitespace()) {
            self.pos += 1;
        }
        Some((self.line, &self.buf[start..self.pos]))
    }

    /// Moves past the end of the current line (after ASCII data whose last
    /// token ended mid-line).
    pub(super) fn finish_line(&mut self) {
        let _ = self.line();
    }

    /// Steps over `n` bytes of binary data (caller checked they exist).
    pub(super) fn skip(&mut self, n: usize) {
        self.pos = self.pos.saturating_add(n).min(self.buf.len());
    }

    pub(super) fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }
}

/// Parses one number token.
pub(super) fn number(path: &Path, line: usize, tok: &[u8]) -> Result<f64, FieldError> {
    std::str::from_utf8(tok)
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .ok_or_else(|| FieldError::file(path, format!("line {line}: expected a number, got '{}'", show(tok))))
}

/// Parses one non-negative integer token.
pub(super) fn count(path: &Path, line: usize, tok: &[u8], what: &str) -> Result<usize, FieldError> {
    std::str::from_utf8(tok).ok().and_then(|s| s.parse::<usize>().ok()).ok_or_else(|| {
        FieldError::file(path, format!("line {line}: expected {what} (a whole number), got '{}'", show(tok)))
    })
}

/// Reads `n` ASCII numbers from the cursor. Each value takes at least two
/// bytes (digit and separator), so a count the remaining bytes cannot hold
/// is refused before anything is allocated.
pub(super) fn ascii_values(path: &Path, cur: &mut Cursor, n: usize, what: &str) -> Result<Vec<f32>, FieldError> {
    ascii_values_as(path, cur, n, what, |v| v as f32)
}

/// [`ascii_values`] keeping doubles (for coordinates).
pub(super) fn ascii_values_f64(path: &Path, cur: &mut Cursor, n: usize, what: &str) -> Result<Vec<f64>, FieldError> {
    ascii_values_as(path, cur, n, what, |v| v)
}

fn ascii_values_as<T>(
    path: &Path,
    cur: &mut Cursor,
    n: usize,
    what: &str,
    conv: fn(f64) -> T,
) -> Result<Vec<T>, FieldError> {
    let room = cur.remaining() / 2 + 1;
    if n > room {
        return Err(FieldError::file(
            path,
            format!("truncated: expected {n} ASCII values{what}, but only {} bytes follow", cur.remaining()),
        ));
    }
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let Some((line, tok)) = cur.token() else {
            return Err(FieldError::file(
                path,
                format!("line {}: file ends after {} of {n} values{what}", cur.line, out.len()),
            ));
        };
        out.push(conv(number(path, line, tok)?));
    }
    Ok(out)
}

/// Parses all whitespace-separated numbers of a text (used for short
/// attribute lists like "0 127 0 63 0 0").
pub(super) fn numbers(text: &str) -> Option<Vec<f64>> {
    text.split_ascii_whitespace().map(|t| t.parse::<f64>().ok()).collect()
}

/// Is `line` the keyword `kw` (ASCII case-insensitive) followed by a space or the end?
pub(super) fn starts_with_word(line: &[u8], kw: &str) -> bool {
    let k = kw.as_bytes();
    line.len() >= k.len()
        && line[..k.len()].eq_ignore_ascii_case(k)
        && line.get(k.len()).is_none_or(|b| b.is_ascii_whitespace())
}

/// Whitespace-separated words of a header line, as lossy strings.
pub(super) fn words(line: &[u8]) -> Vec<String> {
    String::from_utf8_lossy(line).split_ascii_whitespace().map(str::to_string).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cursor_counts_lines_across_tokens_and_lines() {
        let mut c = Cursor::new(b"a b\n\n  c\r\nd");
        assert_eq!(c.token(), Some((1, &b"a"[..])));
        c.finish_line();
        assert_eq!(c.content_line(), Some((3, &b"  c"[..])));
        assert_eq!(c.token(), Some((4, &b"d"[..])));
        assert_eq!(c.token(), None);
    }

    #[test]
    fn orient_reverses_axes_with_negative_spacing() {
        let mut raw = RawGrid { dims: [2, 3, 1, 1], bbox: [0.0, 2.0, 0.0, 1.0, 0.0, 0.0], components: 2, data: vec![] };
        for j in 0..3 {
            for i in 0..2 {
                raw.data.extend([i as f32, j as f32]);
            }
        }
        orient(Path::new("f.vtk"), &mut raw).unwrap();
        assert_eq!(raw.bbox, [0.0, 0.0, 0.0, 1.0, 2.0, 0.0]);
        assert_eq!(&raw.data[..4], &[0.0, 2.0, 1.0, 2.0]);
        assert_eq!(&raw.data[8..], &[0.0, 0.0, 1.0, 0.0]);
        raw.bbox = [0.0, 1.0, 0.0, 0.0, 1.0, 0.0];
        assert!(orient(Path::new("f.vtk"), &mut raw).unwrap_err().to_string().contains("zero node spacing along x"));
    }

    #[test]
    fn inflate_refuses_impossible_claims_and_bombs() {
        let p = Path::new("x.nrrd");
        let e = inflate(p, &[0u8; 10], 1 << 40, Packing::Gzip, "").unwrap_err().to_string();
        assert!(e.contains("more than 10 compressed bytes can hold"), "{e}");
        let e = inflate(p, b"not zlib at all", 100, Packing::Zlib, "").unwrap_err().to_string();
        assert!(e.contains("zlib data is corrupt"), "{e}");
    }

    #[test]
    fn ascii_values_refuse_counts_the_file_cannot_hold() {
        let p = Path::new("x.vtk");
        let mut c = Cursor::new(b"1 2 3");
        let e = ascii_values(p, &mut c, 1_000_000_000_000, "").unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
        let mut c = Cursor::new(b"1 2\n3");
        let e = ascii_values(p, &mut c, 3, "").map(|v| v.len());
        assert_eq!(e.unwrap(), 3);
        let mut c = Cursor::new(b"1 2\n");
        let e = ascii_values(p, &mut c, 3, "").unwrap_err().to_string();
        assert!(e.contains("file ends after 2 of 3 values"), "{e}");
    }
}
