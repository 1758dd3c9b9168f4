//! Which solution a ring is on: the isotropy classes of the paper's Table II, decided from the
//! observables of a point (the same code for every backend).
//!
//! Gyroscopes j and k carry the same waveform when RMS(x_j − x_k) is below
//! [`SAME_WAVEFORM`] × max_i RMS(x_i) (grouped in [`crate::physics::observables::finish`], see
//! [`Observables::waveform`]).

pub use crate::physics::observables::SAME_WAVEFORM;
use crate::physics::observables::{wrap, Observables, Status};
/// `period_error` above which the motion is not locked to the drive period.
pub const UNLOCKED: f64 = 1e-2;
/// Tolerance on phases (rad) and on amplitudes and means (relative to the largest amplitude)
/// when testing for traveling and standing waves.
pub const WAVE_TOL: f64 = 2e-2;

/// The solution class of one point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Class {
    /// D_n: every x_j the same waveform.
    Synchronized,
    /// In phase, gyroscopes on different means ((a, a, b), (0, +s, −s); D_1-type).
    Split,
    /// Equal waveforms shifted by 2πp/N (Z_n(p)).
    TravelingWave,
    /// Even N, alternating means +s, −s, +s, −s.
    StandingWave,
    /// Not periodic at the drive period (torus, quasi-periodic or chaotic motion).
    Unlocked,
    /// Periodic, but none of the above.
    Other,
    Diverged,
}

impl Class {
    /// Every class, in the order of the `fraction_*` columns.
    pub const ALL: [Class; 7] = [
        Class::Synchronized,
        Class::Split,
        Class::TravelingWave,
        Class::StandingWave,
        Class::Unlocked,
        Class::Other,
        Class::Diverged,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Class::Synchronized => "synchronized",
            Class::Split => "split",
            Class::TravelingWave => "traveling_wave",
            Class::StandingWave => "standing_wave",
            Class::Unlocked => "unlocked",
            Class::Other => "other",
            Class::Diverged => "diverged",
        }
    }
}

/// Letters of the gyroscopes grouped by equal waveform, in order of first appearance:
/// `aaa` synchronized, `aab` two alike and one different, `abab` alternating.
pub fn pattern(o: &Observables) -> String {
    o.waveform.iter().map(|&g| letter(g as usize)).collect()
}

fn letter(i: usize) -> char {
    const ABC: &[u8] = b"abcdefghijklmnopqrstuvwxyz";
    if i < ABC.len() {
        ABC[i] as char
    } else {
        '*'
    }
}

/// How many of `runs` fall in each class, in the order of [`Class::ALL`].
pub fn class_counts(runs: &[Observables]) -> Vec<u32> {
    let mut counts = vec![0; Class::ALL.len()];
    for o in runs {
        counts[Class::ALL.iter().position(|&c| c == classify(o)).expect("a class")] += 1;
    }
    counts
}

/// The class of a point (see [`Class`] and docs/output.md for the rules).
pub fn classify(o: &Observables) -> Class {
    if o.status == Status::Diverged {
        return Class::Diverged;
    }
    if o.period_error.is_nan() || o.period_error > UNLOCKED {
        return Class::Unlocked;
    }
    let n = o.mean_x.len();
    let p = pattern(o);
    if p.chars().all(|c| c == 'a') {
        return Class::Synchronized;
    }
    let scale = o.amp_x.iter().cloned().fold(0.0, f64::max);
    let close = |a: f64, b: f64| (a - b).abs() <= WAVE_TOL * scale;
    let equal_amps = o.amp_x.iter().all(|&a| close(a, o.amp_x[0]));
    let equal_means = o.mean_x.iter().all(|&m| close(m, o.mean_x[0]));
    if equal_amps && equal_means {
        // Z_n(p): the phase advances by the same 2πp/N from each gyroscope to the next.
        for q in 1..n {
            let shift = 2.0 * std::f64::consts::PI * q as f64 / n as f64;
            let wave = (0..n)
                .all(|j| wrap(o.phase_x[(j + 1) % n] - o.phase_x[j] - shift).abs() <= WAVE_TOL);
            if wave {
                return Class::TravelingWave;
            }
        }
    }
    let in_phase = o.phase_x.iter().all(|&ph| wrap(ph - o.phase_x[0]).abs() <= WAVE_TOL);
    if n.is_multiple_of(2) && p == "ab".repeat(n / 2) {
        let alternating = (0..n).all(|j| close(o.mean_x[j], -o.mean_x[(j + 1) % n]));
        if alternating && !close(o.mean_x[0], 0.0) {
            return Class::StandingWave;
        }
    }
    if in_phase && !equal_means {
        return Class::Split;
    }
    Class::Other
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::observables::{diverged, pair_index, pairs, waveform_groups};

    /// Observables of gyroscopes x_j = mean_j + amp_j sin(θ + phase_j); the pair distances from
    /// the waveforms themselves.
    fn ring(means: &[f64], amps: &[f64], phases: &[f64]) -> Observables {
        let n = means.len();
        let mut o = diverged(n, 7);
        o.status = Status::Ok;
        o.mean_x = means.to_vec();
        o.amp_x = amps.to_vec();
        o.phase_x = phases.to_vec();
        o.period_error = 0.0;
        let wave = |j: usize, th: f64| means[j] + amps[j] * (th + phases[j]).sin();
        let samples = 256;
        let rms = |f: &dyn Fn(f64) -> f64| {
            ((0..samples)
                .map(|i| f(2.0 * std::f64::consts::PI * i as f64 / samples as f64).powi(2))
                .sum::<f64>()
                / samples as f64)
                .sqrt()
        };
        let scale = (0..n).map(|j| rms(&|th| wave(j, th))).fold(0.0, f64::max);
        o.waveform =
            waveform_groups(n, |j, k| rms(&|th| wave(j, th) - wave(k, th)) / scale < SAME_WAVEFORM);
        o
    }

    #[test]
    fn classes_of_the_isotropy_lattice() {
        let tau = 2.0 * std::f64::consts::PI;
        let sync = ring(&[0.0; 3], &[1.0; 3], &[-1.5; 3]);
        assert_eq!((classify(&sync), pattern(&sync).as_str()), (Class::Synchronized, "aaa"));
        let aab = ring(&[0.3, 0.3, -0.6], &[0.9, 0.9, 0.8], &[-1.3, -1.3, -1.31]);
        assert_eq!((classify(&aab), pattern(&aab).as_str()), (Class::Split, "aab"));
        let zero_pm = ring(&[0.0, 0.4, -0.4], &[1.0, 0.9, 0.9], &[-1.3; 3]);
        assert_eq!((classify(&zero_pm), pattern(&zero_pm).as_str()), (Class::Split, "abc"));
        let tw = ring(&[0.0; 3], &[1.0; 3], &[0.2, 0.2 + tau / 3.0, 0.2 + 2.0 * tau / 3.0]);
        assert_eq!((classify(&tw), pattern(&tw).as_str()), (Class::TravelingWave, "abc"));
        let sw = ring(&[0.5, -0.5, 0.5, -0.5], &[1.0; 4], &[-1.0; 4]);
        assert_eq!((classify(&sw), pattern(&sw).as_str()), (Class::StandingWave, "abab"));
        let mut torus = sync.clone();
        torus.period_error = 0.3;
        assert_eq!(classify(&torus), Class::Unlocked);
        assert_eq!(classify(&diverged(3, 7)), Class::Diverged);
    }

    /// f32-sized differences between gyroscopes do not split a synchronized ring.
    #[test]
    fn round_off_does_not_change_the_class() {
        let mut o = ring(&[0.0; 3], &[1.0; 3], &[-1.5; 3]);
        let distance = [3e-5, 1e-5, 2e-5];
        assert_eq!(pairs(3).count(), distance.len());
        o.waveform = waveform_groups(3, |j, k| distance[pair_index(3, j, k)] < SAME_WAVEFORM);
        o.mean_x = vec![1e-6, -2e-6, 1e-6];
        assert_eq!(classify(&o), Class::Synchronized);
    }
}
