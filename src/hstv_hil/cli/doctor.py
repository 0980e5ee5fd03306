"""``hstv-hil doctor``: what this machine has for each use, one line each with the fix. The
facts come from the layers that use them (the Qt platform from gui/platform, the CAN
backends from canbus/backends, the compiler from firmware/build, the kernel cache from
model); this module only asks and words. Exit 1 when something the README's first command
needs is missing (Python, the required packages, a writable kernel cache)."""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import sys
import tempfile
import tomllib
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

from packaging.requirements import Requirement

MIN_PYTHON = (3, 11)


@dataclass(frozen=True)
class Finding:
    area: str  # python, package, cache, window, joystick, can, compiler, sweeps
    name: str
    ok: bool
    detail: str
    fix: str = ""
    needed: bool = False  # the README's first command needs it: missing -> exit 1


def _python() -> Finding:
    v = sys.version_info
    ok = (v.major, v.minor) >= MIN_PYTHON
    return Finding(
        "python",
        "python",
        ok,
        f"{v.major}.{v.minor}.{v.micro} ({sys.executable})",
        "" if ok else "Python 3.11 or newer (python.org, pyenv, or the distribution's python3.11)",
        needed=True,
    )


def _requirements() -> list[tuple[Requirement, str | None]]:
    """hstv-hil's requirements with the extra each belongs to (None: always): from the
    checkout's pyproject.toml where there is one (an editable install's metadata keeps the
    requirements of the day it was installed), else from the installed metadata."""
    pyproject = Path(__file__).resolve().parents[3] / "pyproject.toml"
    if pyproject.exists():
        project = tomllib.loads(pyproject.read_text())["project"]
        extras = project.get("optional-dependencies", {})
        return [(Requirement(t), None) for t in project["dependencies"]] + [
            (Requirement(t), extra) for extra in extras for t in extras[extra]
        ]
    out = []
    for text in importlib.metadata.requires("hstv-hil") or ():
        req = Requirement(text)
        extra = None
        if req.marker is not None:
            extra = next(
                (e for e in ("gui", "joystick", "test") if req.marker.evaluate({"extra": e})), None
            )
        out.append((req, extra))
    return out


def _packages() -> list[Finding]:
    findings = []
    for req, extra in _requirements():
        if extra == "test":
            continue
        area = "package" if extra is None else f"package [{extra}]"
        try:
            version = importlib.metadata.version(req.name)
        except importlib.metadata.PackageNotFoundError:
            findings.append(
                Finding(area, req.name, False, "not installed", _pip(req, extra), extra is None)
            )
            continue
        ok = req.specifier.contains(version, prereleases=True)
        detail = f"{version}" + ("" if ok else f" (wants {req.specifier})")
        findings.append(
            Finding(area, req.name, ok, detail, "" if ok else _pip(req, extra), extra is None)
        )
    return findings


def _pip(req: Requirement, extra: str | None) -> str:
    return f"pip install -e '.[{extra}]'" if extra else f"pip install '{req.name}{req.specifier}'"


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path):
            return True
    except OSError:
        return False


def _kernel_cache() -> Finding:
    from hstv_hil.model import kernel_cache_dir

    folder = Path(kernel_cache_dir())
    if not _writable(folder):
        return Finding(
            "cache",
            "numba kernels",
            False,
            f"{folder} not writable: every run would compile the kernels again (~20 s)",
            "set NUMBA_CACHE_DIR to a writable folder, or fix the permissions",
            needed=True,
        )
    compiled = len(list(folder.rglob("*.nbi")))
    state = f"{compiled} kernels compiled" if compiled else "empty: the first run compiles (~20 s)"
    return Finding("cache", "numba kernels", True, f"{folder} ({state})")


def _window() -> Finding:
    from hstv_hil.gui.platform import qt_platform

    qt = qt_platform()
    if qt.can_open_window:
        return Finding("window", f"Qt {qt.platform}", True, qt.detail)
    fallback = "; `hstv-hil gui` runs headless instead (a folder hstv-run-<time>/)"
    return Finding("window", f"Qt {qt.platform or '-'}", False, qt.detail + fallback, qt.fix)


def _joystick() -> Finding:
    try:
        with warnings.catch_warnings():  # pysdl2-dll says which SDL2 it loads
            warnings.simplefilter("ignore")
            import sdl2  # noqa: F401  # pysdl2 loads the SDL2 library at import
    except ImportError as exc:
        return Finding(
            "joystick",
            "SDL2",
            False,
            f"not available ({exc})",
            "pip install -e '.[joystick]' (pysdl2 + pysdl2-dll) for steering wheels and pads",
        )
    return Finding("joystick", "SDL2", True, "pysdl2 loads SDL2")


def _can() -> list[Finding]:
    from hstv_hil.canbus.backends import backend_facts

    return [Finding("can", f.interface, f.ok, f.detail, f.fix) for f in backend_facts()]


def _compiler() -> Finding:
    from hstv_hil.config import ConfigError
    from hstv_hil.firmware.build import compiler

    try:
        cc = compiler()
    except ConfigError as exc:
        return Finding("compiler", "C compiler", False, "none found", str(exc))
    return Finding("compiler", "C compiler", True, f"{cc} (--controller sil, firmware build)")


def _sweeps() -> Finding:
    try:
        import dask.distributed  # noqa: F401
    except ImportError as exc:
        return Finding(
            "sweeps", "dask.distributed", False, str(exc), "pip install 'dask[distributed]'"
        )
    return Finding("sweeps", "dask.distributed", True, importlib.metadata.version("distributed"))


def findings() -> list[Finding]:
    return [
        _python(),
        *_packages(),
        _kernel_cache(),
        _window(),
        _joystick(),
        *_can(),
        _compiler(),
        _sweeps(),
    ]


def cmd_doctor(args: argparse.Namespace) -> int:
    found = findings()
    blocking = [f for f in found if f.needed and not f.ok]
    if args.json:
        print(json.dumps({"ok": not blocking, "findings": [asdict(f) for f in found]}, indent=1))
    else:
        for f in found:
            mark = "ok  " if f.ok else ("FAIL" if f.needed else "--  ")
            print(f"{mark} {f.area:18s} {f.name:22s} {f.detail}")
            if f.fix:
                print(f"     {'':18s} {'':22s} fix: {f.fix}")
        names = ", ".join(f.name for f in blocking)
        verdict = f"FAIL: {names} (every command needs it)" if blocking else "ok: hstv-hil runs"
        print(f"\n{verdict}; '--': what only some uses need (window, CAN adapters, SIL, sweeps)")
    return 1 if blocking else 0
