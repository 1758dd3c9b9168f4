"""Type stubs of the compiled module under the package (python/src/lib.rs)."""

from typing import Any, Callable, Mapping, Optional, Sequence, Tuple

class GridError(ValueError):
    """A bad grid or bad arguments: the message names the key (and its line) and the fix, as
    the command line's exit code 2 does."""

class GyroscanError(RuntimeError):
    """A failure while running (a device error, an unwritable file): the command line's exit
    code 1."""

def run(
    args: Sequence[str],
    progress: Optional[Callable[[int, int], Any]] = None,
    grid_name: Optional[Tuple[str, str]] = None,
) -> None:
    """Run ``gyroscan ARGS...`` in this process, the GIL released while it runs."""

def toml_of_dict(grid: Mapping[str, Any]) -> str:
    """The TOML text of a grid given as a dict of the grid file's tables, in the dict's order."""

def grid_axes(text: str) -> str:
    """The axes of a grid's TOML text, as the JSON text of ``{"axes": [...], "refined": bool}``."""
