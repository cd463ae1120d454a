//! Built-in 3D fields, seen through a slice (`[field] analytic = NAME`,
//! `slice = { axis, at }`): the in-plane components on the plane across
//! `axis` at the fraction `at` of the box, sampled onto a grid of
//! `resolution` nodes along the slice's longer side (bilinear between
//! nodes, as file grids are), so topology and placement see a grid field.
//!
//! - `borromean_rings`: the initial condition of the BORRO run of Candelaresi
//!   & Brandenburg 2011 ("Decay of helical and nonhelical magnetic knots",
//!   Phys. Rev. E 84, 016406), the field behind the paper's Fig. 1: three flux
//!   tubes along three mutually orthogonal ellipses that form Borromean rings
//!   (semi-axes `major` 2.5 and `minor` 1, as in their Pencil Code setup; box
//!   [−π, π]³), each with an axial field `b0`·exp(−ρ²/`radius`²) at distance ρ
//!   from its ellipse and an optional azimuthal `twist` (field lines turn
//!   `twist` radians per tube radius of length). Their setup uses a near
//!   top-hat tanh profile of diameter 0.6; the Gaussian with `radius` 0.15
//!   falls to 2 % at 0.3, the same tube, and stays inside the ellipses'
//!   smallest radius of curvature (minor²/major = 0.4), beyond which the
//!   nearest point on the curve jumps.
//! - `flux_ring`: one such tube along a circle of radius `R` in the z = 0
//!   plane, box [−2, 2]³.
//! - `abc`: the Arnold–Beltrami–Childress flow u = A sin z + C cos y,
//!   v = B sin x + A cos z, w = C sin y + B cos x, box [0, 2π]³.
//!
//! An axial tube field f(ρ)·t̂ (t̂ the unit tangent at the nearest point of
//! the curve) is divergence-free: ∇f is normal to the curve there, and
//! ∇·t̂ = (dt̂/ds)·∇s = κ n̂·t̂/(1 − κ n̂·ρ) = 0. The twist term is exactly
//! divergence-free on the ring and to first order on the ellipses (tests
//! check ∇·B by central differences that shrink like h²).

use std::collections::BTreeMap;
use std::f64::consts::PI;

use glam::{DVec2, DVec3};

use super::{Domain, FieldError, Grid, SliceAxis};

struct Builtin3 {
    name: &'static str,
    /// xmin, ymin, zmin, xmax, ymax, zmax.
    bbox: [f64; 6],
    params: &'static [(&'static str, f64)],
}

const BUILTINS: &[Builtin3] = &[
    Builtin3 {
        name: "borromean_rings",
        bbox: [-PI, -PI, -PI, PI, PI, PI],
        params: &[("major", 2.5), ("minor", 1.0), ("radius", 0.15), ("b0", 1.0), ("twist", 0.0), ("resolution", 512.0)],
    },
    Builtin3 {
        name: "flux_ring",
        bbox: [-2.0, -2.0, -2.0, 2.0, 2.0, 2.0],
        params: &[("R", 1.0), ("radius", 0.15), ("b0", 1.0), ("twist", 0.0), ("resolution", 512.0)],
    },
    Builtin3 {
        name: "abc",
        bbox: [0.0, 0.0, 0.0, 2.0 * PI, 2.0 * PI, 2.0 * PI],
        params: &[("A", 1.0), ("B", 1.0), ("C", 1.0), ("resolution", 512.0)],
    },
];

/// Whether `name` is a built-in 3D field.
pub fn is_3d(name: &str) -> bool {
    BUILTINS.iter().any(|b| b.name == name)
}

/// The names of the built-in 3D fields.
pub fn names() -> Vec<&'static str> {
    BUILTINS.iter().map(|b| b.name).collect()
}

/// A built-in 3D field with its parameter values.
#[derive(Clone, Debug)]
pub struct Field3 {
    name: &'static str,
    bbox: [f64; 6],
    p: Vec<f64>,
    /// Sampled ellipses (or the circle) of the tube fields: per curve, its
    /// points at equal parameter steps, for the nearest-point search.
    curves: Vec<Curve>,
}

/// A closed curve c(t), t in [0, 2π), given by its centre axes: c(t) =
/// e1·cos t + e2·sin t (an ellipse with semi-axes |e1|, |e2|).
#[derive(Clone, Copy, Debug)]
struct Curve {
    e1: DVec3,
    e2: DVec3,
}

/// A slice's point to its 3D point and the two components kept.
type PlaneMap = dyn Fn(DVec2) -> (DVec3, [usize; 2]) + Sync;

/// Samples of the parameter for the coarse nearest-point search.
const COARSE: usize = 48;

impl Curve {
    fn at(&self, t: f64) -> DVec3 {
        self.e1 * t.cos() + self.e2 * t.sin()
    }
    fn d1(&self, t: f64) -> DVec3 {
        -self.e1 * t.sin() + self.e2 * t.cos()
    }
    fn d2(&self, t: f64) -> DVec3 {
        -self.at(t)
    }
    /// The parameter of the point nearest `p`: a coarse scan, then Newton
    /// steps on d/dt |c(t) − p|² = 0.
    fn nearest(&self, p: DVec3) -> f64 {
        let mut best = (f64::INFINITY, 0.0);
        for k in 0..COARSE {
            let t = 2.0 * PI * k as f64 / COARSE as f64;
            let d = (self.at(t) - p).length_squared();
            if d < best.0 {
                best = (d, t);
            }
        }
        let mut t = best.1;
        for _ in 0..8 {
            let r = self.at(t) - p;
            let g = r.dot(self.d1(t));
            let h = self.d1(t).length_squared() + r.dot(self.d2(t));
            if h <= 0.0 {
                break;
            }
            let step = (g / h).clamp(-0.2, 0.2);
            t -= step;
            if step.abs() < 1e-13 {
                break;
            }
        }
        t
    }
}

impl Field3 {
    pub fn new(name: &str, params: &BTreeMap<String, f64>) -> Result<Field3, FieldError> {
        let b = BUILTINS.iter().find(|b| b.name == name).ok_or_else(|| {
            FieldError::Invalid(format!("[field] analytic = {name:?}: not a 3D field ({})", names().join(", ")))
        })?;
        super::analytic::check_params(name, b.params, params, ", and slice")?;
        let get = |k: &str| params.get(k).copied().unwrap_or_else(|| b.params.iter().find(|p| p.0 == k).unwrap().1);
        let p: Vec<f64> = b.params.iter().map(|(n, _)| get(n)).collect();
        let res = get("resolution");
        if !(16.0..=4096.0).contains(&res) {
            return Err(FieldError::Invalid(format!("[field] resolution = {res}: must be in [16, 4096] nodes")));
        }
        let positive = |k: &str| {
            let v = get(k);
            if v > 0.0 { Ok(v) } else { Err(FieldError::Invalid(format!("[field] {k} = {v}: must be > 0"))) }
        };
        let curves = match b.name {
            "borromean_rings" => {
                let (ma, mi) = (positive("major")?, positive("minor")?);
                positive("radius")?;
                // Major axes along x, z and y; minor axes along y, x and z.
                vec![
                    Curve { e1: DVec3::new(0.0, mi, 0.0), e2: DVec3::new(ma, 0.0, 0.0) },
                    Curve { e1: DVec3::new(mi, 0.0, 0.0), e2: DVec3::new(0.0, 0.0, ma) },
                    Curve { e1: DVec3::new(0.0, 0.0, mi), e2: DVec3::new(0.0, ma, 0.0) },
                ]
            }
            "flux_ring" => {
                let r = positive("R")?;
                positive("radius")?;
                vec![Curve { e1: DVec3::new(r, 0.0, 0.0), e2: DVec3::new(0.0, r, 0.0) }]
            }
            _ => Vec::new(),
        };
        Ok(Field3 { name: b.name, bbox: b.bbox, p, curves })
    }

    fn param(&self, k: &str) -> f64 {
        let b = BUILTINS.iter().find(|b| b.name == self.name).expect("a built-in");
        self.p[b.params.iter().position(|p| p.0 == k).expect("a parameter")]
    }

    /// The field at `q`.
    pub fn eval(&self, q: DVec3) -> DVec3 {
        match self.name {
            "abc" => {
                let (a, b, c) = (self.p[0], self.p[1], self.p[2]);
                DVec3::new(a * q.z.sin() + c * q.y.cos(), b * q.x.sin() + a * q.z.cos(), c * q.y.sin() + b * q.x.cos())
            }
            _ => {
                let (radius, b0, twist) = (self.param("radius"), self.param("b0"), self.param("twist"));
                let mut v = DVec3::ZERO;
                for c in &self.curves {
                    let t = c.nearest(q);
                    let rho = q - c.at(t);
                    let r2 = rho.length_squared();
                    let profile = b0 * (-r2 / (radius * radius)).exp();
                    if profile < 1e-300 {
                        continue;
                    }
                    let d1 = c.d1(t);
                    let tangent = d1.normalize();
                    // Azimuthal twist, `twist` radians per tube radius along
                    // it, scaled by 1/(1 − κ·ρ) (κ the curvature vector): the
                    // poloidal field of a torus, divergence-free on a circle,
                    // to first order in the curvature's change elsewhere.
                    let c2 = c.d2(t);
                    let kappa = (c2 - tangent * c2.dot(tangent)) / d1.length_squared();
                    let stretch = 1.0 / (1.0 - kappa.dot(rho)).max(1e-3);
                    v += (tangent + tangent.cross(rho) * (twist / radius * stretch)) * profile;
                }
                v
            }
        }
    }

    /// The box [xmin, ymin, zmin, xmax, ymax, zmax].
    pub fn bbox(&self) -> [f64; 6] {
        self.bbox
    }

    /// The in-plane field on the slice across `axis` at the fraction `at`
    /// of the box, as a grid (the same component convention as file grids:
    /// z → (x, y; u, v), x → (y, z; v, w), y → (x, z; u, w)).
    pub fn slice(&self, axis: SliceAxis, at: f64) -> Result<Grid, FieldError> {
        let b = self.bbox;
        let (dom, plane): (Domain, Box<PlaneMap>) = match axis {
            SliceAxis::Z => {
                let z = b[2] + at * (b[5] - b[2]);
                (Domain::new(b[0], b[1], b[3], b[4]), Box::new(move |p| (DVec3::new(p.x, p.y, z), [0, 1])))
            }
            SliceAxis::X => {
                let x = b[0] + at * (b[3] - b[0]);
                (Domain::new(b[1], b[2], b[4], b[5]), Box::new(move |p| (DVec3::new(x, p.x, p.y), [1, 2])))
            }
            SliceAxis::Y => {
                let y = b[1] + at * (b[4] - b[1]);
                (Domain::new(b[0], b[2], b[3], b[5]), Box::new(move |p| (DVec3::new(p.x, y, p.y), [0, 2])))
            }
        };
        let res = self.param("resolution") as usize;
        let long = dom.width().max(dom.height());
        let nx = ((res as f64 * dom.width() / long).round() as usize).max(2);
        let ny = ((res as f64 * dom.height() / long).round() as usize).max(2);
        let row = |j: usize| -> Vec<DVec2> {
            (0..nx)
                .map(|i| {
                    let p = dom.min()
                        + DVec2::new(
                            dom.width() * i as f64 / (nx - 1) as f64,
                            dom.height() * j as f64 / (ny - 1) as f64,
                        );
                    let (q, c) = plane(p);
                    let v = self.eval(q).to_array();
                    DVec2::new(v[c[0]], v[c[1]])
                })
                .collect()
        };
        // Rows on all cores (each node on its own: the same grid on any count).
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, ny);
        let chunks: Vec<Vec<DVec2>> = std::thread::scope(|scope| {
            let row = &row;
            let handles: Vec<_> = (0..threads)
                .map(|t| scope.spawn(move || (t * ny / threads..(t + 1) * ny / threads).flat_map(row).collect()))
                .collect();
            handles.into_iter().map(|h| h.join().expect("slice worker")).collect()
        });
        let nodes: Vec<DVec2> = chunks.into_iter().flatten().collect();
        Grid::new(nx, ny, dom, nodes)
            .map_err(|m| FieldError::Invalid(format!("[field] analytic = {:?}: {m}", self.name)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(name: &str, params: &[(&str, f64)]) -> Field3 {
        Field3::new(name, &params.iter().map(|(k, v)| (k.to_string(), *v)).collect()).unwrap()
    }

    /// max |∇·B| · radius / b0 over points within two tube radii of the
    /// curves, by central differences of step `h`.
    fn divergence(f: &Field3, h: f64) -> f64 {
        let radius = f.param("radius");
        let mut worst = 0.0f64;
        for (ci, c) in f.curves.iter().enumerate() {
            for k in 0..600u32 {
                let r = crate::rng::rand4(11, k, ci as u32, 0);
                let t = 2.0 * PI * r[0] as f64;
                // A random offset of up to two radii, normal to the curve.
                let tan = c.d1(t).normalize();
                let n1 = tan.any_orthonormal_vector();
                let n2 = tan.cross(n1);
                let a = 2.0 * PI * r[1] as f64;
                let q = c.at(t) + (n1 * a.cos() + n2 * a.sin()) * (2.0 * radius * r[2] as f64);
                let d = |e: DVec3, i: usize| {
                    (f.eval(q + e * h).to_array()[i] - f.eval(q - e * h).to_array()[i]) / (2.0 * h)
                };
                let div = d(DVec3::X, 0) + d(DVec3::Y, 1) + d(DVec3::Z, 2);
                worst = worst.max(div.abs() * radius);
            }
        }
        worst
    }

    #[test]
    fn tube_fields_are_divergence_free_to_discretization_accuracy() {
        // Central differences err by O(h²): the divergence left must shrink
        // about a hundredfold when h does tenfold, so it is discretization.
        for (name, twist) in [("borromean_rings", 0.0), ("flux_ring", 0.0), ("flux_ring", 1.0)] {
            let f = field(name, &[("twist", twist)]);
            let (d1, d2) = (divergence(&f, 1e-2), divergence(&f, 1e-3));
            assert!(d2 < 1e-3, "{name} twist {twist}: max |div B| radius / b0 = {d2}");
            assert!(d1 / d2 > 30.0, "{name} twist {twist}: {d1} -> {d2} does not fall like h²");
        }
        // ABC is divergence-free exactly.
        let abc = field("abc", &[]);
        let b = abc.bbox();
        let mut worst = 0.0f64;
        for k in 0..200u32 {
            let r = crate::rng::rand4(12, k, 0, 0);
            let q = DVec3::new(b[0], b[1], b[2]) + DVec3::new(r[0] as f64, r[1] as f64, r[2] as f64) * (b[3] - b[0]);
            let h = 1e-4;
            let d = |e: DVec3, i: usize| {
                (abc.eval(q + e * h).to_array()[i] - abc.eval(q - e * h).to_array()[i]) / (2.0 * h)
            };
            worst = worst.max((d(DVec3::X, 0) + d(DVec3::Y, 1) + d(DVec3::Z, 2)).abs());
        }
        assert!(worst < 1e-6, "abc: {worst}");
    }

    #[test]
    fn a_slice_holds_the_in_plane_components_at_its_plane() {
        let f = field("abc", &[("resolution", 64.0)]);
        // x-slice at 1/4 of [0, 2π]: x = π/2, components (v, w) over (y, z).
        let g = f.slice(SliceAxis::X, 0.25).unwrap();
        use crate::field::VectorField;
        let (y, z) = (1.0, 2.0);
        let v = g.sample(DVec2::new(y, z)).unwrap();
        let want = f.eval(DVec3::new(PI / 2.0, y, z));
        assert!((v - DVec2::new(want.y, want.z)).length() < 0.01, "{v} vs {want}");
        assert_eq!(g.domain(), Domain::new(0.0, 0.0, 2.0 * PI, 2.0 * PI));
        // The ring lies in z = 0: its z = 1/2 slice circles around the origin.
        let ring = field("flux_ring", &[("resolution", 128.0)]).slice(SliceAxis::Z, 0.5).unwrap();
        let on = ring.sample(DVec2::new(1.0, 0.0)).unwrap();
        assert!(on.x.abs() < 1e-3 * on.length() && on.y.abs() > 0.9, "{on}");
    }

    #[test]
    fn bad_parameters_are_refused() {
        let p = |k: &str, v: f64| [(k.to_string(), v)].into_iter().collect::<BTreeMap<_, _>>();
        assert!(Field3::new("borromean_rings", &p("radius", 0.0)).is_err());
        assert!(Field3::new("flux_ring", &p("resolution", 1e6)).is_err());
        let e = Field3::new("abc", &p("D", 1.0)).unwrap_err().to_string();
        assert!(e.contains("unknown key 'D'"), "{e}");
    }
}
