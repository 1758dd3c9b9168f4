//! The CPU backend's adaptive transients (`transient = "auto"`): every ring integrated until it
//! settles ([`crate::settle`]), with no lane idling while rings wait.
//!
//! The transients run in rounds. In a round, each group of up to [`QUEUE`] rings of one size
//! and topology is a queue for the [`LANES`] lanes of the kernel: a lane whose ring has settled,
//! diverged, reached the cap or used this round's [`ROUND_PERIODS`] takes the next ring. Rings
//! still under way after the round go, with their settle checks, into the next one, packed
//! densely, so that a few slow rings near a boundary never hold a whole group of lanes. Then
//! every settled ring measures from its own state, [`LANES`] at a time (a transient of whole
//! periods leaves each ring at drive phase 0, so they measure in step). Each ring's arithmetic
//! is the scalar reference's ([`crate::integrate::integrate`]), bit for bit, whatever the
//! grouping.

#![expect(
    clippy::needless_range_loop,
    reason = "indexed loops over the lane layout, as in the lane kernel"
)]

use rayon::prelude::*;

use super::lanes::{
    has_kernel, integrate_lanes, residual, rk4_step, LaneParams, State, LANES, ZERO,
};
use crate::model::{DriveTable, Physical};
use crate::observables::{self, Observables};
use crate::plan::{Plan, Transient, DIVERGENCE_BOUND};
use crate::settle::Settling;

/// Rings per queue of one kernel call.
pub const QUEUE: usize = 8 * LANES;

/// Periods a ring may run per round before it waits for the next.
pub const ROUND_PERIODS: u64 = 1024;

/// A ring's transient under way: its state at a period start and its settle check.
#[derive(Clone)]
pub struct Transit {
    pub state: Vec<f64>,
    pub settling: Settling,
}

/// Where a ring's transient stands after a round.
enum Leg {
    Going(Transit),
    /// Settled, or at the cap.
    Done(Transit),
    /// Diverged after this many periods.
    Diverged(u64),
}

/// Integrate every ring (`models[i]` from `states[i]`) through its adaptive transient and its
/// measurement, on the current rayon pool.
pub fn run(plan: &Plan, models: &[Physical], states: &[Vec<f64>]) -> Vec<Observables> {
    assert_eq!(plan.transient, Transient::Auto);
    let count = models.len();
    let mut legs: Vec<Option<Leg>> = states
        .iter()
        .map(|s| Some(Leg::Going(Transit { state: s.clone(), settling: Settling::new(plan) })))
        .collect();
    loop {
        let going: Vec<usize> =
            (0..count).filter(|&i| matches!(legs[i], Some(Leg::Going(_)))).collect();
        if going.is_empty() {
            break;
        }
        // Queues of one ring size and topology, in grid order.
        let mut queues: Vec<Vec<usize>> = Vec::new();
        for &i in &going {
            let same = queues.last().is_some_and(|q: &Vec<usize>| {
                let m = &models[q[0]];
                q.len() < QUEUE && (m.n, m.coupling) == (models[i].n, models[i].coupling)
            });
            match same {
                true => queues.last_mut().expect("a queue").push(i),
                false => queues.push(vec![i]),
            }
        }
        let taken: Vec<Vec<(usize, Transit)>> = queues
            .iter()
            .map(|q| {
                q.iter()
                    .map(|&i| match legs[i].take() {
                        Some(Leg::Going(t)) => (i, t),
                        _ => unreachable!("a ring under way"),
                    })
                    .collect()
            })
            .collect();
        let results: Vec<Vec<(usize, Leg)>> = taken
            .into_par_iter()
            .map(|q| {
                let ms: Vec<&Physical> = q.iter().map(|(i, _)| &models[*i]).collect();
                let (ids, rings): (Vec<usize>, Vec<Transit>) = q.into_iter().unzip();
                ids.into_iter().zip(round(&ms, plan, rings)).collect()
            })
            .collect();
        for (i, leg) in results.into_iter().flatten() {
            legs[i] = Some(leg);
        }
    }
    // The measurements, from the settled states, with no transient left to run.
    let measure = Plan { transient: Transient::Fixed, transient_periods: 0, ..plan.clone() };
    let done: Vec<usize> = (0..count).filter(|&i| matches!(legs[i], Some(Leg::Done(_)))).collect();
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
                .map(|&i| match &legs[i] {
                    Some(Leg::Done(t)) => t.state.clone(),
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
        .map(|i| match legs[i].take().expect("every ring ended its transient") {
            Leg::Diverged(period) => observables::diverged(models[i].n, period),
            Leg::Going(_) => unreachable!("every ring ended its transient"),
            Leg::Done(t) => {
                let mut o = out[i].take().expect("measured");
                let periods = t.settling.periods();
                o.transient_periods = periods;
                o.settled = t.settling.settled();
                if let Some(d) = &mut o.diverged_period {
                    *d += periods;
                }
                o
            }
        })
        .collect()
}

/// One round of the rings of one queue (one size and topology): each through up to
/// [`ROUND_PERIODS`] more periods of its transient.
fn round(models: &[&Physical], plan: &Plan, rings: Vec<Transit>) -> Vec<Leg> {
    macro_rules! dispatch {
        ($($n:literal)*) => {
            match models[0].n {
                $($n => return by_target::<$n>(models, plan, rings),)*
                _ => {}
            }
        };
    }
    if has_kernel(models[0].n) && models.iter().all(|m| m.noise_d == 0.0) {
        dispatch!(2 3 4 5 6 7 8 9 10 11 12 13 14 15 16);
    }
    models.iter().zip(rings).map(|(m, t)| scalar_round(m, plan, t)).collect()
}

/// [`round`] of one ring on the scalar reference, for sizes without a lane kernel.
fn scalar_round(model: &Physical, plan: &Plan, mut t: Transit) -> Leg {
    let ring = model.ring::<f64>();
    let p = plan.steps_per_period as u64;
    let h = crate::plan::step(&ring, plan);
    let drive = DriveTable::<f64>::new(p as usize);
    let mut rk4 = crate::model::Rk4::new(4 * model.n);
    let mut start = t.state.clone();
    for _ in 0..ROUND_PERIODS {
        for k in 0..p {
            rk4.step(&ring, &mut t.state, h, drive.at_step(k), [&[], &[], &[]]);
        }
        if crate::plan::out_of_bounds(&t.state) {
            return Leg::Diverged(t.settling.periods() + 1);
        }
        if t.settling.period(crate::integrate::residual(&t.state, &start, model.n)) {
            return Leg::Done(t);
        }
        start.copy_from_slice(&t.state);
    }
    Leg::Going(t)
}

fn by_target<const N: usize>(models: &[&Physical], plan: &Plan, rings: Vec<Transit>) -> Vec<Leg> {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F (checked just above).
            return unsafe { round_avx512::<N>(models, plan, rings) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { round_avx2::<N>(models, plan, rings) };
        }
    }
    round_lanes::<N>(models, plan, rings)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn round_avx512<const N: usize>(
    models: &[&Physical],
    plan: &Plan,
    rings: Vec<Transit>,
) -> Vec<Leg> {
    round_lanes::<N>(models, plan, rings)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn round_avx2<const N: usize>(
    models: &[&Physical],
    plan: &Plan,
    rings: Vec<Transit>,
) -> Vec<Leg> {
    round_lanes::<N>(models, plan, rings)
}

/// The lanes working through the queue `rings`, inlined into each target-feature variant.
#[inline(always)]
fn round_lanes<const N: usize>(models: &[&Physical], plan: &Plan, rings: Vec<Transit>) -> Vec<Leg> {
    let count = models.len();
    let lane_models: Vec<Physical> = (0..LANES).map(|l| models[l.min(count - 1)].clone()).collect();
    let mut p = LaneParams::<N>::new(&lane_models, plan);
    let mut s: State<N> = [[ZERO; N]; 4];
    let mut rings: Vec<Option<Transit>> = rings.into_iter().map(Some).collect();
    let mut legs: Vec<Option<Leg>> = (0..count).map(|_| None).collect();
    // The ring in each lane, and the periods it has run this round.
    let mut lane: [Option<(usize, u64)>; LANES] = [None; LANES];
    let mut next = 0;
    let period = plan.steps_per_period as u64;
    let drive = DriveTable::<f64>::new(period as usize);
    // Lane l takes the next ring of the queue, or rests when there is none.
    type Lanes = [Option<(usize, u64)>; LANES];
    let mut refill = |l: usize,
                      p: &mut LaneParams<N>,
                      s: &mut State<N>,
                      lane: &mut Lanes,
                      rings: &[Option<Transit>]| {
        lane[l] = (next < count).then_some((next, 0));
        for a in 0..4 {
            for j in 0..N {
                s[a][j][l] = match lane[l] {
                    Some((i, _)) => rings[i].as_ref().expect("queued").state[a * N + j],
                    None => 0.0,
                };
            }
        }
        if let Some((i, _)) = lane[l] {
            p.set(l, models[i], plan);
            next += 1;
        }
    };
    for l in 0..LANES {
        refill(l, &mut p, &mut s, &mut lane, &rings);
    }
    let mut start = s;
    while lane.iter().any(Option::is_some) {
        let half = p.h.map(|h| h * 0.5);
        let sixth = p.h.map(|h| h / 6.0);
        for k in 0..period {
            rk4_step(&p, &mut s, drive.at_step(k), &half, &sixth);
        }
        for l in 0..LANES {
            let Some((i, used)) = lane[l] else { continue };
            let t = rings[i].as_mut().expect("in a lane");
            let bad =
                s.iter().flatten().any(|v| !v[l].is_finite() || v[l].abs() > DIVERGENCE_BOUND);
            let leg = if bad {
                Some(Leg::Diverged(t.settling.periods() + 1))
            } else {
                let done = t.settling.period(residual(&s, &start, l));
                if done || used + 1 == ROUND_PERIODS {
                    for a in 0..4 {
                        for j in 0..N {
                            t.state[a * N + j] = s[a][j][l];
                        }
                    }
                    let t = rings[i].take().expect("in a lane");
                    Some(if done { Leg::Done(t) } else { Leg::Going(t) })
                } else {
                    None
                }
            };
            match leg {
                Some(leg) => {
                    legs[i] = Some(leg);
                    refill(l, &mut p, &mut s, &mut lane, &rings);
                }
                None => lane[l] = Some((i, used + 1)),
            }
            for a in 0..4 {
                for j in 0..N {
                    start[a][j][l] = s[a][j][l];
                }
            }
        }
    }
    legs.into_iter().map(|l| l.expect("every ring of the queue ran")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::integrate;
    use crate::model::Coupling;
    use crate::plan::initial_state;

    /// Every ring is the scalar reference bit for bit: more rings than one queue, rings that
    /// run past a round, one that diverges, two topologies, a size without a lane kernel.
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
            long += usize::from(scalar.transient_periods > ROUND_PERIODS);
        }
        assert_eq!(lanes[5].status, observables::Status::Diverged);
        assert!(long >= 6, "{long} rings ran past a round");
    }
}
