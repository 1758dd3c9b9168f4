//! Injected device faults, for testing the recovery (`GYROSCAN_INJECT_GPU_FAULT`). Read at run
//! time by every build, so that the tests run the binary `cargo build` makes (one compile of
//! the library for both); unset, as it is for every user, nothing is injected.

use crate::error::Error;

/// An injected device fault, for testing the recovery (`GYROSCAN_INJECT_GPU_FAULT`; read-backs
/// are counted from 0 over the whole run):
/// - `once:K`: read-back number K fails to map; `after:K`: every one from K on;
/// - `oom:K`: just before read-back K the device is asked for a buffer larger than it can
///   hold, an error that takes the uncaptured-error path of a real out-of-memory error;
/// - `lost:K`: the device is destroyed just before read-back K (a lost device).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Fault {
    Once(usize),
    After(usize),
    OutOfMemory(usize),
    Lost(usize),
}

impl Fault {
    /// The fault `GYROSCAN_INJECT_GPU_FAULT` asks for; none where it is unset or malformed.
    pub(super) fn from_env() -> Option<Fault> {
        let v = std::env::var("GYROSCAN_INJECT_GPU_FAULT").ok()?;
        let (mode, k) = v.split_once(':')?;
        let k = k.parse().ok()?;
        match mode {
            "once" => Some(Fault::Once(k)),
            "after" => Some(Fault::After(k)),
            "oom" => Some(Fault::OutOfMemory(k)),
            "lost" => Some(Fault::Lost(k)),
            _ => None,
        }
    }
}

pub(super) fn injected(adapter: &str, what: &str, call: usize) -> Error {
    Error::Backend(format!(
        "{adapter}: {what} (fault injected by GYROSCAN_INJECT_GPU_FAULT at read-back {call})"
    ))
}
