"""gyroscan from Python: maps of where a ring of coupled vibratory gyroscopes synchronizes.

Each function mirrors a command of the ``gyroscan`` binary and runs its code in this process
(the GIL released), so the rows are the bytes the command line writes for the same grid, seed
and backend. A grid is a path to a TOML file, the TOML text itself, or a dict of the same
tables (``{"model": {...}, "axes": {...}, "integration": {...}}``).
"""

from __future__ import annotations

import json
import os
import pathlib
import tempfile
from typing import Any, Mapping, Optional, Sequence, Union

from ._gyroscan import GridError, GyroscanError
from ._gyroscan import run as _run
from ._gyroscan import toml_of_json as _toml_of_json

__all__ = ["GridError", "GyroscanError", "Scan", "scan", "command"]

Grid = Union[str, os.PathLike, Mapping[str, Any]]


def _grid_file(grid: Grid, tmp: pathlib.Path) -> pathlib.Path:
    """The grid as a file: a path as it is, TOML text or a dict written into ``tmp``."""
    if isinstance(grid, Mapping):
        path = tmp / "grid.toml"
        path.write_text(_toml_of_json(json.dumps(grid)))
        return path
    text = os.fspath(grid)
    if "\n" not in text and "=" not in text:
        path = pathlib.Path(text)
        if not path.is_file():
            raise GridError(f"grid file {text}: no such file")
        return path
    path = tmp / "grid.toml"
    path.write_text(text)
    return path


class Scan:
    """The rows of a scan as an Arrow table (``table``), with its manifest (``manifest``).

    It is read by ``pyarrow.table(s)``, ``polars.from_arrow(s)``, ``pandas`` (``s.to_pandas()``)
    and DuckDB through the Arrow PyCapsule interface (``__arrow_c_stream__``).
    """

    def __init__(self, table, manifest: dict):
        self.table = table
        self.manifest = manifest

    @property
    def num_rows(self) -> int:
        return self.table.num_rows

    @property
    def column_names(self) -> list:
        return self.table.column_names

    def to_pandas(self):
        return self.table.to_pandas()

    def __arrow_c_stream__(self, requested_schema=None):
        return self.table.__arrow_c_stream__(requested_schema)

    def __len__(self) -> int:
        return self.table.num_rows

    def __repr__(self) -> str:
        return f"gyroscan.Scan({self.table.num_rows} rows, {self.table.num_columns} columns)"


def command(*args: str) -> None:
    """Run ``gyroscan ARGS...`` as the command line would (its files written where it says)."""
    _run([str(a) for a in args])


def scan(
    grid: Grid,
    *,
    backend: str = "auto",
    threads: Optional[int] = None,
    where: Sequence[str] = (),
    out: Union[str, os.PathLike, None] = None,
    adapter: Optional[str] = None,
    precision: Optional[str] = None,
    chunk_points: Optional[int] = None,
) -> Scan:
    """Scan every point of ``grid``; the rows as a :class:`Scan` (an Arrow table).

    The options are ``gyroscan scan``'s, with its defaults: ``backend`` ("auto", "cpu" or
    "gpu"), ``threads`` (CPU threads; all cores by default), ``where`` ("KEY=VALUE" slices),
    ``adapter`` (a substring of a GPU adapter's name), ``precision`` ("f32" or "f64" on the
    GPU), ``chunk_points`` (points per chunk: a Ctrl-C stops at the next chunk boundary, with
    KeyboardInterrupt). ``out`` keeps the Parquet file (and its manifest beside it); without it they are
    written to a temporary directory and removed. Bad grids raise :class:`GridError` with the
    command line's message.
    """
    import pyarrow.parquet as pq

    with tempfile.TemporaryDirectory(prefix="gyroscan-") as d:
        tmp = pathlib.Path(d)
        path = _grid_file(grid, tmp)
        target = pathlib.Path(out) if out is not None else tmp / "scan.parquet"
        if target.suffix != ".parquet":
            raise GridError(f"out = {target}: a scan from Python writes Parquet; name a .parquet file")
        args = ["scan", "--grid", str(path), "--out", str(target), "--quiet", "--backend", backend]
        if threads is not None:
            args += ["--threads", str(threads)]
        for w in where:
            args += ["--where", w]
        if adapter is not None:
            args += ["--adapter", adapter]
        if precision is not None:
            args += ["--precision", precision]
        if chunk_points is not None:
            args += ["--chunk-points", str(chunk_points)]
        _run(args)
        table = pq.read_table(target)
        manifest = json.loads(target.with_suffix(".json").read_text())
        return Scan(table, manifest)
