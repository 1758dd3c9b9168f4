"""The rows as Arrow (pyarrow, pandas, polars) and a lattice scan as an xarray Dataset."""

import numpy as np
import pyarrow as pa
import pytest

import gyroscan
from conftest import need

# Three axes: a log axis, a linear one and a list of uneven values.
THREE = {
    "model": {"n": 3},
    "axes": {
        "A_d": {"from": 1e-4, "to": 1e-3, "steps": 3, "scale": "log"},
        "lambda": {"from": -0.9, "to": -0.86, "steps": 4},
        "Omega_z": [0.0, 308.0, 1000.0],
    },
    "integration": {"transient_periods": 100, "measure_periods": 20, "seed": 3},
}


@pytest.fixture(scope="module")
def three():
    need("xarray")
    return gyroscan.scan(THREE, backend="cpu", progress=False)


def test_a_three_axis_scan_has_three_dimensions_with_the_axis_values(three):
    ds = three.to_xarray()
    assert list(ds["sync_error"].dims) == ["A_d", "lambda", "Omega_z"]
    assert dict(ds.sizes) == {"A_d": 3, "lambda": 4, "Omega_z": 3}
    np.testing.assert_allclose(ds["A_d"], [1e-4, 10 ** -3.5, 1e-3], rtol=1e-12)
    np.testing.assert_array_equal(ds["lambda"], [-0.9, -0.8866666666666667, -0.8733333333333333, -0.86])
    np.testing.assert_array_equal(ds["Omega_z"], [0.0, 308.0, 1000.0])
    assert ds["A_d"].attrs == {"units": "N", "scale": "log"}
    assert ds["Omega_z"].attrs["scale"] == "list"
    # Every cell is its row: row r of the table is cell (r // 12, r // 3 % 4, r % 3).
    df = three.to_pandas()
    for r in (0, 7, 35):
        cell = ds.isel(A_d=r // 12, **{"lambda": r // 3 % 4}, Omega_z=r % 3)
        assert float(cell["sync_error"]) == df["sync_error"][r]
        assert str(cell["class"].values) == df["class"][r]
        assert float(cell["lambda"]) == df["lambda"][r]
    assert ds.sel(Omega_z=308.0)["amp_x_1"].shape == (3, 4)


def test_axes_are_the_grids_in_its_order(three):
    axes = three.axes()
    assert [a["key"] for a in axes] == ["A_d", "lambda", "Omega_z"]
    assert [a["scale"] for a in axes] == ["log", "linear", "list"]
    assert axes[1]["unit"] == "N/m"


def test_a_refined_map_comes_as_its_points(tmp_path):
    need("xarray")
    grid = {"model": {"n": 3, "Omega_z": 308.0},
            "axes": {"A_d": {"from": 1e-4, "to": 2e-3, "steps": 3},
                     "lambda": {"from": -0.9, "to": -0.86, "steps": 3}},
            "integration": {"transient_periods": 300, "measure_periods": 20, "seed": 1},
            "refine": {"levels": 2, "on": "class"}}
    t = gyroscan.scan(grid, backend="cpu", progress=False)
    ds = t.to_xarray()
    assert list(ds["sync_error"].dims) == ["point"]
    assert ds.sizes["point"] == t.num_rows > 9        # it refined somewhere
    assert {"A_d", "lambda", "level", "i_A_d", "i_lambda"} <= set(ds.coords)
    assert int(ds["level"].max()) >= 1


def test_the_rows_go_into_pandas_and_polars_without_losing_a_value(three):
    pl = need("polars")
    df = three.to_pandas()
    p = pl.from_arrow(pa.table(three))
    assert p.shape == (36, three.table.num_columns)
    assert p["sync_error"].to_list() == df["sync_error"].to_list()
    assert p["class"].to_list() == df["class"].to_list()
    # Through the PyCapsule stream too (no pyarrow in between on polars' side).
    p2 = pl.DataFrame(three)
    assert p2.equals(p)


def test_duckdb_queries_the_rows_through_the_arrow_stream(three):
    duckdb = need("duckdb")
    counts = dict(duckdb.from_arrow(three).aggregate("class, count(*)", "class").fetchall())
    assert counts == three.to_pandas()["class"].value_counts().to_dict()
    assert sum(counts.values()) == 36
