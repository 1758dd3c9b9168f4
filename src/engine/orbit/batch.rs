//! Newton steps of many rows batched on a backend: every row's continuation runs on a thread of
//! its own, and each Jacobian it asks for waits until every row still running has asked for
//! one; then all of them go to the backend as one batch (one GPU dispatch for the lot), and each
//! row goes on with its own. The rows' residuals, parameter derivatives and everything else stay
//! on their threads in f64; only the Jacobians, 4N times the work of a residual, are batched.

use std::sync::{Condvar, Mutex};

use nalgebra::DMatrix;

use crate::engine::backend::Integrator;
use crate::error::Error;
use crate::physics::model::Physical;
use crate::physics::plan::Plan;

/// What the rows have asked for and what they got.
#[derive(Default)]
struct Pending {
    /// Rows still running.
    active: usize,
    /// Requests of this round: ticket, model, state, steps.
    requests: Vec<(u64, Physical, Vec<f64>, u32)>,
    /// Answers not yet taken, by ticket.
    answers: Vec<(u64, Option<DMatrix<f64>>)>,
    next: u64,
    /// How many batches went to the backend, and the largest.
    batches: usize,
    largest: usize,
    /// The first backend error: the rest of the run gets no Jacobians.
    error: Option<Error>,
}

/// The rows' meeting point with the backend.
pub struct Batcher<'a> {
    integrator: &'a dyn Integrator,
    plan: &'a Plan,
    pending: Mutex<Pending>,
    answered: Condvar,
}

impl<'a> Batcher<'a> {
    /// A batcher for `rows` rows on `integrator`.
    pub fn new(integrator: &'a dyn Integrator, plan: &'a Plan, rows: usize) -> Batcher<'a> {
        let pending = Pending { active: rows, ..Pending::default() };
        Batcher { integrator, plan, pending: Mutex::new(pending), answered: Condvar::new() }
    }

    /// The Jacobian of the flow of `model` over the first `steps` steps of a period from `u`,
    /// computed with every other running row's; None once the backend failed.
    pub fn jacobian(&self, model: &Physical, u: &[f64], steps: u32) -> Option<DMatrix<f64>> {
        let mut p = self.pending.lock().unwrap();
        if p.error.is_some() {
            return None;
        }
        let ticket = p.next;
        p.next += 1;
        p.requests.push((ticket, model.clone(), u.to_vec(), steps));
        if p.requests.len() >= p.active {
            self.dispatch(&mut p);
        }
        loop {
            if let Some(k) = p.answers.iter().position(|a| a.0 == ticket) {
                return p.answers.swap_remove(k).1;
            }
            p = self.answered.wait(p).unwrap();
        }
    }

    /// A row is done: the others no longer wait for it.
    pub fn leave(&self) {
        let mut p = self.pending.lock().unwrap();
        p.active -= 1;
        if !p.requests.is_empty() && p.requests.len() >= p.active {
            self.dispatch(&mut p);
        }
    }

    /// (batches sent, the largest) and the backend's error, if it failed.
    pub fn finish(self) -> ((usize, usize), Option<Error>) {
        let p = self.pending.into_inner().unwrap();
        ((p.batches, p.largest), p.error)
    }

    /// Send this round's requests, one backend call per number of steps, and wake the rows.
    fn dispatch(&self, p: &mut Pending) {
        let requests = std::mem::take(&mut p.requests);
        p.batches += 1;
        p.largest = p.largest.max(requests.len());
        for (steps, group) in crate::engine::backend::groups(requests.iter().map(|r| r.3)) {
            let models: Vec<Physical> = group.iter().map(|&i| requests[i].1.clone()).collect();
            let states: Vec<&[f64]> = group.iter().map(|&i| requests[i].2.as_slice()).collect();
            match self.integrator.jacobians(self.plan, &models, &states, steps) {
                Ok(ms) => p
                    .answers
                    .extend(group.iter().map(|&i| requests[i].0).zip(ms.into_iter().map(Some))),
                Err(e) => {
                    p.error.get_or_insert(e);
                    p.answers.extend(group.iter().map(|&i| (requests[i].0, None)));
                }
            }
        }
        self.answered.notify_all();
    }
}

/// Leaves the batcher when a row's thread is done, also when it panics.
pub struct Seat<'b, 'a>(pub &'b Batcher<'a>);

impl Drop for Seat<'_, '_> {
    fn drop(&mut self) {
        self.0.leave();
    }
}
