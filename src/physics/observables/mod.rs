//! Observables of one ring over the measurement window: running sums while integrating, then
//! means, lock-in amplitudes and phases, synchronization error and settling in SI units.
//!
//! Sums are kept separately for each of the plan's `windows` (equal parts of the measurement
//! window): `settle` compares their first half with their second half, `phase_drift` the phase
//! of the summed sense output between them; the whole-window observables come from their sum.

mod sums;

pub use sums::{
    pair_index, pairs, terms, PairSquares, Sum, Sums, PAIRWISE_MAX, PER_GYROSCOPE, WGSL,
};

use crate::physics::floquet::Floquet;
use crate::physics::model::Scales;

/// Whether a ring stayed bounded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    Ok,
    /// The state became non-finite or left the bound; the point's observables are NaN.
    Diverged,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Diverged => "diverged",
        }
    }
}

/// Observables of one parameter point, SI units (metres, radians).
#[derive(Clone, Debug, PartialEq)]
pub struct Observables {
    pub mean_x: Vec<f64>,
    pub amp_x: Vec<f64>,
    pub phase_x: Vec<f64>,
    pub amp_y: Vec<f64>,
    pub phase_y: Vec<f64>,
    pub sync_error: f64,
    pub sense_amplitude: f64,
    /// Phase of the summed sense output Σ_j y_j relative to the drive (radians, (−π, π]).
    pub sense_phase: f64,
    pub settle: f64,
    /// Largest change of a drive or sense displacement over one period, relative to the largest
    /// RMS(x_j): ~0 on a motion locked to the drive, O(1) on a torus or chaos.
    pub period_error: f64,
    /// Which gyroscopes carry the same waveform: gyroscope j's group, numbered in order of
    /// first appearance ([`waveform_groups`] with RMS(x_j − x_k) / max_i RMS(x_i) under
    /// [`SAME_WAVEFORM`]); every gyroscope its own group for a diverged point.
    pub waveform: Vec<u32>,
    /// Leading Floquet multiplier of the orbit at the end of the window (see
    /// [`crate::physics::floquet`]), when computed.
    pub floquet: Option<Floquet>,
    /// Dimensionless state `[X, X', Y, Y']` at the end of the window (a period start); empty
    /// for a diverged point.
    pub final_state: Vec<f64>,
    /// With several seeded starts per point: how many ended in each class of
    /// [`crate::physics::classify::Class::ALL`]; empty otherwise.
    pub class_counts: Vec<u32>,
    /// Phase of Σ_j y_j in each measurement window (radians), the samples of `phase_drift`.
    pub window_phases: Vec<f64>,
    /// RMS deviation of `window_phases` (of every realization) from their circular mean, in
    /// radians (see docs/robustness.md, "Phase drift").
    pub phase_drift: f64,
    /// RMS deviation of the window phases from each realization's own circular mean, pooled
    /// over realizations (radians): the temporal part of `phase_drift`, what noise does.
    pub phase_jitter: f64,
    /// `phase_drift` and `phase_jitter` of the same realizations with λ = 0, when the plan
    /// asks for them.
    pub phase_drift_uncoupled: Option<f64>,
    pub phase_jitter_uncoupled: Option<f64>,
    /// Statistics over the realizations of the point, when there are several.
    pub ensemble: Option<Box<Ensemble>>,
    /// For a diverged point: the drive periods integrated when the divergence was found
    /// (checked after every period on the CPU, after every chunk of periods on the GPU).
    pub diverged_period: Option<u64>,
    /// Drive periods of the transient this run integrated (all of a fixed one; with
    /// `transient = "auto"`, until it settled or reached the cap).
    pub transient_periods: u64,
    /// Whether the ring had settled by the end of its transient ([`crate::physics::settle`]).
    pub settled: bool,
    /// With `transient = "shoot"`: how the ring settled (Newton or integration), in how many
    /// iterations, and its ring-steps; `None` for the other transients.
    pub shooting: Option<Shooting>,
    pub status: Status,
}

/// How a ring of a `transient = "shoot"` plan reached its steady state
/// ([`crate::engine::orbit::shoot`]): the `settled_by`, `newton_iterations` and `shoot_residual`
/// columns, and the ring-steps the scan counts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shooting {
    pub by: SettledBy,
    /// Newton iterations over every shot of the ring (those before a fall-back included).
    pub newton_iterations: u32,
    /// max |P(u) − u| of the orbit found (units of L; NaN for an integrated ring).
    pub residual: f64,
    /// Ring-steps spent: the transients, every Newton iteration's tangent columns and orbit
    /// (4N + 1 rings over a period), the window.
    pub ring_steps: f64,
}

/// `settled_by`: whether Newton found the periodic orbit, or the ring was integrated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SettledBy {
    Shoot,
    Integrate,
}

impl SettledBy {
    pub fn name(self) -> &'static str {
        match self {
            SettledBy::Shoot => "shoot",
            SettledBy::Integrate => "integrate",
        }
    }
}

impl Observables {
    /// A run measured from the end of a transient of `periods` periods that ran before it (an
    /// adaptive one, measured as a run of no transient): those periods and whether the ring
    /// had settled recorded, and counted into a divergence's period.
    pub fn after_transient(mut self, periods: u64, settled: bool) -> Observables {
        self.transient_periods = periods;
        self.settled = settled;
        if let Some(d) = &mut self.diverged_period {
            *d += periods;
        }
        self
    }
}

/// Mean and standard deviation over realizations of each of [`Observables::numeric`].
#[derive(Clone, Debug, PartialEq)]
pub struct Ensemble {
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    /// Realizations that stayed bounded (the statistics are over these).
    pub ok: u32,
    pub total: u32,
}

/// A phase difference brought into [−π, π).
pub fn wrap(d: f64) -> f64 {
    let tau = 2.0 * std::f64::consts::PI;
    (d + std::f64::consts::PI).rem_euclid(tau) - std::f64::consts::PI
}

/// Circular mean of phases (radians); NaN for none.
pub fn circular_mean(phases: &[f64]) -> f64 {
    let (s, c) = phases.iter().fold((0.0, 0.0), |(s, c), p| (s + p.sin(), c + p.cos()));
    if phases.is_empty() {
        f64::NAN
    } else {
        s.atan2(c)
    }
}

/// RMS deviation of phases from their circular mean (radians): the phase drift of a set of
/// window phases; NaN for none.
pub fn phase_spread(phases: &[f64]) -> f64 {
    let m = circular_mean(phases);
    let sq: f64 = phases.iter().map(|&p| wrap(p - m).powi(2)).sum();
    (sq / phases.len() as f64).sqrt()
}

/// `phase_jitter` of a set of bounded runs: sqrt of the mean of their squared window spreads.
pub fn pooled_jitter(runs: &[&Observables]) -> f64 {
    let sq: f64 = runs.iter().map(|o| phase_spread(&o.window_phases).powi(2)).sum();
    (sq / runs.len() as f64).sqrt()
}

/// Where a numeric observable lives in [`Observables`].
#[derive(Clone, Copy)]
pub enum Field {
    /// One value per gyroscope (CSV columns `NAME_1` … `NAME_N`).
    PerGyroscope(fn(&Observables) -> &[f64]),
    /// One value per ring.
    Ring(fn(&Observables) -> f64),
}

/// One numeric observable: the CSV column(s), the unit, whether it is a phase (averaged on the
/// circle over realizations), and its field.
pub struct Quantity {
    pub name: &'static str,
    pub unit: &'static str,
    pub phase: bool,
    pub field: Field,
}

/// The numeric observables, in CSV column order: what the rows, the `_std` columns, the
/// statistics over realizations and the pictures' units are derived from.
pub const NUMERIC: [Quantity; 10] = [
    Quantity { name: "mean_x", unit: "m", phase: false, field: Field::PerGyroscope(|o| &o.mean_x) },
    Quantity { name: "amp_x", unit: "m", phase: false, field: Field::PerGyroscope(|o| &o.amp_x) },
    Quantity {
        name: "phase_x",
        unit: "rad",
        phase: true,
        field: Field::PerGyroscope(|o| &o.phase_x),
    },
    Quantity { name: "amp_y", unit: "m", phase: false, field: Field::PerGyroscope(|o| &o.amp_y) },
    Quantity {
        name: "phase_y",
        unit: "rad",
        phase: true,
        field: Field::PerGyroscope(|o| &o.phase_y),
    },
    Quantity { name: "sync_error", unit: "", phase: false, field: Field::Ring(|o| o.sync_error) },
    Quantity {
        name: "sense_amplitude",
        unit: "m",
        phase: false,
        field: Field::Ring(|o| o.sense_amplitude),
    },
    Quantity {
        name: "sense_phase",
        unit: "rad",
        phase: true,
        field: Field::Ring(|o| o.sense_phase),
    },
    Quantity { name: "settle", unit: "", phase: false, field: Field::Ring(|o| o.settle) },
    Quantity {
        name: "period_error",
        unit: "",
        phase: false,
        field: Field::Ring(|o| o.period_error),
    },
];

/// The numeric observable whose CSV column is `column` (`amp_y_3`, `sync_error`).
pub fn quantity(column: &str) -> Option<&'static Quantity> {
    NUMERIC.iter().find(|q| match q.field {
        Field::Ring(_) => column == q.name,
        Field::PerGyroscope(_) => column
            .strip_prefix(q.name)
            .and_then(|rest| rest.strip_prefix('_'))
            .is_some_and(|j| !j.is_empty() && j.bytes().all(|b| b.is_ascii_digit())),
    })
}

impl Observables {
    /// Names of [`Observables::numeric`] for a ring of `n` (CSV column names).
    pub fn numeric_names(n: usize) -> Vec<String> {
        let mut h = Vec::new();
        for q in &NUMERIC {
            match q.field {
                Field::PerGyroscope(_) => h.extend((1..=n).map(|j| format!("{}_{j}", q.name))),
                Field::Ring(_) => h.push(q.name.to_string()),
            }
        }
        h
    }

    /// The real-valued observables in column order, each with whether it is a phase.
    pub fn numeric(&self) -> Vec<(f64, bool)> {
        let mut v = Vec::new();
        for q in &NUMERIC {
            match q.field {
                Field::PerGyroscope(get) => v.extend(get(self).iter().map(|&x| (x, q.phase))),
                Field::Ring(get) => v.push((get(self), q.phase)),
            }
        }
        v
    }

    /// Nothing computed: every number NaN for a ring of `n`, every list and option empty,
    /// status diverged. The base of [`finish`] and [`diverged`].
    pub fn nan(n: usize) -> Observables {
        let nan = vec![f64::NAN; n];
        Observables {
            mean_x: nan.clone(),
            amp_x: nan.clone(),
            phase_x: nan.clone(),
            amp_y: nan.clone(),
            phase_y: nan,
            sync_error: f64::NAN,
            sense_amplitude: f64::NAN,
            sense_phase: f64::NAN,
            settle: f64::NAN,
            period_error: f64::NAN,
            waveform: (0..n as u32).collect(),
            floquet: None,
            final_state: Vec::new(),
            class_counts: Vec::new(),
            window_phases: Vec::new(),
            phase_drift: f64::NAN,
            phase_jitter: f64::NAN,
            phase_drift_uncoupled: None,
            phase_jitter_uncoupled: None,
            ensemble: None,
            diverged_period: None,
            transient_periods: 0,
            settled: false,
            shooting: None,
            status: Status::Diverged,
        }
    }
}

/// Statistics of the realizations `runs` of one point (the same model but for the seed): the
/// mean and standard deviation (n − 1) of every numeric observable over the bounded ones,
/// phases on the circle (circular mean, RMS deviation from it); `phase_drift` from the window
/// phases of all of them. Other fields are those of realization 0 (the class counts are the
/// caller's, [`crate::physics::classify::class_counts`]).
pub fn ensemble(runs: &[Observables]) -> Observables {
    let ok: Vec<&Observables> = runs.iter().filter(|o| o.status == Status::Ok).collect();
    let mut out = runs[0].clone();
    let width = Observables::numeric_names(runs[0].mean_x.len()).len();
    let (mut mean, mut std) = (vec![f64::NAN; width], vec![f64::NAN; width]);
    let columns: Vec<Vec<(f64, bool)>> = ok.iter().map(|o| o.numeric()).collect();
    for k in 0..width {
        if ok.is_empty() {
            break;
        }
        let xs: Vec<f64> = columns.iter().map(|c| c[k].0).collect();
        let m = xs.len() as f64;
        let dof = (m - 1.0).max(1.0);
        if columns[0][k].1 {
            mean[k] = circular_mean(&xs);
            std[k] = (xs.iter().map(|&x| wrap(x - mean[k]).powi(2)).sum::<f64>() / dof).sqrt();
        } else {
            mean[k] = xs.iter().sum::<f64>() / m;
            std[k] = (xs.iter().map(|&x| (x - mean[k]).powi(2)).sum::<f64>() / dof).sqrt();
        }
    }
    let phases: Vec<f64> = ok.iter().flat_map(|o| o.window_phases.iter().copied()).collect();
    out.phase_drift = phase_spread(&phases);
    out.phase_jitter = pooled_jitter(&ok);
    out.ensemble =
        Some(Box::new(Ensemble { mean, std, ok: ok.len() as u32, total: runs.len() as u32 }));
    out
}

/// Whole-window quantities of one set of sums, in dimensionless units.
struct Reduced {
    mean_x: Vec<f64>,
    rms_x: Vec<f64>,
    /// Lock-in phasors (a_s, a_c) with x ≈ mean + a_s sin θ + a_c cos θ.
    zx: Vec<(f64, f64)>,
    zy: Vec<(f64, f64)>,
    sync_error: f64,
}

/// [`Reduced`] of `s`, whose pair squares are `squares` (`s.pair_squares()`, built by the
/// caller, which may need them again).
fn reduce(s: &Sums, squares: &PairSquares) -> Reduced {
    let c = s.count as f64;
    let phasor = |sin: &[f64], cos: &[f64]| -> Vec<(f64, f64)> {
        sin.iter().zip(cos).map(|(a, b)| (2.0 * a / c, 2.0 * b / c)).collect()
    };
    let rms_x: Vec<f64> = s.of(Sum::X2).iter().map(|v| (v / c).sqrt()).collect();
    let mut sync_error: f64 = 0.0;
    for (p, (j, k)) in pairs(s.n).enumerate() {
        let d = (squares.of(j, k, p) / c).sqrt();
        if d > 0.0 {
            sync_error = sync_error.max(d / rms_x[j].min(rms_x[k]));
        }
    }
    Reduced {
        mean_x: s.of(Sum::X).iter().map(|v| v / c).collect(),
        rms_x,
        zx: phasor(s.of(Sum::XSin), s.of(Sum::XCos)),
        zy: phasor(s.of(Sum::YSin), s.of(Sum::YCos)),
        sync_error,
    }
}

fn amp((a, b): (f64, f64)) -> f64 {
    a.hypot(b)
}

/// Phase φ of `amp · sin(θ + φ) = a_s sin θ + a_c cos θ`, in (−π, π].
fn phase((a, b): (f64, f64)) -> f64 {
    let p = b.atan2(a);
    if p == -std::f64::consts::PI {
        std::f64::consts::PI
    } else {
        p
    }
}

/// The element-wise sum of several windows' sums.
fn merge_all(windows: &[Sums]) -> Sums {
    windows[1..].iter().fold(windows[0].clone(), |acc, w| acc.merged(w))
}

/// Phase of the summed sense output Σ_j Y_j in one set of sums.
fn summed_phase(s: &Sums) -> f64 {
    phase((s.of(Sum::YSin).iter().sum(), s.of(Sum::YCos).iter().sum()))
}

/// Observables from the sums of the measurement windows (at least two) and the final state.
pub fn finish(windows: &[Sums], scales: &Scales, final_state: Vec<f64>) -> Observables {
    let half = windows.len() / 2;
    let (first, second) = (merge_all(&windows[..half]), merge_all(&windows[half..]));
    let all = first.merged(&second);
    let squares = all.pair_squares();
    let whole = reduce(&all, &squares);
    let (a, b) = (reduce(&first, &first.pair_squares()), reduce(&second, &second.pair_squares()));
    let l = scales.length;
    let n = first.n;

    // settle: largest change between halves of a mean or a lock-in phasor (amplitude and phase
    // together), relative to the largest RMS drive displacement; plus the change of sync_error.
    let scale = whole.rms_x.iter().cloned().fold(0.0, f64::max);
    let mut settle: f64 = (a.sync_error - b.sync_error).abs();
    if scale > 0.0 {
        for j in 0..n {
            let dz = |p: (f64, f64), q: (f64, f64)| (p.0 - q.0).hypot(p.1 - q.1);
            settle = settle
                .max((a.mean_x[j] - b.mean_x[j]).abs() / scale)
                .max(dz(a.zx[j], b.zx[j]) / scale)
                .max(dz(a.zy[j], b.zy[j]) / scale);
        }
    }

    let window_phases: Vec<f64> = windows.iter().map(summed_phase).collect();
    let sum_y = whole.zy.iter().fold((0.0, 0.0), |acc, z| (acc.0 + z.0, acc.1 + z.1));
    let relative = |v: f64| if scale > 0.0 { v / scale } else { 0.0 };
    Observables {
        mean_x: whole.mean_x.iter().map(|v| v * l).collect(),
        amp_x: whole.zx.iter().map(|&z| amp(z) * l).collect(),
        phase_x: whole.zx.iter().map(|&z| phase(z)).collect(),
        amp_y: whole.zy.iter().map(|&z| amp(z) * l).collect(),
        phase_y: whole.zy.iter().map(|&z| phase(z)).collect(),
        sync_error: whole.sync_error,
        sense_amplitude: amp(sum_y) * l / n as f64,
        sense_phase: phase(sum_y),
        settle,
        period_error: relative(first.period_diff.max(second.period_diff)),
        waveform: {
            let c = all.count as f64;
            waveform_groups(n, |j, k| {
                let d = (squares.of(j, k, pair_index(n, j, k)) / c).sqrt();
                relative(d) < SAME_WAVEFORM
            })
        },
        final_state,
        phase_drift: phase_spread(&window_phases),
        phase_jitter: phase_spread(&window_phases),
        window_phases,
        status: Status::Ok,
        ..Observables::nan(n)
    }
}

/// Relative RMS distance under which two gyroscopes have the same waveform: a saturated spread
/// between gyroscopes, never a ratio of two tiny numbers, so that the f32 round-off floor of
/// the GPU (sync errors of order 1e-5 near the critical coupling) cannot split a group.
pub const SAME_WAVEFORM: f64 = 1e-2;

/// Each gyroscope's group of equal waveform (`same(j, k)` for j < k), numbered in order of
/// first appearance: gyroscope j, if no earlier one took it, opens a group and takes every
/// later one not yet taken that is the same as j.
pub fn waveform_groups(n: usize, same: impl Fn(usize, usize) -> bool) -> Vec<u32> {
    let mut label: Vec<Option<u32>> = vec![None; n];
    let mut next = 0;
    for j in 0..n {
        if label[j].is_none() {
            label[j] = Some(next);
            for (k, l) in label.iter_mut().enumerate().skip(j + 1) {
                if l.is_none() && same(j, k) {
                    *l = Some(next);
                }
            }
            next += 1;
        }
    }
    label.into_iter().map(|l| l.expect("every gyroscope labelled")).collect()
}

/// Observables of a point whose state diverged, found so after `period` drive periods: NaN
/// everywhere but the status and the period.
pub fn diverged(n: usize, period: u64) -> Observables {
    Observables { diverged_period: Some(period), ..Observables::nan(n) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pure sinusoid sampled over whole periods gives back its mean, amplitude and phase.
    #[test]
    fn lock_in_recovers_a_sinusoid() {
        let p = 64;
        let (mean, amp_true, phi) = (0.3, 1.7, -2.1);
        let mut first = Sums::new(2, 64);
        let mut second = Sums::new(2, 64);
        for k in 0..(10 * p) {
            let th = 2.0 * std::f64::consts::PI * (k % p) as f64 / p as f64;
            let x0 = mean + amp_true * (th + phi).sin();
            let x = [x0, x0 * 0.5];
            let y = [(th + 1.0).sin(), 0.0];
            let s = if k < 5 * p { &mut first } else { &mut second };
            s.add(&x, &y, th.sin(), th.cos(), (k % p) as usize);
        }
        let o = finish(&[first, second], &Scales { w0: 1.0, length: 2.0 }, vec![]);
        assert!((o.mean_x[0] - 2.0 * mean).abs() < 1e-12);
        assert!((o.amp_x[0] - 2.0 * amp_true).abs() < 1e-12);
        assert!((o.phase_x[0] - phi).abs() < 1e-12);
        assert!((o.phase_y[0] - 1.0).abs() < 1e-12);
        assert!((o.sense_amplitude - 2.0 * 0.5).abs() < 1e-12);
        assert!(o.settle < 1e-12);
        // x_1 − x_0 = −x_0 / 2, so RMS(x_0 − x_1)/min RMS = (RMS/2)/(RMS/2) = 1.
        assert!((o.sync_error - 1.0).abs() < 1e-12);
    }

    #[test]
    fn settle_sees_a_change_between_halves() {
        let mut first = Sums::new(2, 64);
        let mut second = Sums::new(2, 64);
        for k in 0..64 {
            let th = 2.0 * std::f64::consts::PI * k as f64 / 64.0;
            first.add(&[th.sin(), th.sin()], &[0.0, 0.0], th.sin(), th.cos(), k);
            second.add(&[1.1 * th.sin(), th.sin()], &[0.0, 0.0], th.sin(), th.cos(), k);
        }
        let o = finish(&[first, second], &Scales { w0: 1.0, length: 1.0 }, vec![]);
        // The phasor of x_1 grows by 0.1; the scale is the RMS of x_1 over the whole window.
        let rms = (0.5 * (0.5 + 0.5 * 1.21f64)).sqrt();
        assert!((o.settle - 0.1 / rms).abs() < 1e-12, "settle = {}", o.settle);
    }

    /// The spread is taken on the circle: phases either side of ±π are close together.
    #[test]
    fn phase_spread_is_circular() {
        assert!((phase_spread(&[0.1, -0.1, 0.1, -0.1]) - 0.1).abs() < 1e-15);
        let pi = std::f64::consts::PI;
        assert!((phase_spread(&[pi - 0.1, -pi + 0.1]) - 0.1).abs() < 1e-12);
        assert_eq!(phase_spread(&[2.0, 2.0, 2.0]), 0.0);
        assert!(phase_spread(&[]).is_nan());
    }

    #[test]
    fn phase_is_in_half_open_interval() {
        assert_eq!(phase((-1.0, 0.0)), std::f64::consts::PI);
        assert_eq!(phase((-1.0, -0.0)), std::f64::consts::PI);
    }
}
