//! The local-linear consensus's ridge fit.

use super::stats::median;

/// Solves the symmetric positive-definite system `m · x = b` (m is p × p, row-major; b is p × q)
/// in place by Cholesky factorisation; `None` when m is not positive definite.
fn cholesky_solve(m: &mut [f64], p: usize, b: &mut [f64], q: usize) -> Option<()> {
    for j in 0..p {
        let mut d = m[j * p + j];
        for k in 0..j {
            d -= m[j * p + k] * m[j * p + k];
        }
        if d <= 1e-12 {
            return None;
        }
        let d = d.sqrt();
        m[j * p + j] = d;
        for i in j + 1..p {
            let mut v = m[i * p + j];
            for k in 0..j {
                v -= m[i * p + k] * m[j * p + k];
            }
            m[i * p + j] = v / d;
        }
    }
    for c in 0..q {
        for i in 0..p {
            let mut v = b[i * q + c];
            for k in 0..i {
                v -= m[i * p + k] * b[k * q + c];
            }
            b[i * q + c] = v / m[i * p + i];
        }
        for i in (0..p).rev() {
            let mut v = b[i * q + c];
            for k in i + 1..p {
                v -= m[k * p + i] * b[k * q + c];
            }
            b[i * q + c] = v / m[i * p + i];
        }
    }
    Some(())
}

/// Scratch buffers of one local-linear fit.
#[derive(Default)]
pub(super) struct Fit {
    m: Vec<f64>,
    b: Vec<f64>,
}

impl Fit {
    /// Ridge fit of `y` (n × q) on `[1, x]` (x: n × c offsets), slope penalised by `lambda`.
    /// Returns (intercept (q), leverage of the origin, per-dimension residual scale) or `None`.
    pub(super) fn solve(
        &mut self,
        x: &[f64],
        y: &[f64],
        n: usize,
        c: usize,
        q: usize,
        lambda: f64,
    ) -> Option<(Vec<f64>, f64, Vec<f64>)> {
        let p = c + 1;
        self.m.clear();
        self.m.resize(p * p, 0.0);
        self.b.clear();
        self.b.resize(p * (q + 1), 0.0);
        let w = q + 1;
        for j in 0..n {
            let row = |i: usize| if i == 0 { 1.0 } else { x[j * c + i - 1] };
            for a in 0..p {
                let ra = row(a);
                for bcol in 0..=a {
                    self.m[a * p + bcol] += ra * row(bcol);
                }
                for d in 0..q {
                    self.b[a * w + d] += ra * y[j * q + d];
                }
            }
        }
        for a in 0..p {
            for bcol in 0..a {
                self.m[bcol * p + a] = self.m[a * p + bcol];
            }
            if a > 0 {
                self.m[a * p + a] += lambda;
            }
        }
        // The last column solves for e0: its first entry is the leverage of the origin.
        self.b[q] = 1.0;
        cholesky_solve(&mut self.m, p, &mut self.b, w)?;
        let intercept: Vec<f64> = (0..q).map(|d| self.b[d]).collect();
        let leverage = self.b[q];
        let mut scale = Vec::with_capacity(q);
        let mut res: Vec<f32> = Vec::with_capacity(n);
        for d in 0..q {
            res.clear();
            for j in 0..n {
                let mut pred = self.b[d];
                for i in 0..c {
                    pred += self.b[(i + 1) * w + d] * x[j * c + i];
                }
                res.push((y[j * q + d] - pred).abs() as f32);
            }
            scale.push(1.4826 * f64::from(median(&mut res)));
        }
        Some((intercept, leverage, scale))
    }
}
