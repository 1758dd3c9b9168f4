//! Classical fixed-step RK4 over the ring, with the drive read from a table (never from a time
//! accumulated in floating point).

#![expect(
    clippy::needless_range_loop,
    reason = "indexed loops, comparable to the stages of shaders/ring.wgsl"
)]

use super::params::RingParams;
use super::real::Real;
use super::ring::ring_rhs;

/// Drive `sin(ν τ)` over one period at half-step resolution: entry `i` is `sin(π i / P)`,
/// so step k of the period uses entries 2k (start), 2k + 1 (midpoint) and 2k + 2 (end).
#[derive(Clone, Debug)]
pub struct DriveTable<T> {
    pub steps_per_period: usize,
    pub sin_half: Vec<T>,
}

impl<T: Real> DriveTable<T> {
    pub fn new(steps_per_period: usize) -> Self {
        let p = steps_per_period;
        let sin_half = (0..2 * p)
            .map(|i| T::from_f64((std::f64::consts::PI * i as f64 / p as f64).sin()))
            .collect();
        DriveTable { steps_per_period: p, sin_half }
    }

    /// Drive at the start, middle and end of step `k` (k counted from the start of the run).
    #[inline(always)]
    pub fn at_step(&self, k: u64) -> [T; 3] {
        let p = self.steps_per_period;
        let i = (k % p as u64) as usize;
        [self.sin_half[2 * i], self.sin_half[2 * i + 1], self.sin_half[(2 * i + 2) % (2 * p)]]
    }
}

/// Scratch space of one RK4 step, allocated once per ring.
pub struct Rk4<T> {
    k1: Vec<T>,
    k2: Vec<T>,
    k3: Vec<T>,
    k4: Vec<T>,
    tmp: Vec<T>,
}

impl<T: Real> Rk4<T> {
    pub fn new(len: usize) -> Self {
        let z = vec![T::ZERO; len];
        Rk4 { k1: z.clone(), k2: z.clone(), k3: z.clone(), k4: z.clone(), tmp: z }
    }

    /// Advance `s` by one step `h`; `drive` = the drive at the start, middle and end of the step,
    /// `noise` the sense-axis forcing there (empty slices without noise).
    // Keep in sync with `rk4_step` in shaders/ring.wgsl.
    #[inline]
    pub fn step(&mut self, p: &RingParams<T>, s: &mut [T], h: T, drive: [T; 3], noise: [&[T]; 3]) {
        let half = h * T::from_f64(0.5);
        let sixth = h / T::from_f64(6.0);
        let two = T::from_f64(2.0);
        ring_rhs(p, s, drive[0], noise[0], &mut self.k1);
        for i in 0..s.len() {
            self.tmp[i] = s[i] + half * self.k1[i];
        }
        ring_rhs(p, &self.tmp, drive[1], noise[1], &mut self.k2);
        for i in 0..s.len() {
            self.tmp[i] = s[i] + half * self.k2[i];
        }
        ring_rhs(p, &self.tmp, drive[1], noise[1], &mut self.k3);
        for i in 0..s.len() {
            self.tmp[i] = s[i] + h * self.k3[i];
        }
        ring_rhs(p, &self.tmp, drive[2], noise[2], &mut self.k4);
        for i in 0..s.len() {
            s[i] += sixth * (self.k1[i] + two * (self.k2[i] + self.k3[i]) + self.k4[i]);
        }
    }
}
