"""gyroscan from Python: maps of where a ring of coupled vibratory gyroscopes synchronizes.

Each function mirrors a command of the ``gyroscan`` binary, with its options as keyword
arguments and the same defaults, and runs the command's own code in this process with the
GIL released: the rows are the bytes the command line writes for the same grid, seed and
backend. A grid is a path to a TOML file, the TOML text itself, or a dict of the same tables
(``{"model": {...}, "axes": {...}, "integration": {...}}``).

Results are Arrow tables (:class:`Table`, :class:`Scan`): ``pyarrow.table(r)``,
``polars.from_arrow(r)``, ``pandas.DataFrame`` (``r.to_pandas()``) and DuckDB read them
through the Arrow PyCapsule interface; ``Scan.to_xarray()`` gives a lattice scan as an
``xarray.Dataset`` with one dimension per axis.

Bad input raises :class:`GridError` (a ``ValueError``) with the command line's message; a
failure while running (no GPU adapter for ``backend="gpu"``, a device error) raises
:class:`GyroscanError`; Ctrl-C stops a scan at its next chunk boundary and raises
``KeyboardInterrupt``, leaving only the resumable partial file. Units are SI (docs/model.md).
"""

from __future__ import annotations

import json
import os
import pathlib
import tempfile
import threading
from typing import Any, Dict, Iterable, Mapping, Optional, Sequence, Union

from ._gyroscan import GridError, GyroscanError
from ._gyroscan import grid_axes as _grid_axes
from ._gyroscan import run as _run
from ._gyroscan import toml_of_dict as _toml_of_dict

__all__ = [
    "GridError",
    "GyroscanError",
    "GyroscanWarning",
    "Table",
    "Scan",
    "Trace",
    "scan",
    "merge",
    "boundary",
    "continue_",
    "response",
    "equilibria",
    "trace",
    "validate",
    "bench",
    "command",
]

# As the binary does (src/main.rs): Mesa's device-select Vulkan layer, left on, prints
# "XDG_RUNTIME_DIR is invalid" at every adapter enumeration on a machine without a desktop.
if "MESA_VK_DEVICE_SELECT" not in os.environ and "NODEVICE_SELECT" not in os.environ:
    os.environ["NODEVICE_SELECT"] = "1"


class GyroscanWarning(UserWarning):
    """What the command line says on stderr as `gyroscan: warning:`: a device problem (a retry,
    the switch to the CPU), points that had not settled by the end of their transient."""


Grid = Union[str, os.PathLike, Mapping[str, Any]]
Path = Union[str, os.PathLike]
Where = Union[Mapping[str, float], Sequence[str]]


class _GridFile:
    """The grid as a file: a path as it is, TOML text or a dict written into ``tmp`` and named
    for messages and records ("(grid dict)", "(grid text)") instead of its temporary path, so
    that the same grid writes the same bytes run after run."""

    def __init__(self, grid: Grid, tmp: pathlib.Path):
        self.name = None
        if isinstance(grid, Mapping):
            self.path = tmp / "grid.toml"
            self.path.write_text(_toml_of_dict(grid))
            self.name = "(grid dict)"
            return
        text = os.fspath(grid)
        if isinstance(grid, os.PathLike) or ("\n" not in text and "=" not in text):
            self.path = pathlib.Path(text)
            if not self.path.is_file():
                raise GridError(f"grid file {text}: no such file; give a path, TOML text or a dict")
            return
        self.path = tmp / "grid.toml"
        self.path.write_text(text)
        self.name = "(grid text)"

    def __fspath__(self) -> str:
        return os.fspath(self.path)

    def named(self):
        return (os.fspath(self.path), self.name) if self.name is not None else None


def _read(path: pathlib.Path):
    """The table at ``path`` (Parquet or CSV, by its extension) as a pyarrow Table."""
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        return pq.read_table(path)
    import pyarrow.csv as pc

    # As the Parquet file holds them: "NaN" a float NaN, an empty cell null.
    options = pc.ConvertOptions(null_values=[""], strings_can_be_null=True)
    return pc.read_csv(path, convert_options=options)


def _record(path: pathlib.Path) -> dict:
    """The JSON record beside a table (its manifest or provenance); empty if there is none."""
    json_path = path.with_suffix(".json")
    return json.loads(json_path.read_text()) if json_path.is_file() else {}


def _target(out: Optional[Path], tmp: pathlib.Path, name: str) -> pathlib.Path:
    """Where a command writes its table: ``out``, or ``name`` (Parquet) in ``tmp``."""
    target = pathlib.Path(out) if out is not None else tmp / name
    if target.suffix not in (".csv", ".parquet"):
        raise GridError(f"out = {target}: name a .csv or .parquet file")
    return target


def _format(target: pathlib.Path) -> list:
    return ["--format", target.suffix[1:]]


def _device(backend, adapter, threads, precision) -> list:
    args = []
    if backend is not None:
        args += ["--backend", backend]
    if adapter is not None:
        args += ["--adapter", adapter]
    if threads is not None:
        args += ["--threads", str(threads)]
    if precision is not None:
        args += ["--precision", precision]
    return args


def _wheres(where: Optional[Where]) -> list:
    """``--where`` words of a dict ``{"lambda": -0.88}`` or of ``["lambda=-0.88", ...]``."""
    if where is None:
        return []
    if isinstance(where, Mapping):
        pairs = [f"{k}={_word(v)}" for k, v in where.items()]
    else:
        pairs = [str(p) for p in where]
    return [w for p in pairs for w in ("--where", p)]


def _word(v: Any) -> str:
    """A value as the command line takes it: a name as it is, a number in full (numpy's too)."""
    import numbers

    if isinstance(v, str):
        return v
    if isinstance(v, numbers.Integral):
        return repr(int(v))
    return repr(float(v))


class _Bar:
    """A tqdm bar of points done, fed by the engine's progress (none without tqdm)."""

    def __init__(self, show: bool, what: str):
        self.bar = None
        self.show = show
        self.what = what

    def __call__(self, done: int, total: int) -> None:
        if self.bar is None and self.show:
            try:
                from tqdm.auto import tqdm
            except ImportError:
                self.show = False
                return
            self.bar = tqdm(total=total, initial=done, unit="point", desc=self.what)
        if self.bar is not None:
            self.bar.total = total
            self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# The commands of one process share the engine's stop flag and progress counters: one at a time
# (a second thread's call waits for the first).
_ONE_AT_A_TIME = threading.Lock()


def _call(args: list, progress: bool = False, what: str = "gyroscan") -> None:
    """Run the command ``args``; a grid among them written by the package is named as such."""
    named = next((a.named() for a in args if isinstance(a, _GridFile)), None)
    words = [os.fspath(a) if isinstance(a, _GridFile) else str(a) for a in args]
    with _ONE_AT_A_TIME:
        bar = _Bar(progress, what)
        try:
            _run(words, bar if progress else None, named)
        finally:
            bar.close()


def _table(command: str, grid: Optional[Grid], out: Optional[Path], args: list,
           progress: bool = False, kind: Optional[type] = None) -> "Table":
    """Run a command that writes one table (``--out``, CSV or Parquet) and read it back as a
    ``kind`` (:class:`Table` by default), its JSON record beside it."""
    with tempfile.TemporaryDirectory(prefix="gyroscan-") as d:
        tmp = pathlib.Path(d)
        target = _target(out, tmp, f"{command}.parquet")
        words = [command]
        if grid is not None:
            words += ["--grid", _GridFile(grid, tmp)]
        _call([*words, "--out", target, *_format(target), *args], progress, command)
        return (kind or Table)(_read(target), _record(target), target if out is not None else None)


class Table:
    """The rows a command wrote, as an Arrow table (``table``), with the JSON record written
    beside them (``record``: the scan's manifest, or a command's provenance).

    ``pyarrow.table(t)``, ``polars.from_arrow(t)``, ``pandas.DataFrame`` (``t.to_pandas()``)
    and DuckDB read it through the Arrow PyCapsule interface (``__arrow_c_stream__``) without a
    copy. ``path`` is the file the rows were read from, where ``out`` kept it (None otherwise).
    """

    def __init__(self, table, record: dict, path: Optional[pathlib.Path] = None):
        self.table = table
        self.record = record
        self.path = path

    @property
    def num_rows(self) -> int:
        return self.table.num_rows

    @property
    def column_names(self) -> list:
        return self.table.column_names

    def column(self, name: str):
        """One column as a pyarrow ChunkedArray."""
        return self.table.column(name)

    def to_pandas(self):
        return self.table.to_pandas()

    def __arrow_c_stream__(self, requested_schema=None):
        return self.table.__arrow_c_stream__(requested_schema)

    def __len__(self) -> int:
        return self.table.num_rows

    def __repr__(self) -> str:
        kind = type(self).__name__
        return f"gyroscan.{kind}({self.table.num_rows} rows, {self.table.num_columns} columns)"


class Scan(Table):
    """The rows of a scan, one per grid point in grid order, with its manifest (``manifest``).

    ``to_xarray()`` lays them out on the grid's axes.
    """

    @property
    def manifest(self) -> dict:
        return self.record

    def _grid(self) -> dict:
        return json.loads(_grid_axes(self.manifest["grid_toml"]))

    def axes(self) -> list:
        """The grid's axes in grid order: dicts of ``key`` (the CSV column), ``unit``,
        ``scale`` ("linear", "log" or "list") and ``values``."""
        return self._grid()["axes"]

    def to_xarray(self):
        """The scan as an ``xarray.Dataset``.

        A lattice scan has one dimension per axis, in grid order, with the axis values as
        coordinates (log axes and lists of values kept as they are, the unit and scale in each
        coordinate's ``attrs``), and one variable per other column: ``ds["sync_error"].plot()``
        draws the heatmap over the last two axes, ``ds.sel(A_d=1e-3)`` is a slice. A refined
        map (``[refine]``) is not one lattice: its rows are the points it evaluated, each a
        corner of its cells, along one dimension ``point`` with the axis values, ``level`` and
        the ``i_KEY`` lattice indices as coordinates. A shard or a partial scan, whose rows are
        not the whole grid, raises ValueError.
        """
        import numpy as np
        import xarray as xr

        info = self._grid()
        axes = info["axes"]
        keys = [a["key"] for a in axes]
        columns = {name: self.table.column(name).to_numpy(zero_copy_only=False)
                   for name in self.table.column_names}
        attrs = {"gyroscan": self.manifest.get("gyroscan", ""),
                 "grid_toml": self.manifest["grid_toml"]}
        if info["refined"]:
            coords = {k: ("point", columns.pop(k)) for k in keys}
            for name in list(columns):
                if name == "level" or name.startswith("i_"):
                    coords[name] = ("point", columns.pop(name))
            data = {name: ("point", v) for name, v in columns.items()}
            ds = xr.Dataset(data, coords=coords, attrs=attrs)
        else:
            shape = [a["steps"] for a in axes]
            size = int(np.prod(shape)) if shape else 1
            if self.num_rows != size:
                raise ValueError(
                    f"to_xarray: {self.num_rows} rows, but the grid's axes make {size} points; "
                    "a shard or an unfinished scan is not a lattice: merge the shards first "
                    "(gyroscan.merge) or use the table")
            # Row-major, the last axis varying fastest: axis k's values are its column at
            # every stride_k-th row.
            coords = {}
            stride = size
            for a, steps in zip(axes, shape):
                stride //= steps
                coords[a["key"]] = xr.Variable(
                    a["key"], columns.pop(a["key"])[: stride * steps : stride],
                    attrs={"units": a["unit"], "scale": a["scale"]})
            data = {name: (keys, v.reshape(shape)) for name, v in columns.items()}
            ds = xr.Dataset(data, coords=coords, attrs=attrs)
        return ds


class Trace:
    """One point's trajectory (``samples``: time, x_j, y_j) and the amplitude spectrum of its
    summed sense output (``spectrum``), both Arrow tables, with the picture's path
    (``picture``) where one was asked for."""

    def __init__(self, samples, spectrum, picture: Optional[pathlib.Path]):
        self.samples = samples
        self.spectrum = spectrum
        self.picture = picture

    def __repr__(self) -> str:
        return (f"gyroscan.Trace({self.samples.num_rows} samples, "
                f"{self.spectrum.num_rows} spectral lines)")


def command(*args: Any) -> None:
    """Run ``gyroscan ARGS...`` as the command line would, its files written where it says
    (``gyroscan.command("plot", "map.csv", "--x", "lambda", "--y", "A_d")``)."""
    _call(list(args))


def scan(
    grid: Grid,
    *,
    out: Optional[Path] = None,
    backend: Optional[str] = None,
    adapter: Optional[str] = None,
    threads: Optional[int] = None,
    precision: Optional[str] = None,
    resume: bool = False,
    allow_mixed: bool = False,
    shard: Optional[str] = None,
    chunk_points: Optional[int] = None,
    force: bool = False,
    heatmap: Sequence[str] = (),
    where: Optional[Where] = None,
    png: bool = False,
    progress: bool = True,
) -> Scan:
    """Integrate one ring per point of ``grid``; its rows as a :class:`Scan`.

    ``gyroscan scan``'s options with its defaults: ``backend`` ("auto": the faster of the GPU
    and the CPU as measured here, the CPU without an adapter; "cpu"; "gpu": an error without
    an adapter; by default $GYROSCAN_BACKEND, else "auto", as on the command line), ``adapter`` (a substring of a GPU adapter's name), ``threads`` (CPU threads;
    all cores by default), ``precision`` ("f32" or "f64" on the GPU), ``resume`` (finish the
    unfinished scan into the same ``out``, keeping its rows), ``allow_mixed``, ``shard``
    ("I/N": part I of N; join with :func:`merge`), ``chunk_points`` (points per chunk written
    to disk: a Ctrl-C stops at the next chunk boundary), ``force`` (run a grid estimated at
    more than a day of work), ``heatmap`` (columns written as matrix CSVs over the first two
    axes), ``where`` (``{"Omega_z": 308}``: the value held in those matrices and the picture),
    ``png`` (the class map of a two-axis grid); the last three write beside ``out``.

    ``out`` keeps the table (``.csv`` or ``.parquet``, by its extension) and its manifest
    (``.json``) beside it, the bytes ``gyroscan scan --out`` writes; without it they are
    written to a temporary directory and removed. ``progress`` shows a tqdm bar of points
    (when tqdm is installed). A bad grid raises :class:`GridError` with the command line's
    message.
    """
    if (heatmap or png) and out is None:
        raise GridError("heatmap and png write files beside the table: give out= as well")
    args = ["--quiet", *_device(backend, adapter, threads, precision)]
    if resume:
        args.append("--resume")
    if allow_mixed:
        args.append("--allow-mixed")
    if shard is not None:
        args += ["--shard", shard]
    if chunk_points is not None:
        args += ["--chunk-points", chunk_points]
    if force:
        args.append("--force")
    for z in heatmap:
        args += ["--heatmap", z]
    args += _wheres(where)
    if png:
        args.append("--png")
    result = _table("scan", grid, out, args, progress, Scan)
    _warn(result.manifest)
    return result


def _warn(manifest: dict) -> None:
    """A scan's warnings, which the command line prints on stderr, as Python warnings."""
    import warnings

    # The device problems, and the settle warning the command line's summary says.
    for w in [*manifest.get("warnings", []), manifest.get("settle_warning")]:
        if w:
            warnings.warn(w, GyroscanWarning, stacklevel=3)


def merge(shards: Iterable[Path], out: Path) -> Scan:
    """Join the tables of ``scan(shard="I/N")`` runs (each with its manifest beside it, in any
    order) into the table of the whole grid at ``out`` (.csv or .parquet), as
    ``gyroscan merge`` does: the bytes of the unsharded scan."""
    target = pathlib.Path(out)
    _target(target, target.parent, target.name)
    _call(["merge", *shards, "--out", target, *_format(target), "--quiet"])
    return Scan(_read(target), _record(target), target)


def boundary(
    grid: Grid,
    along: str = "lambda",
    *,
    out: Optional[Path] = None,
    backend: Optional[str] = None,
    adapter: Optional[str] = None,
    threads: Optional[int] = None,
    precision: Optional[str] = None,
) -> Table:
    """The critical value of ``along`` (λ_c by default) where the synchronized state loses its
    stability, for every combination of the grid's other axes: ``gyroscan boundary``. The
    grid's ``along`` axis brackets the search. Columns as docs/boundary.md says."""
    args = ["--along", along, "--quiet", *_device(backend, adapter, threads, precision)]
    return _table("boundary", grid, out, args)


def continue_(
    grid: Grid,
    along: str,
    *,
    locus: Optional[str] = None,
    out: Optional[Path] = None,
    max_points: int = 2000,
    max_branches: int = 16,
    png: bool = False,
    backend: Optional[str] = None,
    adapter: Optional[str] = None,
    threads: Optional[int] = None,
    precision: Optional[str] = None,
) -> Table:
    """The branches of periodic orbits along ``along``, stable or not, with their stability
    and special points: ``gyroscan continue``. With ``locus="A_d"`` the curve of each branch
    point across that axis instead (laid out as a :func:`boundary` table). ``png`` draws the
    bifurcation diagram beside ``out``. Columns as docs/continue.md says."""
    args = ["--along", along, "--max-points", max_points, "--max-branches", max_branches]
    if locus is not None:
        args += ["--locus", locus]
    if png:
        if out is None:
            raise GridError("png writes the diagram beside the table: give out= as well")
        args.append("--png")
    args += ["--quiet", *_device(backend, adapter, threads, precision)]
    return _table("continue", grid, out, args)


def response(
    grid: Grid,
    *,
    sweeps: bool = False,
    out: Optional[Path] = None,
    backend: Optional[str] = None,
    adapter: Optional[str] = None,
    threads: Optional[int] = None,
    precision: Optional[str] = None,
) -> Table:
    """The frequency response of one gyroscope along the grid's ``drive_frequency`` axis
    (rad/s): every branch of the averaged equations with its stability and saddle-nodes, and
    with ``sweeps`` the simulated up- and down-sweeps: ``gyroscan response``."""
    args = ["--sweeps"] if sweeps else []
    args += ["--quiet", *_device(backend, adapter, threads, precision)]
    return _table("response", grid, out, args)


def equilibria(
    n: int = 3,
    *,
    stiffness: float = 2.6494,
    cubic: float = 2.933,
    lambda_: float = -0.883,
    out: Optional[Path] = None,
) -> Table:
    """Every mean-value equilibrium of the ring (eq. B2a) with its stability, for ring size
    ``n``, κ = ``stiffness`` (N/m), μ = ``cubic`` (N/m³) and λ = ``lambda_`` (N/m), Table I's
    values by default: ``gyroscan equilibria``."""
    args = ["--n", n, "--stiffness", _word(float(stiffness)), "--cubic", _word(float(cubic)),
            "--lambda", _word(float(lambda_))]
    return _table("equilibria", None, out, args)


def trace(
    grid: Grid,
    *,
    point: Optional[int] = None,
    where: Optional[Where] = None,
    periods: Optional[int] = None,
    out: Optional[Path] = None,
    picture: Optional[Path] = None,
) -> Trace:
    """One point's trajectory on the CPU reference, from the same seeded start as its scan
    row: ``gyroscan trace``. The point is its row number (``point``) or the value of every
    swept axis (``where={"lambda": -0.88, "A_d": 1e-3}``, each the nearest grid value);
    ``periods`` drive periods are recorded, the last of the measurement window (10 by
    default). ``out`` keeps the samples' CSV (the spectrum beside it); ``picture`` draws the
    waveforms (.png, .svg or .pdf)."""
    with tempfile.TemporaryDirectory(prefix="gyroscan-") as d:
        tmp = pathlib.Path(d)
        path = _GridFile(grid, tmp)
        target = pathlib.Path(out) if out is not None else tmp / "trace.csv"
        if target.suffix != ".csv":
            raise GridError(f"out = {target}: a trace is written as CSV; name a .csv file")
        shown = pathlib.Path(picture) if picture is not None else tmp / "trace.png"
        args = ["trace", "--grid", path, "--out", target, "--picture", shown, "--quiet"]
        if point is not None:
            args += ["--point", point]
        args += _wheres(where)
        if periods is not None:
            args += ["--periods", periods]
        _call(args)
        spectrum = target.with_name(target.stem + ".spectrum.csv")
        return Trace(_read(target), _read(spectrum), shown if picture is not None else None)


def validate(
    grid: Optional[Grid] = None,
    *,
    sample: Optional[int] = None,
    adapter: Optional[str] = None,
    threads: Optional[int] = None,
    precision: Optional[str] = None,
) -> Dict[str, Any]:
    """Grid points (``sample`` of them, all by default up to 4096) on the GPU and on the CPU
    reference, compared: ``gyroscan validate``. The report as a dict: the largest deviations
    (``amplitude``, ``phase``, ``means_rms``, ``floquet``), the ``tolerances``, the points that
    differ, and ``passed`` (False where the command line exits 1). Without ``grid``, the
    embedded example map. No GPU adapter raises :class:`GyroscanError`."""
    with tempfile.TemporaryDirectory(prefix="gyroscan-") as d:
        tmp = pathlib.Path(d)
        report = tmp / "validate.json"
        args = ["validate", "--out", report]
        if grid is not None:
            args += ["--grid", _GridFile(grid, tmp)]
        if sample is not None:
            args += ["--sample", sample]
        args += _device(None, adapter, threads, precision)
        try:
            _call(args)
        except GyroscanError:
            # A FAIL writes its report (passed = false) before the error; other failures none.
            if not report.is_file() or json.loads(report.read_text())["passed"]:
                raise
        return json.loads(report.read_text())


def bench(
    *,
    rings: int = 4096,
    periods: int = 100,
    n: Sequence[int] = (3, 8),
    adapter: Optional[str] = None,
    threads: Optional[int] = None,
    precision: Optional[str] = None,
    cpu: bool = True,
    in_flight: int = 2,
) -> Dict[str, Any]:
    """Ring-steps per second of every backend here on the fixed workload (``rings`` rings ×
    ``periods`` periods × 64 steps for each ring size in ``n``): ``gyroscan bench --json``,
    as a dict (``runs``: one per backend and N, ``not_benchmarked``: why a backend was not).
    ``cpu=False`` skips the CPU backend."""
    with tempfile.TemporaryDirectory(prefix="gyroscan-") as d:
        report = pathlib.Path(d) / "bench.json"
        args = ["bench", "--rings", rings, "--periods", periods, "--out", report,
                "--in-flight", in_flight]
        for k in n:
            args += ["--n", k]
        if not cpu:
            args.append("--no-cpu")
        args += _device(None, adapter, threads, precision)
        _call(args)
        return json.loads(report.read_text())
