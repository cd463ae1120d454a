//! CPU reference of glsl/lic.comp (line integral convolution, Cabral &
//! Leedom 1993) on the same inputs ([`LicInput`]: the field at the pixel
//! centres and the noise texture), in f64, written for obviousness. Along
//! periodic axes a position is moved by whole images into the image
//! before each lookup (lic.comp wraps texel indices instead).

use crate::render::lic::{Kernel, LicInput, LicSettings};

fn bilinear<T: Copy>(input: &LicInput, data: &[T], q: [f64; 2], get: impl Fn(T) -> [f64; 2]) -> [f64; 2] {
    let (w, h) = (input.width as i64, input.height as i64);
    let f = [q[0] - 0.5, q[1] - 0.5];
    let lo = [f[0].floor(), f[1].floor()];
    let t = [f[0] - lo[0], f[1] - lo[1]];
    let (px, py) = (input.periodic[0], input.periodic[1]);
    let ix = |x: f64| if px { (x as i64).rem_euclid(w) as usize } else { (x as i64).clamp(0, w - 1) as usize };
    let iy = |y: f64| if py { (y as i64).rem_euclid(h) as usize } else { (y as i64).clamp(0, h - 1) as usize };
    let (x0, x1, y0, y1) = (ix(lo[0]), ix(lo[0] + 1.0), iy(lo[1]), iy(lo[1] + 1.0));
    let at = |x: usize, y: usize| get(data[y * w as usize + x]);
    let (a, b, c, d) = (at(x0, y0), at(x1, y0), at(x0, y1), at(x1, y1));
    let mix = |u: f64, v: f64, s: f64| u + (v - u) * s;
    [0, 1].map(|k| mix(mix(a[k], b[k], t[0]), mix(c[k], d[k], t[0]), t[1]))
}

/// The LIC image (row 0 at the top).
pub fn render(input: &LicInput, settings: &LicSettings) -> Vec<f64> {
    let (w, h) = (input.width as usize, input.height as usize);
    let [px, py] = input.periodic;
    let inside = |q: [f64; 2]| (px || (q[0] >= 0.0 && q[0] <= w as f64)) && (py || (q[1] >= 0.0 && q[1] <= h as f64));
    let dir = |q: [f64; 2], sign: f64| -> Option<[f64; 2]> {
        if !inside(q) {
            return None;
        }
        let v = bilinear(input, &input.field, q, |v| [v[0] as f64, v[1] as f64]);
        let s = (v[0] * v[0] + v[1] * v[1]).sqrt();
        (s >= input.min_speed as f64 && s > 0.0).then(|| [sign * v[0] / s, sign * v[1] / s])
    };
    let noise = |q: [f64; 2]| bilinear(input, &input.noise, q, |n| [n as f64, 0.0])[0];
    let weight = |k: i64| match settings.kernel {
        Kernel::Box => 1.0,
        Kernel::Hann => 0.5 * (1.0 + (std::f64::consts::PI * k as f64 / (settings.length + 1) as f64).cos()),
        Kernel::Ramp => (k + 1) as f64 / (settings.length + 1) as f64,
    };
    // The ramp looks upstream only.
    let sides: &[f64] = if settings.kernel == Kernel::Ramp { &[-1.0] } else { &[1.0, -1.0] };
    let half_step = |q: [f64; 2], sign: f64| -> Option<[f64; 2]> {
        let d1 = dir(q, sign)?;
        let d2 = dir([q[0] + 0.25 * d1[0], q[1] + 0.25 * d1[1]], sign)?;
        Some([q[0] + 0.5 * d2[0], q[1] + 0.5 * d2[1]])
    };
    let mut out = vec![0.0; w * h];
    for j in 0..h {
        for i in 0..w {
            let c = [i as f64 + 0.5, j as f64 + 0.5];
            let (mut sum, mut wsum) = (weight(0) * noise(c), weight(0));
            for &sign in sides {
                let mut q = c;
                for k in 1..=settings.length as i64 {
                    let Some(next) = half_step(q, sign).and_then(|q1| half_step(q1, sign)) else { break };
                    q = next;
                    if !inside(q) {
                        break;
                    }
                    sum += weight(k) * noise(q);
                    wsum += weight(k);
                }
            }
            let mut value = sum / wsum;
            if settings.speed {
                let v = input.field[j * w + i];
                let s = ((v[0] * v[0] + v[1] * v[1]) as f64).sqrt();
                value *= if s.is_nan() { 0.0 } else { (s / input.max_speed as f64).clamp(0.0, 1.0) };
            }
            out[j * w + i] = value;
        }
    }
    out
}
