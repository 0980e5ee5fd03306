"""ruff, mypy and the import-linter layer contract run as part of the suite."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(*cmd: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("args", [("check", "src", "tests"), ("format", "--check", "src", "tests")])
def test_ruff(args: tuple[str, ...]) -> None:
    res = _run(sys.executable, "-m", "ruff", *args)
    assert res.returncode == 0, res.stdout + res.stderr


def test_mypy() -> None:
    res = _run(sys.executable, "-m", "mypy")
    assert res.returncode == 0, res.stdout + res.stderr


def test_import_layers() -> None:
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    assert exe is not None, "import-linter is not installed (pip install -e '.[test]')"
    res = _run(exe, "--no-cache")  # a stale cache once hid a broken contract here
    assert res.returncode == 0, res.stdout + res.stderr
