"""What a recording says about the run that made it: versions and the full configuration."""

from __future__ import annotations

import dataclasses
import datetime
import importlib.metadata
import json
import platform
from typing import Any

from hstv_hil import __version__


def _json(obj: Any) -> str:
    return json.dumps(dataclasses.asdict(obj), sort_keys=True)


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def run_metadata(description: str, configs: dict[str, Any], **extra: str) -> dict[str, str]:
    """Versions, start time, and each config dataclass as JSON (one item per config)."""
    meta = {
        "description": description,
        "version": __version__,
        "started_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "numba": _version("numba"),
        "numpy": _version("numpy"),
        "platform": platform.platform(),
    }
    meta.update(extra)
    meta.update({name: _json(cfg) for name, cfg in configs.items()})
    return meta
