//! NetCDF files (`.nc`: classic CDF-1/2/5 and NetCDF-4/HDF5), as ocean and
//! atmosphere models write them, after the CF conventions. Read with the
//! pure-Rust `netcdf-reader` crate (no libnetcdf or libhdf5, so one binary
//! runs on cluster nodes that have neither; the georust `netcdf` crate needs
//! the C libraries).
//!
//! The velocity is a pair of variables: the ones `[field] vectors = "U,V"`
//! names, else the first pair of CF standard names found (eastward/northward
//! sea water velocity, their surface and geostrophic forms, eastward/northward
//! wind, x/y wind, sea water x/y velocity), else the first pair of common
//! names (u/v, U/V, uo/vo, ugos/vgos, u10/v10, water_u/water_v). Their last
//! two dimensions are y and x; a leading dimension that is time (named so,
//! `axis = "T"`, or unlimited) takes `[field] time`, any other (depth, level)
//! takes `[field] level` (default 0: the surface, in ocean files). Coordinates: the 1D
//! coordinate variables of the two dimensions (a rectilinear grid; a
//! decreasing axis such as latitude from the north is turned around), or the
//! 2D variables the `coordinates` attribute names (a curvilinear grid, read
//! as its quads), else node indices. `_FillValue`, `missing_value` and NaN
//! (CF masking, with `scale_factor`/`add_offset` unpacked) are "no flow
//! here": the cells around such nodes are left out of the mesh, so that
//! land and bodies are holes where streamlines stop.

use std::path::Path;

use netcdf_reader::{NcFile, NcSliceInfo, NcSliceInfoElem, NcVariable};

use super::{Loaded, Options};
use super::{cells, grid_rect};
use crate::field::FieldError;

/// CF standard names of velocity pairs, in order of preference.
const STANDARD_PAIRS: &[(&str, &str)] = &[
    ("eastward_sea_water_velocity", "northward_sea_water_velocity"),
    ("surface_eastward_sea_water_velocity", "surface_northward_sea_water_velocity"),
    ("surface_geostrophic_eastward_sea_water_velocity", "surface_geostrophic_northward_sea_water_velocity"),
    ("sea_water_x_velocity", "sea_water_y_velocity"),
    ("eastward_wind", "northward_wind"),
    ("x_wind", "y_wind"),
];

/// Common variable names of velocity pairs.
const NAME_PAIRS: &[(&str, &str)] =
    &[("u", "v"), ("U", "V"), ("uo", "vo"), ("ugos", "vgos"), ("u10", "v10"), ("water_u", "water_v")];

pub(super) fn load(path: &Path, opts: &Options) -> Result<Loaded, FieldError> {
    let err = |m: String| FieldError::file(path, m);
    let bytes = super::common::read_file(path)?;
    let file = NcFile::from_bytes(&bytes).map_err(|e| err(format!("not a readable NetCDF file: {e}")))?;
    let vars = file.variables().map_err(|e| err(format!("NetCDF: {e}")))?;
    let find = |name: &str| vars.iter().find(|v| v.name() == name);
    let standard = |v: &NcVariable| v.attribute("standard_name").and_then(|a| a.value.as_string());
    let listing = || {
        let names: Vec<String> = vars.iter().filter(|v| v.ndim() >= 2).map(|v| format!("'{}'", v.name())).collect();
        if names.is_empty() { "none".to_string() } else { names.join(", ") }
    };
    let (u, v) = if let Some(want) = &opts.vectors {
        let parts: Vec<&str> = want.split(',').map(str::trim).collect();
        let [a, b] = parts[..] else {
            return Err(err(format!(
                "[field] vectors = \"{want}\": a NetCDF velocity is two variables, \"U,V\" (variables: {})",
                listing()
            )));
        };
        match (find(a), find(b)) {
            (Some(u), Some(v)) => (u, v),
            _ => return Err(err(format!("no variables '{a}' and '{b}' (variables: {})", listing()))),
        }
    } else {
        let by_standard = STANDARD_PAIRS.iter().find_map(|(a, b)| {
            let u = vars.iter().find(|v| standard(v).as_deref() == Some(a))?;
            let v = vars.iter().find(|v| standard(v).as_deref() == Some(b))?;
            Some((u, v))
        });
        let by_name = || NAME_PAIRS.iter().find_map(|(a, b)| Some((find(a)?, find(b)?)));
        by_standard.or_else(by_name).ok_or_else(|| {
            err(format!(
                "no velocity variables (CF standard names such as eastward_sea_water_velocity, or u/v, uo/vo, ...): \
                 name them with [field] vectors = \"U,V\" (variables: {})",
                listing()
            ))
        })?
    };
    let dims = u.dimensions();
    if dims.len() < 2 {
        return Err(err(format!("variable '{}' has {} dimensions, 2 or more needed (…, y, x)", u.name(), dims.len())));
    }
    if v.dimensions() != dims {
        return Err(err(format!("variables '{}' and '{}' have different dimensions", u.name(), v.name())));
    }
    let (ny, nx) = (dims[dims.len() - 2].size as usize, dims[dims.len() - 1].size as usize);
    if nx < 2 || ny < 2 {
        return Err(err(format!("'{}' is {ny} x {nx} (y, x): at least 2 x 2 nodes needed", u.name())));
    }
    // Leading dimensions: time takes [field] time, the others index 0.
    let mut sel = Vec::new();
    let mut time_used = false;
    let mut level_used = false;
    for d in &dims[..dims.len() - 2] {
        let coord = find(&d.name);
        let is_time = d.is_unlimited
            || d.name.to_ascii_lowercase().contains("time")
            || coord.and_then(|c| c.attribute("axis")).and_then(|a| a.value.as_string()).as_deref() == Some("T");
        let k = if is_time && !time_used {
            time_used = true;
            if opts.time as u64 >= d.size {
                return Err(err(format!("time step {} out of range: '{}' has {}", opts.time, d.name, d.size)));
            }
            opts.time as u64
        } else {
            if opts.level as u64 >= d.size {
                return Err(err(format!("level {} out of range: '{}' has {}", opts.level, d.name, d.size)));
            }
            level_used = true;
            opts.level as u64
        };
        sel.push(NcSliceInfoElem::Index(k));
    }
    if opts.level > 0 && !level_used {
        return Err(err(format!("level {}: '{}' has no depth or level dimension", opts.level, u.name())));
    }
    if opts.time > 0 && !time_used {
        return Err(err(format!("time step {}: '{}' has no time dimension", opts.time, u.name())));
    }
    sel.push(NcSliceInfoElem::Slice { start: 0, end: u64::MAX, step: 1 });
    sel.push(NcSliceInfoElem::Slice { start: 0, end: u64::MAX, step: 1 });
    let info = NcSliceInfo { selections: sel };
    let read = |var: &NcVariable| -> Result<Vec<f64>, FieldError> {
        let a = file
            .read_variable_slice_unpacked_masked(var.name(), &info)
            .map_err(|e| err(format!("variable '{}': {e}", var.name())))?;
        if a.len() != nx * ny {
            return Err(err(format!("variable '{}': read {} values, {nx} x {ny} expected", var.name(), a.len())));
        }
        Ok(a.iter().copied().collect())
    };
    let (uu, vv) = (read(u)?, read(v)?);
    // Coordinates: 1D coordinate variables, else the 2D `coordinates`, else indices.
    let axis = |d: &netcdf_reader::NcDimension| -> Result<Option<Vec<f64>>, FieldError> {
        let Some(c) = find(&d.name).filter(|c| c.ndim() == 1) else { return Ok(None) };
        let a = file.read_variable_as_f64(c.name()).map_err(|e| err(format!("coordinate '{}': {e}", c.name())))?;
        Ok(Some(a.iter().copied().collect()))
    };
    let (dy, dx) = (&dims[dims.len() - 2], &dims[dims.len() - 1]);
    let two_d = u.attribute("coordinates").and_then(|a| a.value.as_string()).and_then(|names| {
        let cs: Vec<&NcVariable> = names.split_whitespace().filter_map(find).filter(|c| c.ndim() == 2).collect();
        let by = |keys: &[&str]| {
            cs.iter().copied().find(|c| {
                let n = c.name().to_ascii_lowercase();
                let s = standard(c).unwrap_or_default();
                keys.iter().any(|k| n.starts_with(k) || s == *k)
            })
        };
        Some((by(&["lon", "longitude", "x", "nav_lon"])?, by(&["lat", "latitude", "y", "nav_lat"])?))
    });
    let valid = |k: usize| uu[k].is_finite() && vv[k].is_finite();
    if let Some((cx, cy)) = two_d {
        let xs = file.read_variable_as_f64(cx.name()).map_err(|e| err(format!("coordinate '{}': {e}", cx.name())))?;
        let ys = file.read_variable_as_f64(cy.name()).map_err(|e| err(format!("coordinate '{}': {e}", cy.name())))?;
        if xs.len() != nx * ny || ys.len() != nx * ny {
            return Err(err(format!("2D coordinates '{}', '{}' are not {ny} x {nx}", cx.name(), cy.name())));
        }
        let points: Vec<[f64; 3]> = xs.iter().zip(ys.iter()).map(|(&x, &y)| [x, y, 0.0]).collect();
        return Ok(Loaded::Mesh(masked_quads(path, points, &uu, &vv, nx, ny, &valid, u.name())?));
    }
    let xs = axis(dx)?.unwrap_or_else(|| (0..nx).map(|i| i as f64).collect());
    let ys = axis(dy)?.unwrap_or_else(|| (0..ny).map(|j| j as f64).collect());
    if xs.len() != nx || ys.len() != ny {
        return Err(err("coordinate variables do not match the velocity's dimensions".into()));
    }
    if (0..nx * ny).all(valid) {
        return grid_rect(path, xs, ys, &uu, &vv).map(Loaded::Rect);
    }
    let points: Vec<[f64; 3]> = (0..nx * ny).map(|k| [xs[k % nx], ys[k / nx], 0.0]).collect();
    Ok(Loaded::Mesh(masked_quads(path, points, &uu, &vv, nx, ny, &valid, u.name())?))
}

/// The quads of an nx × ny lattice whose four corners all have a velocity.
#[allow(clippy::too_many_arguments)]
fn masked_quads(
    path: &Path,
    points: Vec<[f64; 3]>,
    u: &[f64],
    v: &[f64],
    nx: usize,
    ny: usize,
    valid: &dyn Fn(usize) -> bool,
    name: &str,
) -> Result<crate::field::RawMesh, FieldError> {
    let (_, polys) = cells::lattice([nx, ny, 1], None).map_err(|m| FieldError::file(path, m))?;
    let mut keep = cells::Polygons { corners: Vec::new(), offsets: vec![0], source: Vec::new() };
    for k in 0..polys.source.len() {
        let c = &polys.corners[polys.offsets[k]..polys.offsets[k + 1]];
        if c.iter().all(|&i| valid(i as usize)) {
            keep.corners.extend_from_slice(c);
            keep.offsets.push(keep.corners.len());
            keep.source.push(k);
        }
    }
    if keep.source.is_empty() {
        return Err(FieldError::file(path, format!("'{name}' is masked (fill value or NaN) everywhere")));
    }
    let vectors: Vec<[f64; 3]> =
        u.iter().zip(v).map(|(&a, &b)| if a.is_finite() && b.is_finite() { [a, b, 0.0] } else { [0.0; 3] }).collect();
    Ok(cells::mesh(points, keep, vectors, false, 2, name))
}
