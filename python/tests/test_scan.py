"""gyroscan.scan against the command line: the same bytes, the same errors, Ctrl-C, resume."""

import json
import threading
import time

import pyarrow as pa
import pytest

import gyroscan
from conftest import ROOT, SMALL, have_gpu, need


def test_the_example_map_has_its_2048_rows():
    t = gyroscan.scan(ROOT / "examples/adlambda.toml", backend="cpu", progress=False)
    assert t.num_rows == 2048
    assert t.manifest["points"] == 2048
    assert pa.table(t).num_rows == 2048
    assert t.manifest["backend"]["kind"] == "cpu"


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_the_same_bytes_as_the_command_line(tmp_path, cli, suffix):
    grid = tmp_path / "g.toml"
    grid.write_text(gyroscan._gyroscan.toml_of_dict(SMALL))
    ours = tmp_path / f"py{suffix}"
    t = gyroscan.scan(grid, backend="cpu", out=ours, progress=False)
    theirs = tmp_path / f"cli{suffix}"
    cli("scan", "--grid", grid, "--out", theirs, "--backend", "cpu", "--quiet")
    assert ours.read_bytes() == theirs.read_bytes()
    assert t.path == ours and t.num_rows == 10
    # The manifest beside it records the same grid.
    cli_manifest = json.loads(theirs.with_suffix(".json").read_text())
    assert t.manifest["grid_sha256"] == cli_manifest["grid_sha256"]


def test_a_grid_as_toml_text_or_a_dict_gives_the_same_bytes_run_after_run(tmp_path):
    text = gyroscan._gyroscan.toml_of_dict(SMALL)
    a = gyroscan.scan(text, backend="cpu", out=tmp_path / "a.parquet", progress=False)
    b = gyroscan.scan(SMALL, backend="cpu", out=tmp_path / "b.parquet", progress=False)
    c = gyroscan.scan(SMALL, backend="cpu", out=tmp_path / "c.parquet", progress=False)
    assert b.path.read_bytes() == c.path.read_bytes()
    # The grid is named for what it was, not by the temporary file it was written to.
    assert (a.manifest["grid"], b.manifest["grid"]) == ("(grid text)", "(grid dict)")
    assert a.to_pandas().equals(b.to_pandas())


def test_a_misspelt_key_raises_grid_error_naming_it():
    bad = {"model": {"lamda": -0.9}}
    with pytest.raises(gyroscan.GridError, match="lamda") as e:
        gyroscan.scan(bad, backend="cpu")
    assert isinstance(e.value, ValueError)
    assert "lambda" in str(e.value)


def test_a_missing_grid_file_and_a_bad_out_are_grid_errors(tmp_path):
    with pytest.raises(gyroscan.GridError, match="no such file"):
        gyroscan.scan(tmp_path / "nowhere.toml")
    with pytest.raises(gyroscan.GridError, match=r"\.csv or \.parquet"):
        gyroscan.scan(SMALL, out=tmp_path / "map.txt")
    assert list(tmp_path.iterdir()) == []


def test_an_adapter_that_names_none_is_a_grid_error_as_on_the_command_line():
    with pytest.raises(gyroscan.GridError, match="--adapter no-such-gpu"):
        gyroscan.scan(SMALL, backend="gpu", adapter="no-such-gpu", progress=False)


SLOW = {
    "model": {"n": 16},
    "axes": {"lambda": {"from": -0.9, "to": -0.3, "steps": 96}},
    "integration": {"transient_periods": 20000, "measure_periods": 100},
}


def interrupt_after(seconds):
    import _thread

    threading.Timer(seconds, _thread.interrupt_main).start()


def test_ctrl_c_stops_a_scan_at_its_next_chunk_and_raises_keyboard_interrupt(tmp_path):
    out = tmp_path / "slow.parquet"
    interrupt_after(1.0)
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        gyroscan.scan(SLOW, backend="cpu", out=out, chunk_points=2, progress=False)
    # Stopped within a chunk of work (seconds), not at the end of the scan; nothing but the
    # resumable partial file is left.
    assert time.monotonic() - t0 < 30
    assert not out.exists()
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left and all(n.startswith(".slow.parquet.partial") for n in left), left


def test_an_interrupted_scan_resumes_to_the_same_bytes(tmp_path):
    grid = dict(SLOW, axes={"lambda": {"from": -0.9, "to": -0.3, "steps": 12}},
                integration={"transient_periods": 3000, "measure_periods": 50})
    whole = gyroscan.scan(grid, backend="cpu", out=tmp_path / "whole.csv", progress=False)
    out = tmp_path / "cut.csv"
    interrupt_after(0.5)
    with pytest.raises(KeyboardInterrupt):
        gyroscan.scan(grid, backend="cpu", out=out, chunk_points=1, progress=False)
    assert not out.exists()
    with pytest.raises(gyroscan.GridError, match="--resume"):
        gyroscan.scan(grid, backend="cpu", out=out, progress=False)
    done = gyroscan.scan(grid, backend="cpu", out=out, resume=True, progress=False)
    assert 0 < done.manifest["resumed_rows"] < 12, done.manifest.get("resumed_rows")
    assert out.read_bytes() == whole.path.read_bytes()


def test_progress_is_told_points_on_disk_up_to_the_whole_grid():
    seen = []
    grid = dict(SLOW, axes={"lambda": {"from": -0.9, "to": -0.3, "steps": 8}},
                integration={"transient_periods": 3000, "measure_periods": 50})
    class Record:
        """In place of the tqdm bar: what the engine tells it."""

        def __init__(self, show, what):
            pass

        def __call__(self, done, total):
            seen.append((done, total))

        def close(self):
            pass

    real = gyroscan._Bar
    gyroscan._Bar = Record
    try:
        gyroscan.scan(grid, backend="cpu", chunk_points=1, progress=True)
    finally:
        gyroscan._Bar = real
    assert seen, "no progress reported"
    assert all(total == 8 for _, total in seen)
    done = [d for d, _ in seen]
    assert done == sorted(done) and done[-1] == 8


def test_shards_merge_into_the_whole_scan(tmp_path):
    whole = gyroscan.scan(SMALL, backend="cpu", out=tmp_path / "whole.parquet", progress=False)
    parts = [gyroscan.scan(SMALL, backend="cpu", shard=f"{i}/3", out=tmp_path / f"s{i}.parquet",
                           progress=False) for i in range(3)]
    assert sum(p.num_rows for p in parts) == 10
    with pytest.raises(ValueError, match="merge the shards"):
        parts[0].to_xarray()
    merged = gyroscan.merge([p.path for p in reversed(parts)], tmp_path / "merged.parquet")
    assert merged.path.read_bytes() == whole.path.read_bytes()


def test_the_progress_bar_is_tqdms_and_ends_at_the_grids_points():
    need("tqdm")
    bar = gyroscan._Bar(True, "scan")
    bar(0, 8)
    bar(3, 8)
    bar(8, 8)
    assert (bar.bar.n, bar.bar.total) == (8, 8)
    bar.close()
    off = gyroscan._Bar(False, "scan")
    off(3, 8)
    assert off.bar is None


def test_heatmaps_and_the_class_map_go_beside_out(tmp_path):
    out = tmp_path / "m.csv"
    gyroscan.scan(SMALL, backend="cpu", out=out, heatmap=["sync_error"], png=True, progress=False)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert "m.png" in names and any(n.startswith("m.sync_error") for n in names), names
    with pytest.raises(gyroscan.GridError, match="out="):
        gyroscan.scan(SMALL, backend="cpu", png=True)


def test_two_threads_scan_one_after_the_other(tmp_path):
    # They share the engine's stop flag and progress counters: the second waits, and each gets
    # its own grid's rows.
    other = dict(SMALL, axes={"lambda": [-0.9, -0.88, -0.87]})
    results = {}

    def run(name, grid):
        results[name] = gyroscan.scan(grid, backend="cpu", progress=False)

    threads = [threading.Thread(target=run, args=("a", SMALL)),
               threading.Thread(target=run, args=("b", other))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results["a"].num_rows == 10 and results["b"].num_rows == 3
    assert results["a"].to_pandas().equals(gyroscan.scan(SMALL, backend="cpu", progress=False).to_pandas())


def test_unsettled_points_and_device_problems_are_python_warnings(monkeypatch):
    with pytest.warns(gyroscan.GyroscanWarning, match="10 of 10 points had not settled"):
        gyroscan.scan(SMALL, backend="cpu", progress=False)
    # A GPU that fails every dispatch: the scan goes on on the CPU, as on the command line,
    # and says so.
    if not have_gpu():
        pytest.skip("no GPU adapter to fail")
    monkeypatch.setenv("GYROSCAN_INJECT_GPU_FAULT", "after:0")
    with pytest.warns(gyroscan.GyroscanWarning, match="the rest of the scan runs on the CPU"):
        t = gyroscan.scan(SMALL, backend="gpu", progress=False)
    assert t.num_rows == 10
    assert t.manifest["warnings"] and t.manifest["backend"]["kind"] == "gpu"
