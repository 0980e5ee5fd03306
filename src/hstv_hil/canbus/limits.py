"""The limits a run's link verdict holds the ECU to (``hil --max-*``); apart from the link so
that the command line can list them without loading python-can."""

from __future__ import annotations

from dataclasses import dataclass

from hstv_hil.config import spec


@dataclass(frozen=True)
class LinkLimits:
    """What a run's verdict holds the ECU to; any figure over its limit fails the run with
    the reason (``hil --max-*``)."""

    link_loss_pct: float = spec(
        "%", ge=0, le=100, default=1.0, doc="ticks without an ECU command applied"
    )
    safe_mode_pct: float = spec(
        "%", ge=0, le=100, default=0.0, doc="ticks the ECU reported its sensor-timeout safe mode"
    )
    late_pct: float = spec(
        "%", ge=0, le=100, default=5.0, doc="ticks whose applied command was older than the best"
    )
    latency_ms: float = spec(
        "ms",
        gt=0,
        default=10.0,
        doc="p99 of the answer latency (set sent to its answer on the bus), ECU on its own clock",
    )
    excess_pct: float = spec(
        "%", ge=0, default=1.0, doc="further answers to a set already answered, per tick"
    )


def limit_flag(name: str) -> str:
    """The command-line flag of a LinkLimits field: link_loss_pct -> --max-link-loss."""
    return "--max-" + name.removesuffix("_pct").replace("_", "-")
