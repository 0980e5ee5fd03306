"""The controller link a Session runs with: ``in-process``, ``virtual-ecu`` (the software ECU
on its own thread behind python-can's virtual bus: frames only), ``sil`` (the same with the C
ECU task, hstv_hil/firmware), or ``can`` (whatever ECU answers on a real bus: a TTC 580
behind a CAN-USB adapter, or ``hstv-hil ecu`` elsewhere)."""

from __future__ import annotations

import itertools
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import can

from hstv_hil.canbus.bus import BusConfig, open_bus
from hstv_hil.canbus.buslog import BusLog
from hstv_hil.canbus.inject import InjectRule
from hstv_hil.canbus.linkstats import ECU_TIMEOUT_CYCLES, LinkPolicy
from hstv_hil.canbus.nodes import CanLink, EcuLike, EcuNode, start_ecu_thread
from hstv_hil.config import ConfigError
from hstv_hil.control.controller import Controller
from hstv_hil.fmu.controller import FmuController, parse_link
from hstv_hil.realtime import LINKS
from hstv_hil.signals import CommandSource

_channel_numbers = itertools.count(1)


@dataclass
class Link:
    """An opened controller link; ``close()`` stops what it started."""

    source: CommandSource
    kind: str
    can_link: CanLink | None = None
    ecu: EcuLike | None = None
    bitrate: int = 500_000
    bus: BusConfig | None = None  # the bus the ECU is on (a software ECU's virtual channel)
    _closers: list[Callable[[], None]] = field(default_factory=list)

    def close(self) -> None:
        for closer in reversed(self._closers):
            closer()
        self._closers.clear()

    def stats(self) -> dict[str, dict[str, float | int | None]]:
        out: dict[str, dict[str, float | int | None]] = {}
        if self.can_link is not None:
            out["simulator"] = self.can_link.stats.summary(self.bitrate)
        if self.ecu is not None:
            out["software_ecu"] = self.ecu.stats.summary(self.bitrate)
        return out


def open_link(
    kind: str,
    controller: Controller,
    *,
    bus: BusConfig | None = None,
    lockstep: bool = True,
    inject: Sequence[InjectRule] = (),
    log: Path | None = None,
    ecu_timeout: bool = True,
    policy: LinkPolicy | None = None,
) -> Link:
    if kind == "in-process":
        if inject:
            raise ConfigError("fault injection acts on CAN frames: use a CAN link")
        return Link(source=controller, kind=kind)
    if (fmu := parse_link(kind)) is not None:  # an FMU in this process: no frames either
        if inject:
            raise ConfigError("fault injection acts on CAN frames: not with an FMU controller")
        source = FmuController(*fmu)
        return Link(source=source, kind=kind, _closers=[source.close])
    if kind not in LINKS:
        raise ConfigError(f"controller link {kind!r}: must be one of {', '.join(LINKS)}")
    closers: list[Callable[[], None]] = []
    ecu: EcuLike | None = None
    if kind in ("virtual-ecu", "sil"):
        channel = f"hstv-virtual-{next(_channel_numbers)}"
        ecu_bus = can.Bus(interface="virtual", channel=channel)
        # lock-step: the ECU's 10 ms periods (its sensor timeout) follow simulated time
        if kind == "sil":  # the C ECU task: frames decoded and answered in C
            from hstv_hil.firmware.sil import SilEcuNode

            ecu = SilEcuNode(
                ecu_bus,
                controller.config,
                controller.cal,
                timeout=ecu_timeout,
                simulated_clock=lockstep,
            )
        else:
            ecu = EcuNode(
                ecu_bus,
                controller,
                controller.config.law.is_turned,
                timeout_cycles=ECU_TIMEOUT_CYCLES if ecu_timeout else None,
                simulated_clock=lockstep,
            )
        thread = start_ecu_thread(ecu)

        def stop_ecu(node: EcuLike = ecu, th: threading.Thread = thread) -> None:
            node.stop()
            th.join()
            node.bus.shutdown()

        closers.append(stop_ecu)
        bus = BusConfig(interface="virtual", channel=channel)
    plant_bus = open_bus(bus or BusConfig())
    closers.append(plant_bus.shutdown)
    listener: BusLog | None = None
    if log is not None:
        listener = BusLog(log)  # .blf, .asc, .log: python-can's writers
        closers.append(listener.stop)
    link = CanLink(
        plant_bus,
        lockstep=lockstep,
        inject=inject,
        log=listener,
        policy=policy,
        ecu_clock=ecu.clock_tick if ecu is not None and lockstep else None,
        ecu_handled=ecu.handled if ecu is not None and lockstep else None,
    )
    return Link(
        source=link,
        kind=kind,
        can_link=link,
        ecu=ecu,
        bitrate=(bus or BusConfig()).bitrate,
        bus=bus or BusConfig(),
        _closers=closers,
    )
