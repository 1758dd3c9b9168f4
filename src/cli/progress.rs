//! What a long scan says while it runs, and how it stops: a bar on a terminal, a line every
//! `--progress-interval` seconds off one (a log file, a batch job), and SIGINT or SIGTERM
//! turned into a stop at the next chunk boundary (a second one stops at once).

use std::io::IsTerminal;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::error::Error;

/// The progress of one scan: call [`Progress::report`] after every chunk.
pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
    /// Off a terminal: the interval between lines and when the last one printed.
    lines: Option<(Duration, Instant)>,
    stop: Stop,
    start: Instant,
    /// Points done when this process started (kept from an unfinished run).
    first: Option<usize>,
}

impl Progress {
    /// Progress of `points` points on stderr (nothing with `quiet`), lines every `interval`
    /// seconds when stderr is not a terminal; signals are caught from here on.
    pub fn new(points: usize, quiet: bool, interval: f64) -> Progress {
        let terminal = std::io::stderr().is_terminal();
        let bar = (!quiet && terminal).then(|| {
            let bar = indicatif::ProgressBar::new(points as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} points, {elapsed} elapsed, ETA {eta}, {msg}",
                )
                .expect("a valid template"),
            );
            bar
        });
        let lines =
            (!quiet && !terminal).then(|| (Duration::from_secs_f64(interval), Instant::now()));
        if let Some(e) = super::embed::EMBEDDED.get() {
            e.total.store(points, Ordering::SeqCst);
        }
        Progress { bar, lines, stop: Stop::catch(quiet), start: Instant::now(), first: None }
    }

    /// For a run whose points are not known in advance: no bar, lines of [`Progress::say`]
    /// every `interval` seconds (none with `quiet`), the signals caught.
    pub fn open_ended(quiet: bool, interval: f64) -> Progress {
        let lines = (!quiet).then(|| (Duration::from_secs_f64(interval), Instant::now()));
        Progress { bar: None, lines, stop: Stop::catch(quiet), start: Instant::now(), first: None }
    }

    /// Print `line(seconds since the start)` as a progress line if the interval has passed
    /// since the last one.
    pub fn say(&mut self, line: impl FnOnce(f64) -> String) {
        if let Some((every, last)) = &mut self.lines {
            if last.elapsed() >= *every {
                *last = Instant::now();
                eprintln!("gyroscan: {}", line(self.start.elapsed().as_secs_f64()));
            }
        }
    }

    /// `done` of `total` points finished and on disk, at `rate` ring-steps/s; an
    /// [`Error::Interrupted`] once a signal came, naming `partial` to resume from.
    pub fn report(
        &mut self,
        done: usize,
        total: usize,
        rate: f64,
        partial: &std::path::Path,
    ) -> Result<(), Error> {
        let first = *self.first.get_or_insert(done);
        if let Some(e) = super::embed::EMBEDDED.get() {
            e.done.store(done, Ordering::SeqCst);
            e.total.store(total, Ordering::SeqCst);
        }
        if let Some(b) = &self.bar {
            b.set_position(done as u64);
            if rate > 0.0 {
                b.set_message(format!("{rate:.2e} ring-steps/s"));
            }
        }
        if let Some((every, last)) = &mut self.lines {
            if last.elapsed() >= *every && done < total {
                *last = Instant::now();
                let secs = self.start.elapsed().as_secs_f64();
                let per_second = (done - first) as f64 / secs.max(1e-9);
                let eta = match per_second > 0.0 {
                    true => crate::output::scan::duration((total - done) as f64 / per_second),
                    false => "unknown".to_string(),
                };
                eprintln!(
                    "gyroscan: {done} of {total} points ({:.1} %), {rate:.3e} ring-steps/s, ETA {eta}",
                    100.0 * done as f64 / total.max(1) as f64
                );
            }
        }
        match done < total {
            true => self.stopped(|| {
                format!(
                    "{done} of {total} points are finished in {}; run the same command with --resume to compute the rest",
                    partial.display()
                )
            }),
            false => Ok(()),
        }
    }

    /// [`Error::Interrupted`] with `message` (what is kept, how to resume) once a signal
    /// came.
    pub fn stopped(&mut self, message: impl FnOnce() -> String) -> Result<(), Error> {
        let Some((signal, number)) = self.stop.signal() else {
            return Ok(());
        };
        if let Some(b) = self.bar.take() {
            b.abandon();
        }
        Err(Error::Interrupted { signal, number, message: message() })
    }

    /// Clear the bar.
    pub fn finish(self) {
        if let Some(b) = self.bar {
            b.finish_and_clear();
        }
    }
}

/// The first SIGINT or SIGTERM since [`Stop::catch`] (0: none yet).
struct Stop(Arc<AtomicUsize>);

impl Stop {
    /// Catch SIGINT and SIGTERM: the first is remembered (and said on stderr unless `quiet`),
    /// a second ends the process at once with 128 + its number. In an embedding
    /// ([`super::embed::embedded`]) the embedder's flag instead, no handler installed.
    #[cfg(unix)]
    fn catch(quiet: bool) -> Stop {
        use signal_hook::consts::{SIGINT, SIGTERM};
        if let Some(e) = super::embed::EMBEDDED.get() {
            return Stop(Arc::clone(&e.stop));
        }
        let seen = Arc::new(AtomicUsize::new(0));
        if let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) {
            let flag = Arc::clone(&seen);
            std::thread::spawn(move || {
                for number in signals.forever() {
                    if flag.swap(number as usize, Ordering::SeqCst) != 0 {
                        std::process::exit(128 + number);
                    }
                    if !quiet {
                        let name = signal_name(number as u8);
                        eprintln!(
                            "\ngyroscan: {name}: stopping after the chunk in flight, its rows kept for --resume (another {name} stops at once)"
                        );
                    }
                }
            });
        }
        Stop(seen)
    }

    #[cfg(not(unix))]
    fn catch(_quiet: bool) -> Stop {
        Stop(
            super::embed::EMBEDDED
                .get()
                .map_or_else(|| Arc::new(AtomicUsize::new(0)), |e| Arc::clone(&e.stop)),
        )
    }

    fn signal(&self) -> Option<(&'static str, u8)> {
        match self.0.load(Ordering::SeqCst) {
            0 => None,
            n => Some((signal_name(n as u8), n as u8)),
        }
    }
}

fn signal_name(number: u8) -> &'static str {
    match number {
        2 => "SIGINT",
        15 => "SIGTERM",
        _ => "a signal",
    }
}
