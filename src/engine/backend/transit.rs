//! The CPU backend's adaptive transients (`transient = "auto"`): every ring integrated until it
//! settles ([`crate::physics::settle`]), with no lane idling while rings wait.
//!
//! The rings of one size and topology form one queue, shared by every worker thread: each
//! worker drives the [`LANES`] lanes of the kernel, and a lane whose ring has settled, diverged
//! or reached the cap takes the next ring of the queue. So a few slow rings near a boundary keep
//! only their own lanes busy, and the threads stay busy until the queue is empty. Then every
//! settled ring measures from its own state, [`LANES`] at a time (a transient of whole periods
//! leaves each ring at drive phase 0, so they measure in step). Each ring's arithmetic is the
//! scalar reference's ([`crate::physics::integrate::integrate`]), bit for bit, whatever the threads.

#![expect(
    clippy::needless_range_loop,
    reason = "indexed loops over the lane layout, as in the lane kernel"
)]

use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use super::lanes::{
    has_kernel, integrate_lanes, residual, rk4_step, LaneParams, Stages, State, LANES, ZERO,
};
use crate::physics::model::{DriveTable, Physical};
use crate::physics::observables::{self, Observables};
use crate::physics::plan::{Plan, Transient, DIVERGENCE_BOUND};
use crate::physics::settle::Settling;

/// How a ring's transient ended.
enum Ended {
    /// Its state at the end and its settle check (settled, or at the cap).
    Done(Vec<f64>, Settling),
    /// Diverged after this many periods.
    Diverged(u64),
    /// Integrated whole, transient and measurement, by the scalar reference.
    Whole(Box<Observables>),
}

/// Integrate every ring (`models[i]` from `states[i]`) through its adaptive transient and its
/// measurement, on the current rayon pool.
pub fn run(plan: &Plan, models: &[Physical], states: &[Vec<f64>]) -> Vec<Observables> {
    assert_eq!(plan.transient, Transient::Auto);
    assert!(models.iter().all(|m| m.noise_d == 0.0), "the grid refuses noise with auto");
    let count = models.len();
    let mut ended: Vec<Option<Ended>> = (0..count).map(|_| None).collect();
    for (_, queue) in super::groups(models.iter().map(|m| (m.n, m.coupling))) {
        let next = AtomicUsize::new(0);
        let workers = rayon::current_num_threads().min(queue.len().div_ceil(LANES)).max(1);
        let done: Vec<Vec<(usize, Ended)>> = (0..workers)
            .into_par_iter()
            .map(|_| work(models, states, plan, &queue, &next))
            .collect();
        for (i, e) in done.into_iter().flatten() {
            ended[i] = Some(e);
        }
    }
    // The measurements, from the settled states, with no transient left to run.
    let measure = Plan { transient: Transient::Fixed, transient_periods: 0, ..plan.clone() };
    let done: Vec<usize> =
        (0..count).filter(|&i| matches!(ended[i], Some(Ended::Done(..)))).collect();
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for &i in &done {
        let same = groups.last().is_some_and(|g: &Vec<usize>| {
            let m = &models[g[0]];
            g.len() < LANES && (m.n, m.coupling) == (models[i].n, models[i].coupling)
        });
        match same {
            true => groups.last_mut().expect("a group").push(i),
            false => groups.push(vec![i]),
        }
    }
    let measured: Vec<Vec<(usize, Observables)>> = groups
        .into_par_iter()
        .map(|g| {
            let ms: Vec<Physical> = g.iter().map(|&i| models[i].clone()).collect();
            let ss: Vec<Vec<f64>> = g
                .iter()
                .map(|&i| match &ended[i] {
                    Some(Ended::Done(state, _)) => state.clone(),
                    _ => unreachable!("a settled ring"),
                })
                .collect();
            g.into_iter().zip(integrate_lanes(&ms, &measure, &ss)).collect()
        })
        .collect();
    let mut out: Vec<Option<Observables>> = (0..count).map(|_| None).collect();
    for (i, o) in measured.into_iter().flatten() {
        out[i] = Some(o);
    }
    (0..count)
        .map(|i| match ended[i].take().expect("every ring ended its transient") {
            Ended::Diverged(period) => observables::diverged(models[i].n, period),
            Ended::Whole(o) => *o,
            Ended::Done(_, settling) => out[i]
                .take()
                .expect("measured")
                .after_transient(settling.periods(), settling.settled()),
        })
        .collect()
}

/// One worker: the rings of `queue` (indices into `models`, one size and topology) that it
/// takes from the shared position `next`, each through its whole transient.
fn work(
    models: &[Physical],
    states: &[Vec<f64>],
    plan: &Plan,
    queue: &[usize],
    next: &AtomicUsize,
) -> Vec<(usize, Ended)> {
    let take = || queue.get(next.fetch_add(1, Ordering::Relaxed)).copied();
    macro_rules! dispatch {
        ($($n:literal)*) => {
            match models[queue[0]].n {
                $($n => return by_target::<$n>(models, states, plan, &take),)*
                _ => {}
            }
        };
    }
    if has_kernel(models[queue[0]].n) {
        dispatch!(2 3 4 5 6 7 8 9 10 11 12 13 14 15 16);
    }
    // Sizes without a lane kernel: the scalar reference, which runs the adaptive transient
    // itself, whole.
    std::iter::from_fn(take)
        .map(|i| {
            (
                i,
                Ended::Whole(Box::new(crate::physics::integrate::integrate::<f64>(
                    &models[i], plan, &states[i],
                ))),
            )
        })
        .collect()
}

type Take<'a> = dyn Fn() -> Option<usize> + 'a;

crate::physics::simd::by_cpu_features! {
    fn by_target<const N: usize>(
        models: &[Physical],
        states: &[Vec<f64>],
        plan: &Plan,
        take: &Take,
    ) -> Vec<(usize, Ended)> => lanes + true / false
}

/// The lanes working through the rings `take` gives, inlined into each target-feature variant
/// (`WIDE` for AVX-512: the lane kernel's shape, see `rk4_step`).
#[inline(always)]
fn lanes<const N: usize, const WIDE: bool>(
    models: &[Physical],
    states: &[Vec<f64>],
    plan: &Plan,
    take: &Take,
) -> Vec<(usize, Ended)> {
    let mut out = Vec::new();
    // The ring in each lane and its settle check.
    let mut lane: [Option<(usize, Settling)>; LANES] = std::array::from_fn(|_| None);
    let mut s: State<N> = [[ZERO; N]; 4];
    let Some(first) = take() else { return out };
    let mut p = LaneParams::<N>::new(&vec![models[first].clone(); LANES], plan);
    let period = plan.steps_per_period as u64;
    let drive = DriveTable::<f64>::new(period as usize);
    // Lane l takes ring `i` (or rests at zero with none).
    let put = |l: usize, i: Option<usize>, p: &mut LaneParams<N>, s: &mut State<N>| {
        for a in 0..4 {
            for j in 0..N {
                s[a][j][l] = i.map_or(0.0, |i| states[i][a * N + j]);
            }
        }
        if let Some(i) = i {
            p.set(l, &models[i], plan);
        }
        i.map(|i| (i, Settling::new(plan)))
    };
    lane[0] = put(0, Some(first), &mut p, &mut s);
    for l in 1..LANES {
        lane[l] = put(l, take(), &mut p, &mut s);
    }
    let mut start = s;
    let mut stages = Stages::new();
    while lane.iter().any(Option::is_some) {
        let half = p.h.map(|h| h * 0.5);
        let sixth = p.h.map(|h| h / 6.0);
        for k in 0..period {
            rk4_step::<N, WIDE>(&p, &mut s, drive.at_step(k), &half, &sixth, &mut stages);
        }
        for l in 0..LANES {
            let Some((i, settling)) = &mut lane[l] else { continue };
            let i = *i;
            let bad =
                s.iter().flatten().any(|v| !v[l].is_finite() || v[l].abs() > DIVERGENCE_BOUND);
            let end = if bad {
                Some(Ended::Diverged(settling.periods() + 1))
            } else if settling.period(residual(&s, &start, l)) {
                let state = (0..4 * N).map(|k| s[k / N][k % N][l]).collect();
                Some(Ended::Done(state, settling.clone()))
            } else {
                None
            };
            if let Some(e) = end {
                out.push((i, e));
                lane[l] = put(l, take(), &mut p, &mut s);
            }
            for a in 0..4 {
                for j in 0..N {
                    start[a][j][l] = s[a][j][l];
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::integrate::integrate;
    use crate::physics::model::Coupling;
    use crate::physics::plan::initial_state;

    /// Every ring is the scalar reference bit for bit: rings that settle early and rings that
    /// run long, one that diverges, two topologies, a size without a lane kernel.
    #[test]
    fn adaptive_lanes_equal_the_scalar_reference_exactly() {
        let plan = Plan {
            transient: Transient::Auto,
            settle_tolerance: 1e-6,
            max_transient_periods: 2500,
            measure_periods: 4,
            ..Plan::default()
        };
        let mut models: Vec<Physical> = (0..70)
            .map(|k| Physical { lambda: -0.90 + 0.0006 * k as f64, ..Physical::default() })
            .collect();
        models[5].a_d = 3e-2;
        models[5].cubic = -2000.0;
        for m in &mut models[60..66] {
            m.coupling = Coupling::Unidirectional;
            m.lambda = 0.05;
        }
        models.push(Physical { n: 17, ..Physical::default() });
        let states: Vec<Vec<f64>> = models.iter().map(|m| initial_state(m, &plan, None)).collect();
        let lanes = run(&plan, &models, &states);
        let mut long = 0;
        for (i, m) in models.iter().enumerate() {
            let scalar = integrate::<f64>(m, &plan, &states[i]);
            if scalar.status == observables::Status::Diverged {
                assert_eq!(lanes[i].status, scalar.status);
                assert_eq!(lanes[i].diverged_period, scalar.diverged_period);
            } else {
                assert_eq!(lanes[i], scalar, "ring {i}");
            }
            long += usize::from(scalar.transient_periods > 1024);
        }
        assert_eq!(lanes[5].status, observables::Status::Diverged);
        assert!(long >= 6, "{long} rings ran long");
    }
}
