//! The streamline interchange file, exactly:
//! `{"domain":[xmin,ymin,xmax,ymax], "lines":[{"points":[[x,y],...],
//! "fade":[f per point], "g_left":g, "g_right":g, "height":h,
//! "kind":"streamline"|"separatrix"}], "params":{...}}`.
//! Reading it back renders exactly those lines; a missing `fade`, `g_left`,
//! `g_right` or `height` is generated from the seed (fade by the rules of
//! fading.rs with the given fade distance). `"periodic":[x, y]` (written
//! only where true) says the domain is one period along those axes: lines
//! crossing those borders are cut there on reading (periodic.rs), and
//! renderers see across them.

use std::path::Path;

use glam::DVec2;
use serde::{Deserialize, Serialize};

use super::{LineKind, Streamline, Streamlines, attributes, fading};
use crate::field::Domain;

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileLine {
    points: Vec<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    fade: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    g_left: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    g_right: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    height: Option<f64>,
    #[serde(default = "default_kind")]
    kind: LineKind,
}

fn default_kind() -> LineKind {
    LineKind::Streamline
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    domain: [f64; 4],
    lines: Vec<FileLine>,
    #[serde(default, skip_serializing_if = "crate::field::not_periodic")]
    periodic: [bool; 2],
    #[serde(default)]
    params: serde_json::Value,
}

/// The JSON text of `lines`, with `params` recorded as given.
pub fn to_json(lines: &Streamlines, params: serde_json::Value) -> String {
    let d = lines.domain;
    let file = File {
        domain: [d.xmin, d.ymin, d.xmax, d.ymax],
        lines: lines
            .lines
            .iter()
            .map(|l| FileLine {
                points: l.points.iter().map(|p| [p.x, p.y]).collect(),
                fade: Some(l.fade.clone()),
                g_left: Some(l.g_left),
                g_right: Some(l.g_right),
                height: Some(l.height),
                kind: l.kind,
            })
            .collect(),
        periodic: lines.periodic,
        params,
    };
    serde_json::to_string(&file).expect("plain data serializes")
}

/// Parses an interchange file; `fade_fraction` (of the domain width) and
/// `seed` fill in what the file leaves out.
pub fn from_json(
    path: &Path,
    text: &str,
    fade_fraction: f64,
    d_sep_fraction: f64,
    seed: u32,
) -> Result<Streamlines, String> {
    from_json_in(path, text, fade_fraction, d_sep_fraction, super::Unit::Width, seed)
}

/// [`from_json`] with the fade and d_sep in `unit`.
pub fn from_json_in(
    path: &Path,
    text: &str,
    fade_fraction: f64,
    d_sep_fraction: f64,
    unit: super::Unit,
    seed: u32,
) -> Result<Streamlines, String> {
    let err = |m: String| format!("{}: {m}", path.display());
    let file: File = serde_json::from_str(text).map_err(|e| err(format!("line {}: {e}", e.line())))?;
    let [xmin, ymin, xmax, ymax] = file.domain;
    let domain = Domain::new(xmin, ymin, xmax, ymax);
    domain.check().map_err(err)?;
    let mut lines = Vec::with_capacity(file.lines.len());
    for (i, l) in file.lines.iter().enumerate() {
        let e = |m: String| err(format!("lines[{i}]: {m}"));
        if l.points.len() < 2 {
            return Err(e(format!("{} points (a line needs at least 2)", l.points.len())));
        }
        let points: Vec<DVec2> = l.points.iter().map(|p| DVec2::new(p[0], p[1])).collect();
        if let Some(k) = points.iter().position(|p| !p.is_finite()) {
            return Err(e(format!("points[{k}] is not finite")));
        }
        for (name, v) in [("g_left", l.g_left), ("g_right", l.g_right)] {
            if let Some(g) = v
                && !(0.0..=1.0).contains(&g)
            {
                return Err(e(format!("{name} = {g}: must be in [0, 1]")));
            }
        }
        if let Some(h) = l.height
            && !(h.is_finite() && h >= 0.0)
        {
            return Err(e(format!("height = {h}: must be finite and >= 0")));
        }
        let fade = match &l.fade {
            Some(f) if f.len() != points.len() => {
                return Err(e(format!("{} fade values for {} points", f.len(), points.len())));
            }
            Some(f) if f.iter().any(|v| !(0.0..=1.0).contains(v)) => {
                return Err(e("fade values must be in [0, 1]".into()));
            }
            Some(f) => f.clone(),
            None => Vec::new(),
        };
        let (gl, gr, h) = attributes(seed, i);
        lines.push(Streamline {
            points,
            fade,
            g_left: l.g_left.unwrap_or(gl),
            g_right: l.g_right.unwrap_or(gr),
            height: l.height.unwrap_or(h),
            kind: l.kind,
        });
    }
    // Lines may leave the domain (the renderers clip them), but a file whose
    // lines all miss it would render nothing of them.
    let meets_domain = |l: &Streamline| {
        let (lo, hi) = l
            .points
            .iter()
            .fold((DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)), |(a, b), p| (a.min(*p), b.max(*p)));
        lo.x <= domain.xmax && hi.x >= domain.xmin && lo.y <= domain.ymax && hi.y >= domain.ymin
    };
    if !lines.is_empty() && !lines.iter().any(meets_domain) {
        return Err(err(format!("every line lies outside the domain [{xmin}, {ymin}, {xmax}, {ymax}]")));
    }
    // Generate missing fades with the same rules as placement.
    let fade_len = unit.length(fade_fraction, &domain);
    let refs: Vec<(&[DVec2], bool)> =
        lines.iter().map(|l| (l.points.as_slice(), l.points.first() == l.points.last())).collect();
    let ends = fading::end_fade_lengths(&domain, &refs, fade_len, unit.length(d_sep_fraction, &domain));
    for (l, ends) in lines.iter_mut().zip(ends) {
        if l.fade.is_empty() {
            l.fade = if fade_len > 0.0 { fading::fade_values(&l.points, ends) } else { vec![1.0; l.points.len()] };
        }
    }
    let lines = Streamlines { domain, lines, periodic: [false, false] };
    Ok(if crate::field::not_periodic(&file.periodic) { lines } else { super::periodic::pieces(&lines, file.periodic) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_all_outside_the_domain_are_refused() {
        let text =
            r#"{"domain": [-1, -1, 1, 1], "lines": [{"points": [[5, 5], [6, 6]]}, {"points": [[-3, 0], [-2, 0]]}]}"#;
        let e = from_json(Path::new("l.json"), text, 0.1, 0.02, 1).unwrap_err();
        assert!(e.starts_with("l.json: every line lies outside the domain"), "{e}");
        // One line crossing the domain is enough, even with no point inside it.
        let text =
            r#"{"domain": [-1, -1, 1, 1], "lines": [{"points": [[5, 5], [6, 6]]}, {"points": [[-3, 0], [3, 0]]}]}"#;
        assert!(from_json(Path::new("l.json"), text, 0.1, 0.02, 1).is_ok());
    }

    #[test]
    fn round_trip_is_exact_and_missing_attributes_are_generated() {
        let d = Domain::new(-1.0, -1.0, 1.0, 1.0);
        let l = Streamline {
            // The middle y needs serde_json's float_roundtrip to come back
            // exactly (its fast parser was an ulp off here: a regression test).
            points: vec![DVec2::new(-1.0, 0.1), DVec2::new(0.0, 0.012315052829470473), DVec2::new(0.5, 0.3)],
            fade: vec![1.0, 0.7, 0.0],
            g_left: 0.25,
            g_right: 0.75,
            height: 0.05,
            kind: LineKind::Separatrix,
        };
        let s = Streamlines { domain: d, lines: vec![l], periodic: [false, false] };
        let text = to_json(&s, serde_json::json!({"d_sep": 0.02}));
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["domain"], serde_json::json!([-1.0, -1.0, 1.0, 1.0]));
        assert_eq!(v["lines"][0]["kind"], "separatrix");
        assert_eq!(v["lines"][0]["points"][1], serde_json::json!([0.0, 0.012315052829470473]));
        let back = from_json(Path::new("l.json"), &text, 0.1, 0.02, 1).unwrap();
        assert_eq!(back, s);

        let minimal = r#"{"domain":[0,0,1,1],"lines":[{"points":[[0,0.5],[0.5,0.5],[0.9,0.5]]}]}"#;
        let m = from_json(Path::new("m.json"), minimal, 0.1, 0.02, 7).unwrap();
        let l = &m.lines[0];
        assert_eq!(l.kind, LineKind::Streamline);
        assert_eq!((l.g_left, l.g_right, l.height), attributes(7, 0));
        assert_eq!(l.fade[0], 1.0, "starts on the border: not faded");
        assert_eq!(l.fade[2], 0.0, "ends inside: faded to 0");
    }

    #[test]
    fn bad_files_name_the_problem() {
        let p = Path::new("bad.json");
        for (text, needle) in [
            ("{", "bad.json: line 1"),
            (r#"{"domain":[0,0,1,1],"lines":[{"points":[[0,0]]}]}"#, "lines[0]: 1 points"),
            (r#"{"domain":[0,0,1,1],"lines":[{"points":[[0,0],[1,1]],"fade":[1]}]}"#, "1 fade values for 2 points"),
            (r#"{"domain":[0,0,1,1],"lines":[{"points":[[0,0],[1,1]],"g_left":2}]}"#, "g_left = 2"),
            (r#"{"domain":[0,0,0,1],"lines":[]}"#, "xmin < xmax"),
            (r#"{"domain":[0,0,1,1],"lines":[],"extra":1}"#, "unknown field `extra`"),
            (r#"{"domain":[0,0,1,1],"lines":[{"points":[[0,0],[1,1]],"kind":"curve"}]}"#, "unknown variant"),
        ] {
            let e = from_json(p, text, 0.1, 0.02, 1).unwrap_err();
            assert!(e.starts_with("bad.json: ") && e.contains(needle), "{e}");
        }
    }
}
