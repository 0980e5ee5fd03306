"""The host build of the C core (``hstv-hil firmware build``): the sources compiled with the
strict flags an ECU project would use, then wrapped by cffi into a Python extension, cached
by the hash of the sources (``~/.cache/hstv-hil/firmware-<hash>``)."""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.resources
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from types import ModuleType
from typing import Any

from hstv_hil.config import ConfigError

CORE_SOURCES = ("hstv_controller.c", "hstv_task.c", "hstv_xcp.c")
CORE_HEADERS = ("hstv_controller.h", "hstv_task.h", "hstv_xcp.h")
HOST_SOURCE, HOST_HEADER = "hstv_host.c", "hstv_host.h"  # the SIL build's own, not the ECU's
STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-fPIC")
MODULE = "_hstv_firmware"

_INT_DEFINE = re.compile(r"#define \w+ (0x[0-9A-F]+|\d+)\s*(/\*.*\*/)?$")


def cdef() -> str:
    """The headers as cffi reads them: preprocessor lines out, integer constants kept."""
    lines = []
    for name in (*CORE_HEADERS, HOST_HEADER):
        for line in (source_dir() / name).read_text().splitlines():
            if not line.startswith("#") or _INT_DEFINE.match(line):
                lines.append(line)
    return "\n".join(lines)


def source_dir() -> Path:
    return Path(str(importlib.resources.files("hstv_hil.firmware").joinpath("c")))


def compiler() -> str:
    """The system C compiler, or a ConfigError saying what to install."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise ConfigError(
            "no C compiler found (cc / gcc, or $CC): install one (Debian/Ubuntu: "
            "`apt install build-essential`; Fedora: `dnf install gcc`; macOS: "
            "`xcode-select --install`) to build the firmware for SIL"
        )
    return cc


def _digest() -> str:
    from hstv_hil.canbus.codec import dbc_text

    h = hashlib.sha256(dbc_text().encode())
    for name in (*CORE_SOURCES, *CORE_HEADERS, HOST_SOURCE, HOST_HEADER):
        h.update((source_dir() / name).read_bytes())
    h.update(" ".join(STRICT_FLAGS).encode() + sys.version.encode())
    return h.hexdigest()[:16]


def build_dir() -> Path:
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return cache / "hstv-hil" / f"firmware-{_digest()}"


def compile_strict(out_dir: Path, cc: str, extra: tuple[str, ...] = ()) -> list[Path]:
    """The generated codec and each core source to an object file with STRICT_FLAGS (a
    warning fails the build), and ``extra`` flags (``-fstack-usage``: firmware/footprint)."""
    from hstv_hil.firmware.generate import CODEC_SOURCE, codec_sources

    for name, text in codec_sources().items():
        (out_dir / name).write_text(text)
    sources = [out_dir / CODEC_SOURCE, *(source_dir() / n for n in CORE_SOURCES)]
    objects = []
    for src in sources:
        obj = out_dir / (src.stem + ".o")
        cmd = [cc, *STRICT_FLAGS, *extra, "-I", str(source_dir()), "-I", str(out_dir), "-c"]
        cmd.append(str(src))
        done = subprocess.run([*cmd, "-o", str(obj)], capture_output=True, text=True)
        if done.returncode != 0:
            first = (done.stderr.strip().splitlines() or ["(no message)"])[0]
            raise ConfigError(f"{src.name}: the C build failed: {first}")
        objects.append(obj)
    return objects


_loaded: dict[Path, ModuleType] = {}


def load() -> Any:
    """The compiled library (``lib``, ``ffi``), built now if this version is not cached on
    disk, imported once per process."""
    out_dir = build_dir()
    if out_dir not in _loaded:
        found = sorted(out_dir.glob(f"{MODULE}*.so")) + sorted(out_dir.glob(f"{MODULE}*.pyd"))
        _loaded[out_dir] = _import(found[0] if found else _build(out_dir))
    return _loaded[out_dir]


def _build(out_dir: Path) -> Path:
    import cffi

    cc = compiler()  # the core's strict build; cffi's wrapper uses Python's own compiler setup
    out_dir.mkdir(parents=True, exist_ok=True)
    # a folder of this build's own: two processes building at once (test workers on a cold
    # cache) each link their own library, and each rename into place is whole
    work = Path(tempfile.mkdtemp(prefix="work-", dir=out_dir))
    objects = compile_strict(work, cc)
    ffi = cffi.FFI()
    ffi.cdef(cdef())
    ffi.set_source(
        MODULE,
        f'#include "hstv_xcp.h"\n#include "{HOST_HEADER}"\n'
        + (source_dir() / HOST_SOURCE).read_text(),
        include_dirs=[str(source_dir())],
        extra_objects=[str(o) for o in objects],
        libraries=["m"] if os.name == "posix" else [],
    )
    try:
        built = Path(ffi.compile(tmpdir=str(work), verbose=False))
    except Exception as exc:  # setuptools reports compiler trouble many ways
        raise ConfigError(f"the cffi wrapper did not build ({type(exc).__name__}: {exc})") from None
    target = out_dir / built.name
    built.replace(target)
    shutil.rmtree(work, ignore_errors=True)
    return target


def _import(path: Path) -> ModuleType:
    loader = importlib.machinery.ExtensionFileLoader(MODULE, str(path))
    spec = importlib.util.spec_from_file_location(MODULE, path, loader=loader)
    if spec is None:
        raise ConfigError(f"{path}: cannot load the firmware library")
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module
