"""Where a sweep's rows came from: every file its cases read (with its text and digest) and
the code that ran them, stored with the dataset and compared on resume, so that a resume
never mixes rows of two vehicles, two controllers or two versions of the plant under one key.

The code is named by its git commit (and whether the work tree was dirty) where the package
runs from a checkout, and always by a digest of its own source files (the Python modules and
the C core): the digest decides "the code differs", the commit says which it was.
"""

from __future__ import annotations

import hashlib
import subprocess
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from hstv_hil import __version__
from hstv_hil.config import ConfigError, read_toml, resolve
from hstv_hil.fmu.controller import parse_link
from hstv_hil.sweep.cases import FIELDS

PACKAGE = Path(__file__).resolve().parents[1]
SOURCE_SUFFIXES = (".py", ".c", ".h", ".dbc")


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def case_files(case: dict[str, Any]) -> dict[str, Path]:
    """The config files one case reads, by role: the vehicle, the controller, the calibration
    they name, and the scenario, course or driver of its kind."""
    case = {**FIELDS.get(case.get("kind", ""), {}), **case}  # the kind's defaults first
    files = {
        "vehicle": resolve("vehicle", case["vehicle"]),
        "controller": resolve("controller", case["controller"]),
    }
    calibration = case.get("calibration") or case.get("controller.calibration")
    calibration = calibration or read_toml(files["controller"]).get("calibration")
    calibration = calibration or case.get("vehicle.calibration")
    calibration = calibration or read_toml(files["vehicle"]).get("calibration")
    if calibration and calibration != "derived":  # derived from the vehicle: no file
        files["calibration"] = resolve("calibration", str(calibration))
    for role, kind in (("scenario", "scenarios"), ("course", "courses"), ("driver", "drivers")):
        if case.get("kind") in ("scenario", "lap") and role in case:
            files[role] = resolve(kind, str(case[role]))
    fmu = parse_link(str(case.get("core", "")))
    if fmu is not None:  # an FMU controller, and its map
        files["fmu"] = fmu[0]
        if fmu[1] is not None:
            files["fmu_map"] = fmu[1]
    return files


def inputs(cases: Iterable[dict[str, Any]]) -> dict[str, dict[str, str]]:
    """Every file the cases read, once: ``role:path`` -> its path, digest and text."""
    out: dict[str, dict[str, str]] = {}
    for case in cases:
        for role, path in case_files(case).items():
            key = f"{role}:{path}"
            if key not in out:
                data = path.read_bytes()
                out[key] = {
                    "path": str(path),
                    "sha256": _sha256(data),
                    "text": "" if role == "fmu" else data.decode("utf-8", "replace"),  # a zip
                }
    return out


def code_state() -> dict[str, Any]:
    """The package's version, its source digest, and the git commit it runs from (None
    outside a checkout) with whether the work tree had changes."""
    digest = hashlib.sha256()
    for path in sorted(PACKAGE.rglob("*")):
        if path.suffix in SOURCE_SUFFIXES and "__pycache__" not in path.parts:
            digest.update(str(path.relative_to(PACKAGE)).encode())
            digest.update(path.read_bytes())
    commit, dirty = None, None
    try:
        git = ["git", "-C", str(PACKAGE)]
        commit = subprocess.run(
            [*git, "rev-parse", "HEAD"], capture_output=True, text=True, check=True, timeout=10
        ).stdout.strip()
        status = subprocess.run(
            [*git, "status", "--porcelain", "--", "."],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout
        dirty = bool(status.strip())
    except (OSError, subprocess.SubprocessError):
        pass  # not a checkout, or no git: the source digest still names the code
    return {"version": __version__, "source_sha256": digest.hexdigest(), "commit": commit,
            "dirty": dirty}  # fmt: skip


def check_resume(
    held: dict[str, Any], now_inputs: dict[str, dict[str, str]], now_code: dict[str, Any],
    allow_code_change: bool,
) -> str | None:  # fmt: skip
    """Refuse (ConfigError, one line naming the file or the code) when what a resumed sweep
    would run differs from what its rows were computed with; returns a note to record when
    the code differs and that is allowed."""
    before = held.get("inputs", {})
    for key, entry in sorted(now_inputs.items()):
        old = before.get(key)
        if old is not None and old["sha256"] != entry["sha256"]:
            raise ConfigError(
                f"{entry['path']} changed since this sweep began (sha256 {old['sha256'][:12]} -> "
                f"{entry['sha256'][:12]}): its rows would mix two versions of it under one key; "
                "restore the file, or choose another --out"
            )
    missing = sorted(set(now_inputs) - set(before)) if before else []
    if missing:
        raise ConfigError(
            f"{missing[0].split(':', 1)[1]}: read now but not when this sweep began: choose "
            "another --out"
        )
    old_code = held.get("code", {})
    if old_code and old_code.get("source_sha256") != now_code["source_sha256"]:
        what = (
            f"the code differs from the sweep's (commit {old_code.get('commit') or '?'}"
            f"{' dirty' if old_code.get('dirty') else ''} -> {now_code.get('commit') or '?'}"
            f"{' dirty' if now_code.get('dirty') else ''})"
        )
        if not allow_code_change:
            raise ConfigError(
                f"{what}: its rows would mix two versions of the plant; give "
                "--allow-code-change to go on anyway (recorded), or choose another --out"
            )
        return what
    return None
