"""The Python package against the command line: the same rows, the same errors."""

import pathlib
import subprocess

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import gyroscan

ROOT = pathlib.Path(__file__).resolve().parents[2]
SMALL = {
    "model": {"n": 3, "Omega_z": 308.0},
    "axes": {"lambda": {"from": -0.9, "to": -0.86, "steps": 5}, "A_d": [5e-4, 1e-3]},
    "integration": {"transient_periods": 100, "measure_periods": 20, "seed": 1},
}


def test_the_example_map_has_its_2048_rows():
    t = gyroscan.scan(ROOT / "examples/adlambda.toml", backend="cpu")
    assert t.num_rows == 2048
    assert t.manifest["points"] == 2048
    assert pa.table(t).num_rows == 2048


def test_a_dict_grid_gives_the_command_lines_parquet(tmp_path):
    grid = tmp_path / "g.toml"
    t = gyroscan.scan(SMALL, backend="cpu", out=tmp_path / "py.parquet")
    grid.write_text(gyroscan._gyroscan.toml_of_json(__import__("json").dumps(SMALL)))
    binary = ROOT / "target/release/gyroscan"
    if not binary.exists():
        pytest.skip("no target/release/gyroscan: run cargo build --release")
    subprocess.run([binary, "scan", "--grid", grid, "--out", tmp_path / "cli.parquet",
                    "--backend", "cpu", "--quiet"], check=True)
    # The same values, NaN where the CLI has NaN (pandas' equals holds NaN equal to NaN).
    assert pq.read_table(tmp_path / "cli.parquet").to_pandas().equals(t.to_pandas())
    assert t.num_rows == 10


def test_a_misspelt_key_raises_grid_error_naming_it():
    bad = {"model": {"lamda": -0.9}}
    with pytest.raises(gyroscan.GridError, match="lamda") as e:
        gyroscan.scan(bad, backend="cpu")
    assert isinstance(e.value, ValueError)
    assert "lambda" in str(e.value)


def test_ctrl_c_stops_a_scan_at_its_next_chunk_and_raises_keyboard_interrupt(tmp_path):
    import _thread
    import threading
    import time

    slow = {
        "model": {"n": 16},
        "axes": {"lambda": {"from": -0.9, "to": -0.3, "steps": 96}},
        "integration": {"transient_periods": 20000, "measure_periods": 100},
    }
    out = tmp_path / "slow.parquet"
    threading.Timer(1.0, _thread.interrupt_main).start()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        gyroscan.scan(slow, backend="cpu", out=out, chunk_points=2)
    # Stopped within a chunk of work (seconds), not at the end of the scan; nothing but the
    # resumable partial file is left.
    assert time.monotonic() - t0 < 30
    assert not out.exists()
    left = sorted(p.name for p in tmp_path.iterdir())
    assert all(n.startswith(".slow.parquet.partial") for n in left), left
