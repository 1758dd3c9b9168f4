//! Branches of fixed points by pseudo-arclength continuation in (u, w_d), with their
//! saddle-nodes.

use nalgebra::{Vector4, Vector5};

use super::averaged::{newton, Averaged, FixedPoint};

impl Averaged {
    /// The branches of fixed points over `from..=to` (rad/s) by pseudo-arclength continuation,
    /// started from every fixed point found at the `seeds` frequencies that no branch traced
    /// so far passes through (so separate branches, such as the isola of Fig. 15, are found
    /// too). Each branch is its points in order along the curve, with its saddle-nodes.
    pub fn branches(&self, from: f64, to: f64, seeds: &[f64]) -> Vec<Branch> {
        let (p_lo, p_hi) = (self.p(from.min(to)), self.p(from.max(to)));
        let mut pending: Vec<(f64, Vector4<f64>)> = Vec::new();
        for &w in seeds {
            let p = self.p(w);
            for f in self.fixed_points(w) {
                let u = Vector4::from_column_slice(&f.u) / self.length;
                pending.push((p, u));
            }
        }
        let mut out = Vec::new();
        while let Some((p, u)) = pending.pop() {
            let (path, folds) = self.trace(u, p, p_lo, p_hi);
            // Drop the seeds this branch passes through.
            pending.retain(|(ps, us)| !on_path(self, &path, *ps, us));
            out.push(Branch {
                points: path
                    .iter()
                    .map(|v| self.point(&v.fixed_rows::<4>(0).into(), v[4]))
                    .collect(),
                saddle_nodes: folds
                    .iter()
                    .map(|v| self.point(&v.fixed_rows::<4>(0).into(), v[4]))
                    .collect(),
            });
        }
        out.sort_by(|a, b| {
            let key = |b: &Branch| b.points.iter().map(|p| p.w_d).fold(f64::MAX, f64::min);
            key(a).total_cmp(&key(b))
        });
        out
    }

    /// The extended Jacobian [∂F/∂U, ∂F/∂p] (4 × 5).
    fn extended(&self, v: &Vector5<f64>) -> nalgebra::SMatrix<f64, 4, 5> {
        let u: Vector4<f64> = v.fixed_rows::<4>(0).into();
        let mut j = nalgebra::SMatrix::<f64, 4, 5>::zeros();
        j.fixed_view_mut::<4, 4>(0, 0).copy_from(&self.jacobian(&u, v[4]));
        j.set_column(4, &self.dp(&u, v[4]));
        j
    }

    fn residual5(&self, v: &Vector5<f64>) -> Vector4<f64> {
        self.residual(&v.fixed_rows::<4>(0).into(), v[4])
    }

    /// The unit tangent at `v` in the orientation of `previous`.
    fn tangent(&self, v: &Vector5<f64>, previous: &Vector5<f64>) -> Option<Vector5<f64>> {
        let j = self.extended(v);
        let mut m = nalgebra::Matrix5::<f64>::zeros();
        m.fixed_view_mut::<4, 5>(0, 0).copy_from(&j);
        m.set_row(4, &previous.transpose());
        let t = m.lu().solve(&Vector5::new(0.0, 0.0, 0.0, 0.0, 1.0))?;
        let t = t.normalize();
        t.iter().all(|x| x.is_finite()).then_some(t)
    }

    /// Newton on F = 0 plus the arclength condition t·(v − v0) = s.
    fn correct(&self, v0: &Vector5<f64>, t: &Vector5<f64>, s: f64) -> Option<Vector5<f64>> {
        let mut v = v0 + t * s;
        for _ in 0..20 {
            let r = self.residual5(&v);
            let c = t.dot(&(v - v0)) - s;
            let mut m = nalgebra::Matrix5::<f64>::zeros();
            m.fixed_view_mut::<4, 5>(0, 0).copy_from(&self.extended(&v));
            m.set_row(4, &t.transpose());
            let rhs = Vector5::new(r[0], r[1], r[2], r[3], c);
            let dv = m.lu().solve(&rhs)?;
            v -= dv;
            if dv.norm() < 1e-12 * (1.0 + v.norm()) {
                return v.iter().all(|x| x.is_finite()).then_some(v);
            }
        }
        None
    }

    /// Follow the curve through (u, p) both ways until it leaves [p_lo, p_hi] or closes.
    /// Returns the points in order along the curve and the saddle-nodes on it.
    fn trace(
        &self,
        u: Vector4<f64>,
        p: f64,
        p_lo: f64,
        p_hi: f64,
    ) -> (Vec<Vector5<f64>>, Vec<Vector5<f64>>) {
        let start = Vector5::new(u[0], u[1], u[2], u[3], p);
        let mut halves = Vec::new();
        let mut folds = Vec::new();
        let mut closed = false;
        for direction in [1.0, -1.0] {
            let mut path = vec![start];
            if closed {
                halves.push(path);
                break;
            }
            let mut t = match self.tangent(&start, &Vector5::new(0.0, 0.0, 0.0, 0.0, direction)) {
                Some(t) => t,
                None => {
                    halves.push(path);
                    continue;
                }
            };
            let mut h: f64 = 0.02;
            let mut length = 0.0;
            let span = p_hi - p_lo;
            let max_length = 1000.0 * (1.0 + span);
            while length < max_length && path.len() < 200_000 {
                let v = *path.last().unwrap();
                let Some(next) = self.correct(&v, &t, h) else {
                    h *= 0.5;
                    if h < 1e-9 {
                        break;
                    }
                    continue;
                };
                let Some(t_next) = self.tangent(&next, &t) else { break };
                // Too sharp a turn: take a shorter step.
                if t.dot(&t_next) < 0.95 && h > 1e-6 {
                    h *= 0.5;
                    continue;
                }
                if (t[4] > 0.0) != (t_next[4] > 0.0) {
                    if let Some(f) = self.fold(&v, &t, h) {
                        folds.push(f);
                    }
                }
                length += h;
                path.push(next);
                t = t_next;
                h = (h * 1.3).min(0.05);
                if next[4] < p_lo || next[4] > p_hi {
                    break;
                }
                // Back at the start after going round: an isola.
                if length > 10.0 * h && (next - start).norm() < 1.5 * h {
                    closed = true;
                    path.push(start);
                    break;
                }
            }
            halves.push(path);
        }
        let mut back = halves.pop().unwrap_or_default();
        let forward = halves.pop().unwrap_or_default();
        back.reverse();
        back.pop();
        back.extend(forward);
        (back, folds)
    }

    /// The saddle-node between v (tangent t) and the corrected point at arclength h, where
    /// the tangent's p component vanishes (bisection).
    fn fold(&self, v: &Vector5<f64>, t: &Vector5<f64>, h: f64) -> Option<Vector5<f64>> {
        let (mut lo, mut hi) = (0.0, h);
        let sign = t[4] > 0.0;
        let mut best = None;
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            let w = self.correct(v, t, mid)?;
            let tw = self.tangent(&w, t)?;
            if (tw[4] > 0.0) == sign {
                lo = mid;
            } else {
                hi = mid;
            }
            best = Some(w);
            if hi - lo < 1e-13 {
                break;
            }
        }
        best
    }
}

/// One branch of fixed points, ordered along the curve.
#[derive(Clone, Debug)]
pub struct Branch {
    pub points: Vec<FixedPoint>,
    pub saddle_nodes: Vec<FixedPoint>,
}

/// Whether the seed (p, u) lies on the branch `path`: some segment of the path brackets p and
/// the point interpolated there converges (Newton at fixed p) onto u.
fn on_path(avg: &Averaged, path: &[Vector5<f64>], p: f64, u: &Vector4<f64>) -> bool {
    path.windows(2).any(|w| {
        let (a, b) = (w[0], w[1]);
        if (a[4] - p) * (b[4] - p) > 0.0 {
            return false;
        }
        let s = if a[4] == b[4] { 0.0 } else { (p - a[4]) / (b[4] - a[4]) };
        let x: Vector4<f64> = (a + (b - a) * s).fixed_rows::<4>(0).into();
        newton(|v| avg.residual(v, p), |v| avg.jacobian(v, p), x)
            .is_some_and(|x| (x - u).norm() <= 1e-6 * (1.0 + u.norm()))
    })
}
