//! Built-in analytic fields by name, with their parameters, and user
//! expressions for (u, v) in x and y (parsed with the `exmex` crate, which
//! compiles an expression once into a flat form that evaluates quickly —
//! placement evaluates the field millions of times).
//!
//! | name | default domain | parameters (default) | what it shows |
//! |---|---|---|---|
//! | `center_saddle` | [-1,1]² | `a` (0.3) | Hamiltonian u = y, v = x² − a²: a center at (−a, 0), a saddle at (a, 0) with a homoclinic loop (the paper's strip scene) |
//! | `double_gyre` | [0,2]×[0,1] | `t` (0), `A` (0.1), `epsilon` (0.25), `omega` (2π/10) | Shadden et al.'s double gyre at time t |
//! | `four_centers` | [-1,1]² | — | u = sin(πx)cos(πy), v = −cos(πx)sin(πy): centers at (±½, ±½), saddles between |
//! | `source_sink` | [-1,1]² | `strength` (1), `swirl` (0.5), `core` (0.05) | a source at (−½, 0) and a sink at (½, 0) with swirl (spiral source and sink), regularized over `core` |
//! | `cellular` | [0,1]² | `k` (3) | u = sin(kπx)cos(kπy), v = −cos(kπx)sin(kπy): k×k cells |
//! | `stuart_vortex` | [−π,π]×[−π/2,π/2] | `rho` (0.5) | Stuart's vortex row ψ = ln(cosh y − ρ cos x) |
//! | `hopf` | [−1.5,1.5]² | `mu` (0.5), `omega` (1) | the Hopf normal form ẋ = μx − ωy − x r², ẏ = ωx + μy − y r²: an unstable focus at 0 inside a stable limit cycle of radius √μ |
//! | `spiral_foci` | [−1,1]² | `swirl` (1), `core` (0.05) | four spiral foci of different strengths: sources at (−½, ½) (strength 1, swirl 3·swirl) and (½, −½) (0.3, 0.5·swirl), sinks at (½, ½) (1, 0.3·swirl) and (−½, −½) (0.5, 2·swirl), regularized over `core`, with saddles between |
//! | `vortex_street` | [0,4]×[−1,1] | `U` (1), `gamma` (1), `a` (1), `h` (0.281), `core` (0.1) | a Kármán vortex street in the lab frame: free stream U plus two staggered rows (spacing `a`, `h` apart, von Kármán's stable ratio) of Lamb–Oseen vortices of circulation ∓`gamma` and core radius `core`, 41 periods each; its vortices show in the co-moving frame (`subtract`) |

use std::collections::BTreeMap;
use std::f64::consts::PI;

use exmex::prelude::*;
use glam::DVec2;

use super::{Domain, FieldError, VectorField};

/// One built-in field: its name, domain and parameters with defaults.
struct Builtin {
    name: &'static str,
    domain: [f64; 4],
    params: &'static [(&'static str, f64)],
}

const BUILTINS: &[Builtin] = &[
    Builtin { name: "center_saddle", domain: [-1.0, -1.0, 1.0, 1.0], params: &[("a", 0.3)] },
    Builtin {
        name: "double_gyre",
        domain: [0.0, 0.0, 2.0, 1.0],
        params: &[("t", 0.0), ("A", 0.1), ("epsilon", 0.25), ("omega", 2.0 * PI / 10.0)],
    },
    Builtin { name: "four_centers", domain: [-1.0, -1.0, 1.0, 1.0], params: &[] },
    Builtin {
        name: "source_sink",
        domain: [-1.0, -1.0, 1.0, 1.0],
        params: &[("strength", 1.0), ("swirl", 0.5), ("core", 0.05)],
    },
    Builtin { name: "cellular", domain: [0.0, 0.0, 1.0, 1.0], params: &[("k", 3.0)] },
    Builtin { name: "stuart_vortex", domain: [-PI, -PI / 2.0, PI, PI / 2.0], params: &[("rho", 0.5)] },
    Builtin { name: "hopf", domain: [-1.5, -1.5, 1.5, 1.5], params: &[("mu", 0.5), ("omega", 1.0)] },
    Builtin { name: "spiral_foci", domain: [-1.0, -1.0, 1.0, 1.0], params: &[("swirl", 1.0), ("core", 0.05)] },
    Builtin {
        name: "vortex_street",
        domain: [0.0, -1.0, 4.0, 1.0],
        params: &[("U", 1.0), ("gamma", 1.0), ("a", 1.0), ("h", 0.281), ("core", 0.1)],
    },
];

/// Periods of the vortex street summed on each side of x = 0.
const STREET_PERIODS: i32 = 20;

/// The names of the built-in fields.
pub(crate) fn builtin_names() -> Vec<&'static str> {
    BUILTINS.iter().map(|b| b.name).collect()
}

/// Checks that `params` names only parameters of the built-in `name`
/// (`known`), with finite values; `also` ends the list of keys in the error
/// (", and slice" for the 3D fields).
pub(crate) fn check_params(
    name: &str,
    known: &[(&str, f64)],
    params: &BTreeMap<String, f64>,
    also: &str,
) -> Result<(), FieldError> {
    for (k, v) in params {
        if !known.iter().any(|(n, _)| n == k) {
            let names: Vec<_> = known.iter().map(|p| p.0).collect();
            return Err(FieldError::Invalid(format!(
                "[field] unknown key '{k}' for analytic field '{name}' (its parameters: {}{also})",
                if names.is_empty() { "none".into() } else { names.join(", ") }
            )));
        }
        if !v.is_finite() {
            return Err(FieldError::Invalid(format!("[field] {k} = {v}: must be finite")));
        }
    }
    Ok(())
}

/// A built-in field with its parameter values.
#[derive(Clone, Debug)]
pub struct Analytic {
    name: &'static str,
    domain: Domain,
    p: Vec<f64>,
}

impl Analytic {
    /// `params` may name any of the field's parameters (others are an error);
    /// `domain` overrides the default domain.
    pub fn new(name: &str, params: &BTreeMap<String, f64>, domain: Option<Domain>) -> Result<Analytic, FieldError> {
        let b = BUILTINS.iter().find(|b| b.name == name).ok_or_else(|| {
            FieldError::Invalid(format!(
                "[field] analytic = {name:?}: unknown field (built-in: {}; 3D, with a slice: {})",
                builtin_names().join(", "),
                super::field3d::names().join(", ")
            ))
        })?;
        check_params(name, b.params, params, "")?;
        let p = b.params.iter().map(|(n, d)| params.get(*n).copied().unwrap_or(*d)).collect::<Vec<_>>();
        let domain = domain.unwrap_or(Domain::new(b.domain[0], b.domain[1], b.domain[2], b.domain[3]));
        domain.check().map_err(|e| FieldError::Invalid(format!("[field] {e}")))?;
        if name == "stuart_vortex" && !(p[0] > 0.0 && p[0] < 1.0) {
            return Err(FieldError::Invalid(format!("[field] rho = {}: Stuart's vortex needs 0 < rho < 1", p[0])));
        }
        let positive = |key: &str, v: f64| {
            if v > 0.0 { Ok(()) } else { Err(FieldError::Invalid(format!("[field] {key} = {v}: must be > 0"))) }
        };
        match name {
            "hopf" => positive("mu", p[0])?,
            "spiral_foci" => positive("core", p[1])?,
            "vortex_street" => {
                positive("a", p[2])?;
                positive("core", p[4])?;
            }
            _ => {}
        }
        if name == "source_sink" && p[2] <= 0.0 {
            return Err(FieldError::Invalid(format!("[field] core = {}: must be > 0", p[2])));
        }
        Ok(Analytic { name: b.name, domain, p })
    }

    pub fn name(&self) -> &str {
        self.name
    }

    fn eval(&self, q: DVec2) -> DVec2 {
        let (x, y) = (q.x, q.y);
        let p = &self.p;
        match self.name {
            "center_saddle" => DVec2::new(y, x * x - p[0] * p[0]),
            "double_gyre" => {
                let (t, a, eps, om) = (p[0], p[1], p[2], p[3]);
                let s = eps * (om * t).sin();
                let f = s * x * x + (1.0 - 2.0 * s) * x;
                let df = 2.0 * s * x + (1.0 - 2.0 * s);
                DVec2::new(-PI * a * (PI * f).sin() * (PI * y).cos(), PI * a * (PI * f).cos() * (PI * y).sin() * df)
            }
            "four_centers" => DVec2::new((PI * x).sin() * (PI * y).cos(), -(PI * x).cos() * (PI * y).sin()),
            "source_sink" => {
                let (strength, swirl, core) = (p[0], p[1], p[2]);
                let mut v = DVec2::ZERO;
                for (c, sign) in [(DVec2::new(-0.5, 0.0), 1.0), (DVec2::new(0.5, 0.0), -1.0)] {
                    let d = q - c;
                    let r2 = d.length_squared() + core * core;
                    v += (d * sign * strength + d.perp() * swirl) / r2;
                }
                v
            }
            "cellular" => {
                let k = p[0] * PI;
                DVec2::new((k * x).sin() * (k * y).cos(), -(k * x).cos() * (k * y).sin())
            }
            "stuart_vortex" => {
                let rho = p[0];
                let den = y.cosh() - rho * x.cos();
                DVec2::new(y.sinh() / den, -rho * x.sin() / den)
            }
            "hopf" => {
                let (mu, om) = (p[0], p[1]);
                let r2 = x * x + y * y;
                DVec2::new(mu * x - om * y - x * r2, om * x + mu * y - y * r2)
            }
            "spiral_foci" => {
                let (swirl, core) = (p[0], p[1]);
                let foci = [
                    (DVec2::new(-0.5, 0.5), 1.0, 3.0),
                    (DVec2::new(0.5, -0.5), 0.3, 0.5),
                    (DVec2::new(0.5, 0.5), -1.0, 0.3),
                    (DVec2::new(-0.5, -0.5), -0.5, 2.0),
                ];
                let mut v = DVec2::ZERO;
                for (c, strength, s) in foci {
                    let d = q - c;
                    v += (d * strength + d.perp() * (s * swirl)) / (d.length_squared() + core * core);
                }
                v
            }
            "vortex_street" => {
                let (u, gamma, a, h, core) = (p[0], p[1], p[2], p[3], p[4]);
                let mut v = DVec2::new(u, 0.0);
                for k in -STREET_PERIODS..=STREET_PERIODS {
                    // Upper row at y = h/2 turns clockwise, the lower row
                    // (shifted by a/2) counter-clockwise, as behind a cylinder.
                    for (c, g) in [
                        (DVec2::new(k as f64 * a, 0.5 * h), -gamma),
                        (DVec2::new((k as f64 + 0.5) * a, -0.5 * h), gamma),
                    ] {
                        let d = q - c;
                        let r2 = d.length_squared();
                        if r2 > 0.0 {
                            v += d.perp() * (g / (2.0 * PI * r2) * (1.0 - (-r2 / (core * core)).exp()));
                        }
                    }
                }
                v
            }
            _ => unreachable!("names come from BUILTINS"),
        }
    }
}

impl VectorField for Analytic {
    fn domain(&self) -> Domain {
        self.domain
    }
    fn sample(&self, q: DVec2) -> Option<DVec2> {
        if !self.domain.contains(q) {
            return None;
        }
        let v = self.eval(q);
        v.is_finite().then_some(v)
    }
}

/// A field given as two expressions in x and y.
pub struct Expr {
    u: FlatEx<f64>,
    v: FlatEx<f64>,
    /// For each expression, the positions of x and y in its variable list.
    u_vars: Vec<usize>,
    v_vars: Vec<usize>,
    domain: Domain,
    text: [String; 2],
}

impl std::fmt::Debug for Expr {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Expr({:?}, {:?})", self.text[0], self.text[1])
    }
}

fn parse_expr(which: &str, text: &str) -> Result<(FlatEx<f64>, Vec<usize>), FieldError> {
    let e = exmex::parse::<f64>(text)
        .map_err(|err| FieldError::Invalid(format!("[field] expr {which} = {text:?}: {err}")))?;
    let mut idx = Vec::new();
    for name in e.var_names() {
        match name.as_str() {
            "x" => idx.push(0),
            "y" => idx.push(1),
            other => {
                return Err(FieldError::Invalid(format!(
                    "[field] expr {which} = {text:?}: unknown variable '{other}' (use x and y)"
                )));
            }
        }
    }
    Ok((e, idx))
}

impl Expr {
    pub fn new(u: &str, v: &str, domain: Domain) -> Result<Expr, FieldError> {
        domain.check().map_err(|e| FieldError::Invalid(format!("[field] {e}")))?;
        let (ue, u_vars) = parse_expr("u", u)?;
        let (ve, v_vars) = parse_expr("v", v)?;
        let field = Expr { u: ue, v: ve, u_vars, v_vars, domain, text: [u.into(), v.into()] };
        // An expression that is zero or undefined everywhere is no flow.
        let mut any = false;
        for j in 0..17 {
            for i in 0..17 {
                let q = domain.min() + DVec2::new(i as f64 / 16.0 * domain.width(), j as f64 / 16.0 * domain.height());
                if let Some(s) = field.sample(q)
                    && s != DVec2::ZERO
                {
                    any = true;
                }
            }
        }
        if !any {
            return Err(FieldError::Invalid(format!(
                "[field] expr = [{u:?}, {v:?}]: the field is zero or undefined everywhere on the domain"
            )));
        }
        Ok(field)
    }
}

impl VectorField for Expr {
    fn domain(&self) -> Domain {
        self.domain
    }
    fn sample(&self, q: DVec2) -> Option<DVec2> {
        if !self.domain.contains(q) {
            return None;
        }
        let xy = [q.x, q.y];
        let args = |vars: &[usize]| -> Vec<f64> { vars.iter().map(|&i| xy[i]).collect() };
        let u = self.u.eval(&args(&self.u_vars)).ok()?;
        let v = self.v.eval(&args(&self.v_vars)).ok()?;
        let r = DVec2::new(u, v);
        r.is_finite().then_some(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn none() -> BTreeMap<String, f64> {
        BTreeMap::new()
    }

    #[test]
    fn center_saddle_has_its_zeros_where_documented() {
        let f = Analytic::new("center_saddle", &none(), None).unwrap();
        for x in [-0.3, 0.3] {
            assert!(f.sample(DVec2::new(x, 0.0)).unwrap().length() < 1e-15);
        }
        assert_eq!(f.sample(DVec2::new(0.0, 0.5)).unwrap(), DVec2::new(0.5, -0.09));
        assert_eq!(f.sample(DVec2::new(1.5, 0.0)), None);
    }

    #[test]
    fn double_gyre_matches_its_formula_and_is_divergence_free() {
        let mut p = none();
        p.insert("t".into(), 2.5);
        let f = Analytic::new("double_gyre", &p, None).unwrap();
        let h = 1e-5;
        for q in [DVec2::new(0.3, 0.2), DVec2::new(1.7, 0.8), DVec2::new(1.0, 0.5)] {
            let du = (f.sample(q + DVec2::X * h).unwrap().x - f.sample(q - DVec2::X * h).unwrap().x) / (2.0 * h);
            let dv = (f.sample(q + DVec2::Y * h).unwrap().y - f.sample(q - DVec2::Y * h).unwrap().y) / (2.0 * h);
            assert!((du + dv).abs() < 1e-6, "divergence {} at {q}", du + dv);
        }
        // t = 0: the classic steady gyres, u = -πA sin(πx) cos(πy).
        let f0 = Analytic::new("double_gyre", &none(), None).unwrap();
        let q = DVec2::new(0.25, 0.1);
        let want = DVec2::new(
            -PI * 0.1 * (PI * 0.25).sin() * (PI * 0.1).cos(),
            PI * 0.1 * (PI * 0.25).cos() * (PI * 0.1).sin(),
        );
        assert!((f0.sample(q).unwrap() - want).length() < 1e-12);
    }

    #[test]
    fn every_builtin_is_finite_and_nonzero_on_its_domain() {
        for name in builtin_names() {
            let f = Analytic::new(name, &none(), None).unwrap();
            let d = f.domain();
            let mut nonzero = 0;
            for j in 0..=20 {
                for i in 0..=20 {
                    let q = d.min() + DVec2::new(d.width() * i as f64 / 20.0, d.height() * j as f64 / 20.0);
                    let v = f.sample(q).unwrap_or_else(|| panic!("{name} undefined at {q}"));
                    nonzero += usize::from(v.length() > 1e-9);
                }
            }
            assert!(nonzero > 300, "{name}");
        }
    }

    #[test]
    fn bad_names_and_parameters_are_named_in_the_error() {
        let e = Analytic::new("tornado", &none(), None).unwrap_err().to_string();
        assert!(e.contains("unknown field") && e.contains("double_gyre"), "{e}");
        let mut p = none();
        p.insert("omega2".into(), 1.0);
        let e = Analytic::new("double_gyre", &p, None).unwrap_err().to_string();
        assert!(e.contains("unknown key 'omega2'") && e.contains("epsilon"), "{e}");
        let mut p = none();
        p.insert("rho".into(), 1.5);
        assert!(Analytic::new("stuart_vortex", &p, None).is_err());
        assert!(Analytic::new("four_centers", &none(), Some(Domain::new(0.0, 0.0, -1.0, 1.0))).is_err());
    }

    #[test]
    fn expressions_evaluate_and_reject_bad_input() {
        let d = Domain::new(-1.0, -1.0, 1.0, 1.0);
        let f = Expr::new("-y", "x", d).unwrap();
        assert_eq!(f.sample(DVec2::new(0.5, 0.25)), Some(DVec2::new(-0.25, 0.5)));
        let g = Expr::new("sin(PI*x)*y^2", "2", d).unwrap();
        assert!((g.sample(DVec2::new(0.5, 0.5)).unwrap() - DVec2::new(0.25, 2.0)).length() < 1e-12);
        assert!(Expr::new("x+", "y", d).unwrap_err().to_string().contains("expr u"));
        assert!(Expr::new("x", "z", d).unwrap_err().to_string().contains("unknown variable 'z'"));
        assert!(Expr::new("0", "0*x", d).unwrap_err().to_string().contains("zero or undefined everywhere"));
        assert!(Expr::new("sqrt(-1-x*x)", "1", d).is_err(), "NaN everywhere");
    }
}
