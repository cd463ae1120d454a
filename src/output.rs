//! Writes images: PNG (8- or 16-bit, gray/RGB/RGBA) and OpenEXR (float32).
//!
//! Every file is written to a temporary file in the target folder and renamed
//! into place, so a failure (full disk, bad path, a crash) never leaves a
//! partial file where the user expects output.
//!
//! Encoding rule (stated in the README): EXR always holds the raw values. A PNG
//! of a radiometric image (the path tracer's linear radiance) is sRGB-encoded;
//! a PNG of display values (WoS grays, LIC, lines) is written as is; `--linear`
//! writes raw values to PNG too. PNG values are clamped to [0, 1], NaN as 0.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::raster::Raster;

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: unsupported output format {ext:?} (use .png or .exr; .svg or .pdf for the lines method)")]
    UnknownFormat { path: PathBuf, ext: String },
    #[error("{path}: a stats file must be named *.json")]
    NotJson { path: PathBuf },
    #[error("{path}: cannot write: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: cannot write: its folder {} does not exist", dir.display())]
    NoFolder { path: PathBuf, dir: PathBuf },
    #[error("{path}: cannot write into its folder {}: {reason}", dir.display())]
    Folder { path: PathBuf, dir: PathBuf, reason: String },
    #[error("{path}: cannot encode {format}: {message}")]
    Encode { path: PathBuf, format: &'static str, message: String },
    #[error("{path}: cannot read: {message}")]
    Read { path: PathBuf, message: String },
    #[error("{path}: bad image: {message}")]
    Bad { path: PathBuf, message: String },
}

/// What the values of a raster mean, which decides how a PNG encodes them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// Linear radiance (path tracer): sRGB-encoded in PNG.
    Radiometric,
    /// Values meant to be shown as they are (WoS grays, LIC, lines).
    Display,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WriteOptions {
    /// 8 or 16 (PNG only).
    pub png_bits: u8,
    /// Write raw values to PNG, even for radiometric images.
    pub linear: bool,
}

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions { png_bits: 8, linear: false }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Png,
    Exr,
    /// Vector formats: the lines method and `flowmc streamlines` only.
    Svg,
    Pdf,
}

/// The format chosen by the file extension.
pub fn format_of(path: &Path) -> Result<Format, OutputError> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    match ext.as_str() {
        "png" => Ok(Format::Png),
        "exr" => Ok(Format::Exr),
        "svg" => Ok(Format::Svg),
        "pdf" => Ok(Format::Pdf),
        _ => Err(OutputError::UnknownFormat { path: path.to_owned(), ext }),
    }
}

/// Checks that a JSON output (`--stats`) is named `*.json`, before any work.
pub fn check_json_path(path: &Path) -> Result<(), OutputError> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if ext != "json" {
        return Err(OutputError::NotJson { path: path.to_owned() });
    }
    Ok(())
}

/// Checks, before any work, that an output could be written to `path`: a
/// known format, and a temporary file can be made (and is removed again)
/// in its directory, as [`write_atomic`] will. Errors are those the write
/// itself would give.
pub fn check_writable(path: &Path) -> Result<(), OutputError> {
    if path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("json")) {
        check_json_path(path)?;
    } else {
        format_of(path)?;
    }
    let io = |source| OutputError::Io { path: path.to_owned(), source };
    if path.is_dir() {
        return Err(io(std::io::Error::new(std::io::ErrorKind::IsADirectory, "is a directory")));
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_owned(),
        _ => PathBuf::from("."),
    };
    temp_next_to(path, &dir).map(drop)
}

/// A temporary file in `dir` (the output's folder), or an error naming
/// that folder (not the temporary name).
fn temp_next_to(path: &Path, dir: &Path) -> Result<tempfile::NamedTempFile, OutputError> {
    if !dir.is_dir() {
        return Err(OutputError::NoFolder { path: path.to_owned(), dir: dir.to_owned() });
    }
    let mut builder = tempfile::Builder::new();
    builder.prefix(".flowmc-").suffix(".tmp");
    // tempfile creates 0600 files; an output gets the mode any new file gets
    // (0666 less the umask), as if written in place.
    #[cfg(unix)]
    builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666));
    builder.tempfile_in(dir).map_err(|e| OutputError::Folder {
        path: path.to_owned(),
        dir: dir.to_owned(),
        // The kind alone: tempfile's message names the temporary file.
        reason: std::io::Error::from(e.kind()).to_string(),
    })
}

/// The sRGB transfer function (IEC 61966-2-1) of a linear value in [0, 1].
pub fn srgb_encode(x: f32) -> f32 {
    if x <= 0.003_130_8 { 12.92 * x } else { 1.055 * x.powf(1.0 / 2.4) - 0.055 }
}

/// Its inverse.
pub(crate) fn srgb_decode(x: f32) -> f32 {
    if x <= 0.040_45 { x / 12.92 } else { ((x + 0.055) / 1.055).powf(2.4) }
}

/// Writes `raster` to `path` (format from the extension), atomically.
pub fn write_image(path: &Path, raster: &Raster, encoding: Encoding, options: WriteOptions) -> Result<(), OutputError> {
    let format = format_of(path)?;
    if matches!(format, Format::Svg | Format::Pdf) {
        return Err(OutputError::Bad {
            path: path.to_owned(),
            message: "an image of pixels is written as .png or .exr (vector output draws the lines method)".into(),
        });
    }
    raster.check().map_err(|message| OutputError::Bad { path: path.to_owned(), message })?;
    if !matches!(options.png_bits, 8 | 16) {
        return Err(OutputError::Bad {
            path: path.to_owned(),
            message: format!("PNG bit depth {} (8 or 16)", options.png_bits),
        });
    }
    write_atomic(path, |file| match format {
        Format::Png => write_png(file, raster, encoding, options),
        Format::Exr => write_exr(file, raster),
        Format::Svg | Format::Pdf => Err(("image", "not a raster format".into())),
    })
}

/// Writes `value` as pretty JSON (and a newline) to `path`, atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), crate::Error> {
    let text = serde_json::to_string_pretty(value).map_err(|e| crate::Error::Internal(format!("JSON: {e}")))?;
    write_atomic(path, |f| {
        use std::io::Write;
        f.write_all(text.as_bytes()).and_then(|_| f.write_all(b"\n")).map_err(|e| ("JSON", e.to_string()))
    })?;
    Ok(())
}

/// Runs `write` on a temporary file next to `path`, then renames it into place.
/// On any error the temporary file is removed and `path` is left untouched.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> Result<(), (&'static str, String)>,
) -> Result<(), OutputError> {
    let io = |source| OutputError::Io { path: path.to_owned(), source };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_owned(),
        _ => PathBuf::from("."),
    };
    if path.is_dir() {
        return Err(io(std::io::Error::new(std::io::ErrorKind::IsADirectory, "is a directory")));
    }
    let mut tmp = temp_next_to(path, &dir)?;
    write(tmp.as_file_mut()).map_err(|(format, message)| OutputError::Encode {
        path: path.to_owned(),
        format,
        message,
    })?;
    tmp.as_file_mut().flush().map_err(io)?;
    tmp.as_file().sync_all().map_err(io)?;
    tmp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

fn png_value(v: f32, encoding: Encoding, options: WriteOptions) -> f32 {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    if encoding == Encoding::Radiometric && !options.linear { srgb_encode(v) } else { v }
}

fn write_png(
    file: &mut std::fs::File,
    r: &Raster,
    encoding: Encoding,
    options: WriteOptions,
) -> Result<(), (&'static str, String)> {
    use image::{ExtendedColorType, ImageEncoder, codecs::png::PngEncoder};
    let color = match (r.channels, options.png_bits) {
        (1, 8) => ExtendedColorType::L8,
        (3, 8) => ExtendedColorType::Rgb8,
        (4, 8) => ExtendedColorType::Rgba8,
        (1, _) => ExtendedColorType::L16,
        (3, _) => ExtendedColorType::Rgb16,
        _ => ExtendedColorType::Rgba16,
    };
    let alpha = |i: usize| r.channels == 4 && i % 4 == 3;
    let bytes: Vec<u8> = if options.png_bits == 8 {
        r.data
            .iter()
            .enumerate()
            // Alpha is never sRGB-encoded.
            .map(|(i, &v)| {
                (png_value(v, if alpha(i) { Encoding::Display } else { encoding }, options) * 255.0).round() as u8
            })
            .collect()
    } else {
        r.data
            .iter()
            .enumerate()
            .flat_map(|(i, &v)| {
                let q = (png_value(v, if alpha(i) { Encoding::Display } else { encoding }, options) * 65535.0).round()
                    as u16;
                q.to_ne_bytes()
            })
            .collect()
    };
    let mut w = BufWriter::new(file);
    PngEncoder::new(&mut w).write_image(&bytes, r.width, r.height, color).map_err(|e| ("PNG", e.to_string()))?;
    w.flush().map_err(|e| ("PNG", e.to_string()))
}

const EXR_NAMES: [&[&str]; 5] = [&[], &["Y"], &[], &["R", "G", "B"], &["R", "G", "B", "A"]];

fn write_exr(file: &mut std::fs::File, r: &Raster) -> Result<(), (&'static str, String)> {
    use exr::prelude::*;
    let n = r.channels as usize;
    let channels: Vec<AnyChannel<FlatSamples>> = EXR_NAMES[n]
        .iter()
        .enumerate()
        .map(|(c, name)| AnyChannel::new(*name, FlatSamples::F32(r.data.iter().skip(c).step_by(n).copied().collect())))
        .collect();
    let size = (r.width as usize, r.height as usize);
    let layer = Layer::new(
        size,
        LayerAttributes::named("flowmc"),
        exr::image::Encoding::FAST_LOSSLESS,
        AnyChannels::sort(channels.into()),
    );
    let image = Image::from_layer(layer);
    let mut w = BufWriter::new(file);
    image.write().to_buffered(&mut w).map_err(|e| ("EXR", e.to_string()))?;
    w.flush().map_err(|e| ("EXR", e.to_string()))
}

/// Reads a PNG (values scaled to [0, 1], not decoded) or an EXR (raw floats) back.
pub fn read_image(path: &Path) -> Result<Raster, OutputError> {
    let err = |message: String| OutputError::Read { path: path.to_owned(), message };
    match format_of(path)? {
        Format::Png => {
            let img = image::ImageReader::open(path)
                .map_err(|e| err(e.to_string()))?
                .decode()
                .map_err(|e| err(e.to_string()))?;
            let (w, h) = (img.width(), img.height());
            let channels = u32::from(img.color().channel_count());
            let data: Vec<f32> = match img {
                image::DynamicImage::ImageLuma8(b) => b.into_raw().into_iter().map(|v| v as f32 / 255.0).collect(),
                image::DynamicImage::ImageRgb8(b) => b.into_raw().into_iter().map(|v| v as f32 / 255.0).collect(),
                image::DynamicImage::ImageRgba8(b) => b.into_raw().into_iter().map(|v| v as f32 / 255.0).collect(),
                image::DynamicImage::ImageLuma16(b) => b.into_raw().into_iter().map(|v| v as f32 / 65535.0).collect(),
                image::DynamicImage::ImageRgb16(b) => b.into_raw().into_iter().map(|v| v as f32 / 65535.0).collect(),
                image::DynamicImage::ImageRgba16(b) => b.into_raw().into_iter().map(|v| v as f32 / 65535.0).collect(),
                other => return Err(err(format!("unsupported PNG color type {:?}", other.color()))),
            };
            Ok(Raster { width: w, height: h, channels, data })
        }
        Format::Svg | Format::Pdf => Err(err("a vector file is not read back as an image".into())),
        Format::Exr => {
            use exr::prelude::*;
            let image = read()
                .no_deep_data()
                .largest_resolution_level()
                .all_channels()
                .first_valid_layer()
                .all_attributes()
                .from_file(path)
                .map_err(|e| err(e.to_string()))?;
            let layer = image.layer_data;
            let (w, h) = (layer.size.width(), layer.size.height());
            let by_name = |name: &str| layer.channel_data.list.iter().find(|c| c.name.to_string() == name);
            let names = [&["R", "G", "B", "A"][..], &["R", "G", "B"], &["Y"]]
                .into_iter()
                .find(|names| names.iter().all(|n| by_name(n).is_some()))
                .ok_or_else(|| err("no Y, RGB or RGBA channels".into()))?;
            let planes: Vec<Vec<f32>> =
                names.iter().map(|n| by_name(n).expect("checked").sample_data.values_as_f32().collect()).collect();
            let n = names.len();
            let mut data = vec![0.0; w * h * n];
            for (c, plane) in planes.iter().enumerate() {
                for (i, v) in plane.iter().enumerate() {
                    data[i * n + c] = *v;
                }
            }
            Ok(Raster { width: w as u32, height: h as u32, channels: n as u32, data })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(w: u32, h: u32, c: u32) -> Raster {
        let mut r = Raster::new(w, h, c);
        let n = r.data.len();
        for (i, v) in r.data.iter_mut().enumerate() {
            *v = i as f32 / (n - 1) as f32;
        }
        r
    }

    #[test]
    fn png_round_trips_at_8_and_16_bits_gray_rgb_rgba() {
        let dir = tempfile::tempdir().unwrap();
        for c in [1, 3, 4] {
            for bits in [8u8, 16] {
                let r = ramp(7, 5, c);
                let p = dir.path().join(format!("r{c}_{bits}.png"));
                write_image(&p, &r, Encoding::Display, WriteOptions { png_bits: bits, linear: false }).unwrap();
                let back = read_image(&p).unwrap();
                assert_eq!((back.width, back.height, back.channels), (7, 5, c));
                let step = if bits == 8 { 255.0 } else { 65535.0 };
                for (a, b) in r.data.iter().zip(&back.data) {
                    assert!((a - b).abs() <= 0.5 / step + 1e-7, "{c}ch {bits}bit: {a} vs {b}");
                }
            }
        }
    }

    #[test]
    fn radiometric_png_is_srgb_encoded_unless_linear() {
        let dir = tempfile::tempdir().unwrap();
        let r = Raster { width: 2, height: 1, channels: 1, data: vec![0.18, 0.5] };
        let p = dir.path().join("srgb.png");
        write_image(&p, &r, Encoding::Radiometric, WriteOptions { png_bits: 16, linear: false }).unwrap();
        let back = read_image(&p).unwrap();
        assert!((back.data[0] - srgb_encode(0.18)).abs() < 1e-4 && (srgb_encode(0.18) - 0.4614).abs() < 1e-3);
        assert!((srgb_decode(back.data[1]) - 0.5).abs() < 1e-4);
        write_image(&p, &r, Encoding::Radiometric, WriteOptions { png_bits: 16, linear: true }).unwrap();
        assert!((read_image(&p).unwrap().data[0] - 0.18).abs() < 1e-4);
    }

    #[test]
    fn png_clamps_and_zeroes_nan() {
        let dir = tempfile::tempdir().unwrap();
        let r = Raster { width: 3, height: 1, channels: 1, data: vec![-1.0, f32::NAN, 7.0] };
        let p = dir.path().join("c.png");
        write_image(&p, &r, Encoding::Display, WriteOptions::default()).unwrap();
        assert_eq!(read_image(&p).unwrap().data, vec![0.0, 0.0, 1.0]);
    }

    #[test]
    fn exr_round_trips_raw_floats_exactly() {
        let dir = tempfile::tempdir().unwrap();
        for c in [1, 3, 4] {
            let mut r = ramp(9, 4, c);
            r.data[0] = 12.5; // beyond [0, 1]: EXR keeps raw values
            r.data[1] = -0.25;
            let p = dir.path().join(format!("r{c}.exr"));
            write_image(&p, &r, Encoding::Radiometric, WriteOptions::default()).unwrap();
            assert_eq!(read_image(&p).unwrap(), r);
        }
    }

    #[cfg(unix)]
    #[test]
    fn outputs_get_the_usual_file_mode() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("plain");
        std::fs::write(&plain, b"x").unwrap();
        let out = dir.path().join("o.png");
        write_image(&out, &ramp(2, 2, 1), Encoding::Display, WriteOptions::default()).unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&out), mode(&plain));
    }

    #[test]
    fn a_missing_folder_is_named_not_the_temporary_file() {
        // Regression: the error named ".flowmc-XXXX.tmp" in the folder.
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("no/such/fig.png");
        for e in [check_writable(&out).unwrap_err(), write_atomic(&out, |_| Ok(())).unwrap_err()] {
            let m = e.to_string();
            assert!(m.contains("its folder") && m.contains("no/such does not exist"), "{m}");
            assert!(!m.contains(".flowmc-"), "{m}");
        }
    }

    #[test]
    fn failed_writes_leave_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        let r = ramp(4, 4, 1);
        // Missing folder.
        let p = dir.path().join("missing/out.png");
        let e = write_image(&p, &r, Encoding::Display, WriteOptions::default()).unwrap_err();
        assert!(e.to_string().starts_with(&format!("{}: cannot write", p.display())), "{e}");
        // Target is a folder.
        std::fs::create_dir(dir.path().join("d.png")).unwrap();
        let e = write_image(&dir.path().join("d.png"), &r, Encoding::Display, WriteOptions::default()).unwrap_err();
        assert!(e.to_string().contains("cannot write"), "{e}");
        // An encoder failing half way: the existing file stays as it was, no temp file stays.
        let p = dir.path().join("keep.png");
        std::fs::write(&p, b"old").unwrap();
        let e = write_atomic(&p, |f| {
            f.write_all(b"partial").unwrap();
            Err(("PNG", "boom".into()))
        })
        .unwrap_err();
        assert!(e.to_string().contains("boom"));
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        let mut names: Vec<_> =
            std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        names.sort();
        assert_eq!(names, ["d.png", "keep.png"]);
        // Unknown format and bad sizes are errors before anything is written.
        assert!(
            write_image(&dir.path().join("x.jpg"), &r, Encoding::Display, WriteOptions::default())
                .unwrap_err()
                .to_string()
                .contains("unsupported output format")
        );
        let bad = Raster { width: 4, height: 4, channels: 1, data: vec![0.0; 3] };
        assert!(write_image(&dir.path().join("x.png"), &bad, Encoding::Display, WriteOptions::default()).is_err());
        assert!(!dir.path().join("x.png").exists());
    }
}
