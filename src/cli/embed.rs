//! For a program that runs gyroscan's commands in its own process (the Python package): what it
//! shares with the commands it runs, in place of the signals and the files of a command line.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// What an embedding shares with the commands it runs ([`embedded`]).
#[derive(Debug, Default)]
pub struct Embedded {
    /// A signal's number stored here (2 for SIGINT) stops a running scan at its next chunk
    /// boundary as that signal would, its rows kept in the partial file for `--resume`.
    pub stop: Arc<AtomicUsize>,
    /// Points of the running scan finished and on disk (those kept by a resume included).
    pub done: AtomicUsize,
    /// Points of the running scan (of its shard); 0 until it knows.
    pub total: AtomicUsize,
    /// A grid file the embedder wrote for the command (from a dict, from TOML text) and the
    /// name that messages, manifests and records give it instead of its temporary path, so
    /// that the same grid gives the same bytes run after run.
    pub grid_name: Mutex<Option<(PathBuf, String)>>,
}

impl Embedded {
    /// Ready for the next command: no stop asked, no progress, no grid named.
    pub fn reset(&self) {
        for a in [&*self.stop, &self.done, &self.total] {
            a.store(0, Ordering::SeqCst);
        }
        *self.grid_name.lock().unwrap_or_else(|e| e.into_inner()) = None;
    }

    /// The name given to the grid file at `path`, where the embedder named it.
    pub fn name_of(&self, path: &Path) -> Option<String> {
        let named = self.grid_name.lock().unwrap_or_else(|e| e.into_inner());
        named.as_ref().filter(|(p, _)| p == path).map(|(_, name)| name.clone())
    }
}

pub(super) static EMBEDDED: std::sync::OnceLock<Embedded> = std::sync::OnceLock::new();

/// The embedding's shared state. From the first call on, no command installs a signal handler
/// (Python keeps its Ctrl-C as KeyboardInterrupt): the embedder stops a scan through
/// [`Embedded::stop`], reads its progress from [`Embedded::done`] and [`Embedded::total`],
/// and calls [`Embedded::reset`] before each command.
pub fn embedded() -> &'static Embedded {
    EMBEDDED.get_or_init(Embedded::default)
}
