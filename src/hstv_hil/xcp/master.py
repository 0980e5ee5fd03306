"""The XCP master of hstv-hil: pyxcp's ``Master`` on a python-can bus, addressed by an A2L.
Reads and writes a variable by name (a write of a multi-byte value goes in one master block,
which the ECU applies whole), and runs one DAQ list on the step event, decoded into samples
with their event count (unwrapped: a gap is a lost sample, a repeat a duplicate)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import can

from hstv_hil.config import ConfigError
from hstv_hil.xcp.a2l import Description, Variable

FIRST_ODT_BYTES, ODT_BYTES = 5, 7  # after the identifier: the first ODT also holds a timestamp
TIMESTAMP_MODULO = 1 << 16
#: the ECU's echo of the sensor set it stepped on: ties a sample to the simulator's tick
COUNTER_SIGNAL = "sensor_counter"


class XcpError(ConfigError):
    """An XCP request that failed, in one line."""


@dataclass
class DaqSamples:
    """Decoded DAQ samples: the step event's count (10 ms each) and one row per sample."""

    names: list[str]
    events: list[int] = field(default_factory=list)
    rows: list[tuple[float | int, ...]] = field(default_factory=list)
    lost: int = 0  # events with no sample (gaps in the count), or samples missing an ODT
    duplicated: int = 0

    def extend(self, more: DaqSamples) -> None:
        """The samples decoded after these."""
        self.events += more.events
        self.rows += more.rows
        self.lost += more.lost
        self.duplicated += more.duplicated

    def column(self, name: str) -> list[float | int]:
        i = self.names.index(name)
        return [r[i] for r in self.rows]


def pack_odts(variables: Sequence[Variable]) -> list[list[Variable]]:
    """First fit, largest first: the first ODT holds the timestamp, so 5 bytes; the others 7."""
    odts: list[list[Variable]] = [[]]
    free = [FIRST_ODT_BYTES]
    for v in sorted(variables, key=lambda v: -v.size):
        if v.size > ODT_BYTES:
            raise XcpError(f"{v.name}: {v.size} bytes, more than a DAQ entry holds ({ODT_BYTES})")
        for i, room in enumerate(free):
            if v.size <= room:
                odts[i].append(v)
                free[i] -= v.size
                break
        else:
            odts.append([v])
            free.append(ODT_BYTES - v.size)
    return odts


@dataclass(frozen=True)
class EcuInfo:
    id: str  # GET_ID's ASAM-MC2 name: the A2L's, without its extension
    max_cto: int
    max_dto: int
    master_block_mode: bool
    daq: bool


class _Collector:
    """pyxcp's frame policy: keeps the DAQ frames (its listener thread calls ``feed``)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.frames: list[bytes] = []
        self.xcp_master: Any = None

    def feed(self, category: Any, counter: int, timestamp: int, payload: bytes) -> None:
        if getattr(category, "name", str(category)).endswith("DAQ"):
            with self.lock:
                self.frames.append(bytes(payload))

    def take(self) -> list[bytes]:
        with self.lock:
            frames, self.frames = self.frames, []
        return frames

    def finalize(self) -> None:
        pass


class XcpMaster:
    """One XCP connection to the ECU the A2L describes, on ``bus`` (this master's own bus
    object: pyxcp sets its filters)."""

    def __init__(self, description: Description, bus: can.BusABC, timeout_s: float = 0.5) -> None:
        from pyxcp.config import create_application_from_config
        from pyxcp.master.master import Master

        self.description = description
        app = create_application_from_config(
            {
                "Transport": {
                    "CAN": {
                        "can_id_master": description.can_id_master,
                        "can_id_slave": description.can_id_slave,
                    }
                },
                "General": {"disable_error_handling": True, "connect_retries": 0},
            },
            log_level=logging.ERROR,
        )
        app.transport.timeout = timeout_s
        logging.getLogger("pyxcp").setLevel(logging.CRITICAL)  # its errors reach us as ours
        self._policy = _Collector()
        self._master = Master("can", config=app, policy=self._policy, transport_layer_interface=bus)
        self._bus = bus
        self._daq: list[list[Variable]] = []
        self._names: list[str] = []
        self._last_event: int | None = None
        self._partial: dict[int, bytes] = {}
        self._open = False

    def _call(self, what: str, fn: Any, *args: Any) -> Any:
        from pyxcp.types import XcpResponseError, XcpTimeoutError

        try:
            return fn(*args)
        except XcpTimeoutError:
            raise XcpError(
                f"XCP {what}: no answer within the timeout on 0x{self.description.can_id_master:X}"
                f"/0x{self.description.can_id_slave:X} (is the ECU there, with XCP?)"
            ) from None
        except XcpResponseError as exc:
            code = getattr(exc.args[0], "name", exc.args[0]) if exc.args else "?"
            raise XcpError(f"XCP {what}: the ECU refused ({code})") from None

    def connect(self) -> EcuInfo:
        """CONNECT, GET_COMM_MODE_INFO and GET_ID: what the ECU says of itself."""
        self._master.transport.connect()
        self._open = True
        connected = self._call("CONNECT", self._master.connect)
        mode = self._call("GET_COMM_MODE_INFO", self._master.getCommModeInfo)
        name = self._call("GET_ID", self._master.identifier, 1)
        return EcuInfo(
            str(name),
            int(connected.maxCto),
            int(connected.maxDto),
            bool(mode.commModeOptional.masterBlockMode),
            bool(connected.resource.daq),
        )

    def close(self) -> None:
        if not self._open:
            return
        self._open = False
        try:
            self._call("DISCONNECT", self._master.disconnect)
        except XcpError:
            pass  # closing anyway
        finally:
            self._master.close()

    def __enter__(self) -> XcpMaster:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- memory -------------------------------------------------------------------------
    def read(self, name: str) -> tuple[float | int, ...]:
        v = self.description.find(name)
        self._call("SET_MTA", self._master.setMta, v.address)
        return v.unpack(self._call(f"UPLOAD {name}", self._master.fetch, v.size))

    def write(self, name: str, values: Sequence[float | int]) -> None:
        """Write a characteristic; the ECU applies it whole before its next step."""
        v = self.description.find(name)
        if v.kind == "MEASUREMENT":
            raise XcpError(f"{name}: a measurement, not a characteristic: it cannot be written")
        if v.read_only:
            raise XcpError(f"{name}: READ_ONLY in {self.description.path.name}")
        self._call(f"DOWNLOAD {name}", self._master.push, v.address, 0, v.pack(tuple(values)))

    # -- DAQ ----------------------------------------------------------------------------
    def start_daq(self, names: Sequence[str], prescaler: int = 1) -> list[str]:
        """One DAQ list on the step event, every ``prescaler``-th step, timestamped; the
        names sampled (``sensor_counter`` added when the A2L has it)."""
        variables = [self.description.find(n) for n in dict.fromkeys(names)]
        if COUNTER_SIGNAL in self.description.measurements and COUNTER_SIGNAL not in names:
            variables.append(self.description.measurements[COUNTER_SIGNAL])
        odts = pack_odts(variables)
        m = self._master
        self._call("FREE_DAQ", m.freeDaq)
        self._call("ALLOC_DAQ", m.allocDaq, 1)
        self._call("ALLOC_ODT", m.allocOdt, 0, len(odts))
        for i, odt in enumerate(odts):
            self._call("ALLOC_ODT_ENTRY", m.allocOdtEntry, 0, i, len(odt))
        for i, odt in enumerate(odts):
            self._call("SET_DAQ_PTR", m.setDaqPtr, 0, i, 0)
            for v in odt:
                self._call(f"WRITE_DAQ {v.name}", m.writeDaq, 0xFF, v.size, 0, v.address)
        self._call("SET_DAQ_LIST_MODE", m.setDaqListMode, 0x10, 0, 0, prescaler, 0)
        self._call("START_STOP_DAQ_LIST", m.startStopDaqList, 2, 0)
        self._daq = odts
        self._names = [v.name for odt in odts for v in odt]
        self._last_event = None
        self._partial = {}
        self._policy.take()
        self._call("START_STOP_SYNCH", m.startStopSynch, 1)
        return self._names

    def stop_daq(self) -> None:
        self._call("START_STOP_SYNCH", self._master.startStopSynch, 0)

    def samples(self) -> DaqSamples:
        """The samples decoded from the DAQ frames that came since the last call."""
        out = DaqSamples(list(self._names))
        for frame in self._policy.take():
            self._decode(frame, out)
        return out

    def _decode(self, frame: bytes, out: DaqSamples) -> None:
        pid = frame[0]
        if pid >= len(self._daq):
            return
        if pid == 0:
            if self._partial:
                out.lost += 1  # the last sample never got all its ODTs
            self._partial = {0: frame[3:]}
            stamp = frame[1] | (frame[2] << 8)
            last = self._last_event
            event = stamp if last is None else last + ((stamp - last) % TIMESTAMP_MODULO)
            if last is not None and event == last:
                out.duplicated += 1
                self._partial = {}
                return
            if last is not None:
                out.lost += event - last - 1
            self._last_event = event
            self._event = event
        elif 0 in self._partial:
            self._partial[pid] = frame[1:]
        if len(self._partial) == len(self._daq):
            values: list[float | int] = []
            for i, odt in enumerate(self._daq):
                data, at = self._partial[i], 0
                for v in odt:
                    values.extend(v.unpack(data[at : at + v.size]))
                    at += v.size
            out.events.append(self._event)
            out.rows.append(tuple(values))
            self._partial = {}
