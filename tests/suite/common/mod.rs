//! What the integration tests that run the `gyroscan` binary share.

use std::path::Path;
use std::process::{Command, Output};

/// The binary, to be given arguments (and environment) by the caller: the one cargo built, or
/// `GYROSCAN_BIN` where the test binary runs on another machine (`benches/device_check.sh`).
/// `--backend` defaults to `cpu` here (`GYROSCAN_BACKEND`): `auto` chooses from measured
/// rates, which would make a test's bytes depend on the machine; the tests of `auto` remove
/// the variable.
pub fn bin() -> Command {
    let mut cmd = match std::env::var_os("GYROSCAN_BIN") {
        Some(path) => Command::new(path),
        None => Command::new(env!("CARGO_BIN_EXE_gyroscan")),
    };
    cmd.env("GYROSCAN_BACKEND", "cpu");
    cmd
}

/// stderr of a run, which must never show a panic, whatever the input.
pub fn stderr(o: &Output) -> String {
    let text = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!text.contains("panicked"), "gyroscan panicked: {text}");
    text
}

/// Run `cmd` to the end; its stderr is checked for a panic.
pub fn run(cmd: &mut Command) -> Output {
    let o = cmd.output().unwrap();
    stderr(&o);
    o
}

/// `gyroscan ARGS` in `dir`.
pub fn gyroscan(dir: &Path, args: &[&str]) -> Output {
    run(bin().current_dir(dir).args(args))
}

/// The GPU backend, or `None` with a printed reason where no adapter exists; with
/// `GYROSCAN_REQUIRE_GPU=1` (CI) a missing adapter is a failure, never a skip.
#[allow(dead_code)]
pub fn gpu() -> Option<gyroscan::engine::backend::gpu::GpuBackend> {
    gpu_in(gyroscan::engine::backend::gpu::Precision::F32)
}

/// [`gpu`] computing in `precision` (f64 needs an adapter with SHADER_F64).
#[allow(dead_code)]
pub fn gpu_in(
    precision: gyroscan::engine::backend::gpu::Precision,
) -> Option<gyroscan::engine::backend::gpu::GpuBackend> {
    use gyroscan::engine::backend::Integrator;
    match gyroscan::engine::backend::gpu::GpuBackend::new_in(None, precision) {
        Ok(g) => {
            eprintln!("GPU tests on {}", g.describe());
            Some(g)
        }
        Err(e) if std::env::var("GYROSCAN_REQUIRE_GPU").as_deref() == Ok("1") => {
            panic!("GYROSCAN_REQUIRE_GPU=1 but no GPU adapter: {e}")
        }
        Err(e) => {
            eprintln!("skipping GPU test: {e}");
            None
        }
    }
}

/// Whether the program `name` (from the distribution, such as `pdftotext`) runs here; where it
/// does not, a printed reason and `false`, except with `GYROSCAN_REQUIRE_TOOLS=1` (CI, which
/// installs them), where that is a failure, never a skip.
#[allow(dead_code)]
pub fn tool(name: &str) -> bool {
    let found = Command::new(name).arg("-v").output().is_ok();
    if !found && std::env::var("GYROSCAN_REQUIRE_TOOLS").as_deref() == Ok("1") {
        panic!(
            "GYROSCAN_REQUIRE_TOOLS=1 but `{name}` does not run (apt-get install -y poppler-utils)"
        );
    }
    if !found {
        eprintln!("skipping the check with {name}: it is not installed (apt-get install -y poppler-utils)");
    }
    found
}

/// The text of every `<text>` element of the SVG at `path`, trimmed.
#[allow(dead_code)]
pub fn svg_texts(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| n.text().unwrap_or("").trim().to_string())
        .collect()
}

/// Wait until the partial CSV at `partial` holds at least `lines` lines (header included),
/// while `child` (the scan writing it) still runs: at most 120 s.
#[allow(dead_code)]
pub fn wait_for_lines(child: &mut std::process::Child, partial: &Path, lines: usize) {
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(partial).map(|t| t.lines().count()).unwrap_or(0) < lines {
        assert!(t0.elapsed() < std::time::Duration::from_secs(120), "no rows after 120 s");
        assert!(child.try_wait().unwrap().is_none(), "the scan ended before it could be stopped");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}
