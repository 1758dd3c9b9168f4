//! The dispatch schedule of a run: the transient and each measurement window cut into
//! dispatches of at most [`CHUNK_STEPS`] RK4 steps (lavapipe silently stops an invocation after
//! 65,535 loop iterations; real drivers have watchdogs), the ring state kept in the storage
//! buffer between them.

use crate::physics::plan::{window_start, Plan};

pub use crate::physics::plan::CHUNK_STEPS;

/// One dispatch of the run plan: `steps` steps from global step `start`; measuring chunks
/// write their sums to slot `slot` and belong to measurement window `window`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Piece {
    pub start: u64,
    pub steps: u64,
    /// `Some((slot, window))` for a measuring chunk.
    pub measure: Option<(u32, usize)>,
}

/// Split a run into dispatches: the transient, then each measurement window, in chunks of at
/// most [`CHUNK_STEPS`] steps; no chunk straddles two windows.
pub fn pieces(plan: &Plan) -> Vec<Piece> {
    let p = plan.steps_per_period as u64;
    let mut spans = vec![(plan.transient_periods * p, None)];
    for w in 0..plan.windows as u64 {
        let periods = window_start(plan, w + 1) - window_start(plan, w);
        spans.push((periods * p, Some(w as usize)));
    }
    // Whole periods per chunk where a period fits, so that every period of the window is
    // compared with the next inside one dispatch (`period_error`).
    let chunk = if p <= CHUNK_STEPS { CHUNK_STEPS / p * p } else { CHUNK_STEPS };
    let mut out = Vec::new();
    let (mut start, mut slot) = (0u64, 0u32);
    for (len, window) in spans {
        let end = start + len;
        while start < end {
            let steps = chunk.min(end - start);
            let measure = window.map(|h| {
                slot += 1;
                (slot - 1, h)
            });
            out.push(Piece { start, steps, measure });
            start += steps;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pieces_cover_the_run_without_straddling_windows() {
        let plan = Plan { transient_periods: 100, measure_periods: 65, ..Plan::default() };
        let ps = pieces(&plan);
        let p = 64;
        assert_eq!(ps.iter().map(|x| x.steps).sum::<u64>(), 165 * p);
        for w in ps.windows(2) {
            assert_eq!(w[0].start + w[0].steps, w[1].start);
        }
        assert!(ps.iter().all(|x| x.steps <= CHUNK_STEPS));
        let odd = Plan { steps_per_period: 100, ..plan.clone() };
        assert!(pieces(&odd).iter().all(|x| x.start % 100 == 0 && x.steps % 100 == 0));
        let first_half_end = (100 + 32) * p;
        for x in &ps {
            match x.measure {
                None => assert!(x.start + x.steps <= 100 * p),
                Some((_, 0)) => assert!(x.start >= 100 * p && x.start + x.steps <= first_half_end),
                Some((_, _)) => assert!(x.start >= first_half_end),
            }
        }
        let slots: Vec<u32> = ps.iter().filter_map(|x| x.measure.map(|m| m.0)).collect();
        assert_eq!(slots, (0..slots.len() as u32).collect::<Vec<_>>());
        // Seven windows of 65 periods: starts at 0, 9, 18, 27, 37, 46, 55 (then 65).
        let seven = Plan { windows: 7, ..plan.clone() };
        for x in pieces(&seven) {
            if let Some((_, w)) = x.measure {
                let (a, b) = (window_start(&seven, w as u64), window_start(&seven, w as u64 + 1));
                assert!(x.start >= (100 + a) * p && x.start + x.steps <= (100 + b) * p, "{x:?}");
            }
        }
        assert_eq!(window_start(&seven, 4), 37);
    }
}
