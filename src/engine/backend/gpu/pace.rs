//! Rings per dispatch steered to a target dispatch duration: a desktop GPU's watchdog (about
//! 2 s on Windows, a few seconds under a Linux display server) kills a dispatch that runs too
//! long, whatever the lavapipe cap on loop iterations leaves possible. A batch's dispatches run
//! at most [`CHUNK_STEPS`](super::CHUNK_STEPS) steps each, so their duration grows with the
//! rings of the batch; after each batch the next one of the same shader takes
//! rings × target / (measured duration of its longest dispatch), at most four times as many,
//! between [`MIN_RINGS`] and the batch limit of the buffers.
//!
//! The rings of a batch are integrated independently of each other, so the rows do not depend
//! on how the rings are batched: steering changes the speed, never the bytes (a test holds it).
//! The duration is the compute pass's, from timestamp queries where the adapter has them, else
//! the wall time of the submission (uploads and read-backs included, so longer: safe).
//!
//! On by default on hardware GPUs, with [`DISPATCH_TARGET`]; off on software adapters (lavapipe
//! has no watchdog, and smaller batches only cost it submissions).

use std::collections::HashMap;
use std::sync::Mutex;

use super::pipelines::ShaderKey;

/// The default target duration of one dispatch on a hardware GPU, seconds.
pub const DISPATCH_TARGET: f64 = 0.05;
/// The fewest rings a steered batch takes (a GPU kept busy whatever the measurement says).
pub const MIN_RINGS: usize = 256;
/// The rings of the first steered batch of a shader, before anything is measured.
pub const FIRST_RINGS: usize = 1 << 14;

/// The target and, per shader, the rings to take next.
#[derive(Debug)]
pub struct Pace {
    target: Mutex<Option<f64>>,
    next: Mutex<HashMap<ShaderKey, usize>>,
}

impl Pace {
    pub fn new(target: Option<f64>) -> Pace {
        Pace { target: Mutex::new(target), next: Mutex::new(HashMap::new()) }
    }

    pub fn target(&self) -> Option<f64> {
        *self.target.lock().unwrap()
    }

    /// A new target (seconds per dispatch, or none: batches as large as the buffers allow);
    /// what was learnt for the old one is forgotten.
    pub fn set_target(&self, target: Option<f64>) {
        *self.target.lock().unwrap() = target;
        self.next.lock().unwrap().clear();
    }

    /// Rings for the next batch of `key`, at most `limit`.
    pub fn rings(&self, key: ShaderKey, limit: usize) -> usize {
        match self.target() {
            None => limit,
            Some(_) => {
                let next = self.next.lock().unwrap().get(&key).copied();
                next.unwrap_or(FIRST_RINGS).clamp(MIN_RINGS.min(limit), limit)
            }
        }
    }

    /// A batch of `rings` of `key` whose longest dispatch took `seconds`.
    pub fn observe(&self, key: ShaderKey, rings: usize, seconds: f64, limit: usize) {
        let Some(target) = self.target() else { return };
        let want = if seconds > 0.0 && seconds.is_finite() {
            (rings as f64 * (target / seconds).min(4.0)) as usize
        } else {
            4 * rings
        };
        self.next.lock().unwrap().insert(key, want.clamp(MIN_RINGS.min(limit), limit));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::model::Coupling;

    #[test]
    fn batches_shrink_when_dispatches_are_slow_and_grow_when_fast() {
        let key: ShaderKey = (3, Coupling::Bidirectional, false);
        let pace = Pace::new(Some(0.05));
        assert_eq!(pace.rings(key, 1 << 20), FIRST_RINGS);
        assert_eq!(pace.rings(key, 1000), 1000);
        // Twice the target: half the rings.
        pace.observe(key, 1 << 14, 0.1, 1 << 20);
        assert_eq!(pace.rings(key, 1 << 20), 1 << 13);
        // Far under it: at most four times as many, never past the limit.
        pace.observe(key, 1 << 13, 1e-6, 1 << 20);
        assert_eq!(pace.rings(key, 1 << 20), 1 << 15);
        pace.observe(key, 1 << 15, 1e-6, 1 << 16);
        assert_eq!(pace.rings(key, 1 << 16), 1 << 16);
        // Far over it: never under MIN_RINGS.
        pace.observe(key, 1 << 14, 1e3, 1 << 20);
        assert_eq!(pace.rings(key, 1 << 20), MIN_RINGS);
        // Other shaders start afresh; no target, the limit.
        assert_eq!(pace.rings((8, Coupling::Bidirectional, false), 1 << 20), FIRST_RINGS);
        pace.set_target(None);
        assert_eq!(pace.rings(key, 1 << 20), 1 << 20);
    }
}
