"""The other commands from Python: their physics, and the same tables as the command line."""

import math

import numpy as np
import pyarrow as pa
import pytest

import gyroscan
from conftest import ROOT, have_gpu

FIG7 = ROOT / "examples/fig7.toml"
FIG4 = ROOT / "examples/fig4.toml"
FIG15 = ROOT / "examples/fig15.toml"


def same_bytes_as_the_command_line(out, cli, *args):
    """Whether the command line, writing the same `out` (its record names the file), writes the
    bytes the Python call wrote there."""
    ours = out.read_bytes()
    out.unlink()
    cli(*args, "--out", out)
    return out.read_bytes() == ours


def test_boundary_finds_fig7s_lambda_c_and_writes_the_command_lines_table(tmp_path, cli):
    b = gyroscan.boundary(FIG7, along="lambda", backend="cpu", out=tmp_path / "py.csv")
    assert b.num_rows == 20
    df = b.to_pandas()
    # docs/boundary.md: λ_c = −0.8836534 at A_d = 1e-3 (to 1e-7); the fig7 axis has 1e-3 near.
    row = df.loc[(df["A_d"] - 1e-3).abs().idxmin()]
    assert abs(row["A_d"] - 1e-3) < 6e-5
    assert -0.8845 < row["lambda_c"] < -0.8830
    assert df["lambda_c"].is_monotonic_decreasing  # a stronger drive needs a more negative λ
    assert b.record["varying"]
    assert same_bytes_as_the_command_line(tmp_path / "py.csv", cli, "boundary", "--grid", FIG7,
                                          "--along", "lambda", "--backend", "cpu", "--quiet")


def test_continue_finds_the_branch_point_at_lambda_c():
    c = gyroscan.continue_(FIG4, "lambda", backend="cpu").to_pandas()
    bp = c[c["point_type"] == "BP"]
    assert len(bp) == 1
    # At A_d = 1e-3, Ω_z = 308: the Floquet λ_c = −0.8836534 (docs/boundary.md).
    assert abs(bp["lambda"].iloc[0] - (-0.8836534)) < 1e-5
    assert set(c["start"]) == {"scan", "BP"}  # the branches switched onto there


def test_continue_writes_the_command_lines_table(tmp_path, cli):
    # Read back from CSV, the columns keep the types Parquet gives them (an empty cell null).
    c = gyroscan.continue_(FIG4, "lambda", backend="cpu", out=tmp_path / "py.csv")
    p = gyroscan.continue_(FIG4, "lambda", backend="cpu", out=tmp_path / "py.parquet")
    assert pa.types.is_integer(c.table.schema.field("parent_branch").type)
    assert c.to_pandas()["point_type"].isna().sum() == p.to_pandas()["point_type"].isna().sum() > 0
    assert same_bytes_as_the_command_line(tmp_path / "py.parquet", cli, "continue", "--grid",
                                          FIG4, "--along", "lambda", "--backend", "cpu", "--quiet")


def test_response_has_the_softening_branches_and_their_saddle_nodes(tmp_path, cli):
    r = gyroscan.response(FIG15, backend="cpu", out=tmp_path / "py.parquet")
    df = r.to_pandas()
    folds = df[df["kind"] == "saddle_node"]
    assert len(folds) == 2
    # cubic < 0 (softening): the resonance leans to frequencies below w_n = sqrt(k/m).
    w_n = math.sqrt(2.6494 / 1e-9)
    assert (folds["drive_frequency"] < w_n).all()
    assert not df[df["kind"] == "point"]["stable"].all()  # the middle branch is unstable
    assert same_bytes_as_the_command_line(tmp_path / "py.parquet", cli, "response", "--grid",
                                          FIG15, "--backend", "cpu", "--quiet")


def test_equilibria_below_lambda_c_match_their_closed_forms():
    kappa, mu, lam = 2.6494, 2.933, -0.9
    e = gyroscan.equilibria(3, lambda_=lam).to_pandas()
    # (0, +s, −s): κ s + μ s³ + 3 λ s = 0, so s² = −(κ + 3λ)/μ; a saddle (one unstable direction).
    s = math.sqrt(-(kappa + 3 * lam) / mu)
    saddle = e[(e["x_1"] == 0.0) & (e["x_2"] > 0)]
    assert len(saddle) == 1
    assert abs(saddle["x_2"].iloc[0] - s) < 1e-12 and abs(saddle["x_3"].iloc[0] + s) < 1e-12
    assert saddle["unstable_directions"].iloc[0] == 1
    assert e[e["pattern"] == "abb"]["stable"].all()
    assert len(e) == 13
    # Above λ_c = −κ/3 only the origin is left.
    assert len(gyroscan.equilibria(3, lambda_=-0.8).to_pandas()) == 1


def test_a_trace_is_its_rows_point_by_where_or_by_number():
    grid = ROOT / "examples/adlambda.toml"
    # numpy's scalars, as a notebook has them, are numbers too.
    by_where = gyroscan.trace(grid, where={"lambda": np.float64(-0.89), "A_d": 1e-3}, periods=5)
    # Row-major, the last axis fastest: A_d index 15 (nearest 1e-3 of 32), λ index 6 of 64.
    a_d = [1e-4 + i * (2e-3 - 1e-4) / 31 for i in range(32)]
    i = min(range(32), key=lambda k: abs(a_d[k] - 1e-3))
    lam = [-0.9 + k * 0.04 / 63 for k in range(64)]
    k = min(range(64), key=lambda q: abs(lam[q] + 0.89))
    by_point = gyroscan.trace(grid, point=i * 64 + k, periods=5)
    assert by_where.samples.equals(by_point.samples)
    assert by_where.samples.num_rows == 5 * 64
    assert by_where.samples.column_names[:4] == ["t", "x_1", "x_2", "x_3"]
    # The summed sense output's spectrum peaks at the drive frequency (51650 rad/s).
    sp = by_where.spectrum.to_pandas()
    peak = sp.loc[sp["amplitude"].idxmax(), "frequency"]
    assert abs(peak - 51650.0) < 51650.0 / 5


def test_a_trace_keeps_its_picture_where_asked(tmp_path):
    tr = gyroscan.trace(ROOT / "examples/adlambda.toml", point=0, periods=2,
                        out=tmp_path / "t.csv", picture=tmp_path / "t.svg")
    assert tr.picture.read_text().startswith("<svg")
    assert (tmp_path / "t.spectrum.csv").is_file()


def test_bench_times_the_cpu_in_ring_steps_per_second():
    r = gyroscan.bench(rings=64, periods=4, n=[3], cpu=True)
    cpu = [run for run in r["runs"] if run["device"]["kind"] == "cpu"]
    assert len(cpu) == 1
    assert cpu[0]["ring_steps"] == 64 * 4 * 64
    assert cpu[0]["ring_steps_per_second"] > 0


def test_validate_holds_the_gpu_to_the_cpu():
    if not have_gpu():
        pytest.skip("no GPU adapter (install mesa-vulkan-drivers for lavapipe)")
    grid = {"model": {"n": 3}, "axes": {"lambda": [-0.9, -0.87], "A_d": [5e-4, 1e-3]},
            "integration": {"transient_periods": 200, "measure_periods": 20}}
    v = gyroscan.validate(grid)
    assert v["passed"] is True
    assert v["points"] == 4
    assert v["amplitude"] <= v["tolerances"]["amplitude"]
    assert v["device"]["kind"] == "gpu"


def test_no_adapter_for_backend_gpu_raises_as_the_command_line_exits_1():
    if have_gpu():
        pytest.skip("a GPU adapter exists here: backend='gpu' does not fail")
    with pytest.raises(gyroscan.GyroscanError):
        gyroscan.scan(ROOT / "examples/fig4.toml", backend="gpu", progress=False)
