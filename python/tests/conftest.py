"""Shared by the package's tests: the repository root, the command-line binary, small grids."""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BINARY = ROOT / "target/release/gyroscan"

# A small map: 5 λ × 2 A_d at N = 3, short windows (a second on the CPU).
SMALL = {
    "model": {"n": 3, "Omega_z": 308.0},
    "axes": {"lambda": {"from": -0.9, "to": -0.86, "steps": 5}, "A_d": [5e-4, 1e-3]},
    "integration": {"transient_periods": 100, "measure_periods": 20, "seed": 1},
}


@pytest.fixture
def cli():
    """Run the `gyroscan` binary (built by `cargo build --release` or `cargo test --release`);
    the test skips without it, except under GYROSCAN_REQUIRE_BINARY=1 (.ci/run)."""
    if not BINARY.exists():
        if os.environ.get("GYROSCAN_REQUIRE_BINARY") == "1":
            pytest.fail(f"no {BINARY}: .ci/run builds it before the Python tests")
        pytest.skip(f"no {BINARY}: run cargo build --release")

    def run(*args, cwd=None):
        return subprocess.run([BINARY, *map(str, args)], check=True, cwd=cwd,
                              capture_output=True, text=True)

    return run


def have_gpu() -> bool:
    """Whether an adapter exists (a short validate); GYROSCAN_REQUIRE_GPU=1 makes a missing
    one a failure, as for the Rust tests."""
    import gyroscan

    try:
        gyroscan.bench(rings=64, periods=4, n=[3], cpu=False)["runs"][0]
        return True
    except (IndexError, gyroscan.GyroscanError):
        if os.environ.get("GYROSCAN_REQUIRE_GPU") == "1":
            pytest.fail("GYROSCAN_REQUIRE_GPU=1 but no GPU adapter was found")
        return False


def need(module: str):
    """Import an optional package a test needs; skip without it, except under
    GYROSCAN_REQUIRE_TOOLS=1 (.ci/run installs them), where its absence fails."""
    if os.environ.get("GYROSCAN_REQUIRE_TOOLS") == "1":
        return __import__(module)
    return pytest.importorskip(module)
