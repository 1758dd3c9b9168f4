//! The machine's ceiling for the CPU kernel's arithmetic: how many f64 vector multiplications
//! and additions per second its cores retire when nothing else limits them (16 independent
//! chains per core with AVX-512, 12 with AVX2, half `mul`, half `add`, no FMA: the lane
//! kernel's operations), on one thread and on every core at once, and what that allows the
//! N = 3 lane kernel at most.
//!
//! `cargo bench --bench fp_peak` (x86_64 with AVX-512 or AVX2; elsewhere it says so).
//!
//! The kernel's operations per RK4 step of one register of rings, counted from
//! `src/engine/backend/lanes/mod.rs`: per gyroscope and stage 26 (16 for the drive axis with its
//! stencil, 10 for the sense axis with its negated damping), 2 per state component and stage
//! state (three of them), 6 per component for the final sum: 152 N; a measured step adds the
//! running sums, 11 per gyroscope and 3 per pair. `gyroscan bench` measures half its periods,
//! so its ceiling is (cores' operations/s) × lanes / (152 N + (11 N + 3 N(N − 1)/2) / 2).

use std::time::Instant;

/// Operations the lane kernel does per RK4 step of one register, averaged over `bench`'s
/// half-transient, half-measured workload, for rings of `n`.
fn bench_ops_per_step(n: usize) -> f64 {
    let step = 152 * n;
    let sums = 11 * n + 3 * n * (n - 1) / 2;
    step as f64 + sums as f64 / 2.0
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    /// `iters` × 16 operations of 8 f64 lanes; returns a value that depends on all of them.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn run_512(iters: u64, m: f64, a: f64) -> f64 {
        let (vm, va) = (_mm512_set1_pd(m), _mm512_set1_pd(a));
        let mut x = [_mm512_set1_pd(1.0); 16];
        for _ in 0..iters {
            for i in 0..8 {
                x[2 * i] = _mm512_mul_pd(x[2 * i], vm);
                x[2 * i + 1] = _mm512_add_pd(x[2 * i + 1], va);
            }
        }
        let s = x.iter().fold(_mm512_setzero_pd(), |s, v| _mm512_add_pd(s, *v));
        _mm512_reduce_add_pd(s)
    }

    /// [`run_512`] with 4 f64 lanes and 12 chains: with the two constants they fill AVX2's 16
    /// registers (16 chains spilled: on an AMD EPYC that measured 3.1e9 operations/s instead
    /// of the 8.6e9 of 12 chains).
    #[target_feature(enable = "avx2")]
    pub unsafe fn run_256(iters: u64, m: f64, a: f64) -> f64 {
        let (vm, va) = (_mm256_set1_pd(m), _mm256_set1_pd(a));
        let mut x = [_mm256_set1_pd(1.0); 12];
        for _ in 0..iters {
            for i in 0..6 {
                x[2 * i] = _mm256_mul_pd(x[2 * i], vm);
                x[2 * i + 1] = _mm256_add_pd(x[2 * i + 1], va);
            }
        }
        let mut out = [0.0; 4];
        let s = x.iter().fold(_mm256_setzero_pd(), |s, v| _mm256_add_pd(s, *v));
        _mm256_storeu_pd(out.as_mut_ptr(), s);
        out.iter().sum()
    }
}

/// Vector operations per second of one thread, and the lanes per vector.
#[cfg(target_arch = "x86_64")]
fn one_thread(iters: u64) -> Option<(f64, usize)> {
    let (m, a) = (std::hint::black_box(1.000_000_000_1), std::hint::black_box(1e-300));
    let t = Instant::now();
    let (check, lanes, chains) = if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512F (checked just above).
        (unsafe { x86::run_512(iters, m, a) }, 8, 16)
    } else if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        (unsafe { x86::run_256(iters, m, a) }, 4, 12)
    } else {
        return None;
    };
    let seconds = t.elapsed().as_secs_f64();
    assert!(check.is_finite());
    Some((chains as f64 * iters as f64 / seconds, lanes))
}

#[cfg(not(target_arch = "x86_64"))]
fn one_thread(_iters: u64) -> Option<(f64, usize)> {
    None
}

fn main() {
    let iters = 200_000_000;
    let Some((single, lanes)) = one_thread(iters) else {
        println!("fp_peak: needs x86_64 with AVX-512 or AVX2");
        return;
    };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let all: f64 = std::thread::scope(|s| {
        let runs: Vec<_> = (0..threads).map(|_| s.spawn(|| one_thread(iters))).collect();
        runs.into_iter().map(|r| r.join().unwrap().map_or(0.0, |r| r.0)).sum()
    });
    println!("{lanes}-lane f64 mul/add: {single:.3e} vector ops/s on one thread, {all:.3e} on {threads} at once");
    for n in [3, 8] {
        let ops = bench_ops_per_step(n);
        println!(
            "N = {n}: {ops} ops per step of {lanes} rings in `gyroscan bench`: at most \
             {:.3e} ring-steps/s on one thread, {:.3e} on {threads}",
            single * lanes as f64 / ops,
            all * lanes as f64 / ops,
        );
    }
}
