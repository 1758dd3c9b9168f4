"""docs/python.md's walk-through, run block after block as a notebook would run its cells."""

import re

from conftest import ROOT, need


def blocks(path):
    text = path.read_text()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_the_walk_through_runs_and_draws_its_pictures(tmp_path, monkeypatch, capsys):
    need("matplotlib")
    need("xarray")
    code = blocks(ROOT / "docs/python.md")
    assert len(code) >= 4
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    monkeypatch.chdir(tmp_path)
    ns = {}
    for i, block in enumerate(code):
        exec(compile(block, f"docs/python.md block {i + 1}", "exec"), ns)
    out = capsys.readouterr().out
    # The numbers the page prints in its comments are the ones it prints.
    for shown in ("gyroscan.Scan(2048 rows", "{'A_d': 32, 'lambda': 64, 'Omega_z': 1}",
                  "-0.88365\n", "10\n"):
        assert shown in out, (shown, out)
    for picture in ("adlambda.sync_error.png", "slice.png", "trace.png"):
        assert (tmp_path / picture).stat().st_size > 10_000, picture
    # The last split λ at A_d ≈ 1e-3 lies just below the λ_c that boundary located.
    assert -0.8845 < ns["split"].max() < -0.8830


def test_every_function_is_in_the_pages_table():
    import gyroscan

    page = (ROOT / "docs/python.md").read_text()
    for name in gyroscan.__all__:
        if name[0].islower():
            assert f"`{name}(" in page, name


def test_the_readmes_python_line_prints_2048():
    import shlex
    import subprocess
    import sys

    readme = (ROOT / "README.md").read_text()
    line = next(t for t in readme.splitlines() if t.startswith("python3 -c "))
    command, _, shown = line.partition("#")
    words = shlex.split(command)
    words[0] = sys.executable
    out = subprocess.run(words, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    assert out.strip() == shown.strip() == "2048"
