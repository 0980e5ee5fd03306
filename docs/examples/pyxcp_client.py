"""An XCP master written with pyxcp and pya2ldb alone (no hstv-hil code): connect to the
ECU over CAN, read a characteristic, run DAQ on the 10 ms step event, write a gain, and see
the change in the samples. docs/xcp.md walks through it; tests/xcp/test_remote.py runs it
against `hstv-hil ecu --sil` on `hstv-hil bus serve` while `hstv-hil hil` drives.

    python pyxcp_client.py hstv.a2l ws://127.0.0.1:PORT/TOKEN/ [out.json]
"""

from __future__ import annotations

import json
import logging
import struct
import sys
import threading
import time

import can
from pya2l import import_a2l, model
from pyxcp.config import create_application_from_config
from pyxcp.master import Master

MEASURE = [("k_req_1_m", "f"), ("steering_angle_deg", "f"), ("mode", "B")]
GAIN = "cfg.k_max_1_m"


class Daq:
    """pyxcp's frame policy: the DAQ frames decoded as they come (first ODT: the PID, a
    2-byte timestamp and k_req; the second: the steering angle and the mode)."""

    def __init__(self) -> None:
        self.samples: list[dict[str, float]] = []
        self.lock = threading.Lock()
        self.first: bytes | None = None

    def feed(self, category, counter, timestamp, payload) -> None:
        if not str(category).endswith("DAQ"):
            return
        if payload[0] == 0:
            self.first = bytes(payload)
        elif payload[0] == 1 and self.first is not None:
            (stamp,) = struct.unpack_from("<H", self.first, 1)
            (k_req,) = struct.unpack_from("<f", self.first, 3)
            steering, mode = struct.unpack_from("<fB", payload, 1)
            with self.lock:
                sample = {"event": stamp, "k_req_1_m": k_req, "mode": mode}
                self.samples.append({**sample, "steering_angle_deg": steering})
            self.first = None

    def finalize(self) -> None:
        pass

    def wait(self, condition, timeout_s: float = 60.0) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            with self.lock:
                if condition(self.samples):
                    return
            time.sleep(0.01)
        raise TimeoutError("the ECU sent too few DAQ samples (is a simulator driving it?)")


def main(a2l_path: str, url: str, out_path: str | None) -> None:
    db = import_a2l(a2l_path, progress_bar=False, loglevel="WARNING", force_overwrite=True)
    address = {m.name: m.ecu_address.address for m in db.query(model.Measurement).all()}
    gain_address = db.query(model.Characteristic).filter_by(name=GAIN).one().address
    app = create_application_from_config(
        {"Transport": {"CAN": {"can_id_master": 0x7F0, "can_id_slave": 0x7F1}}},
        log_level=logging.WARNING,
    )
    daq = Daq()
    bus = can.Bus(interface="remote", channel=url)  # python-can-remote: bus serve's URL
    with Master("can", config=app, policy=daq, transport_layer_interface=bus) as x:
        x.connect()
        x.getCommModeInfo()  # master block mode and its size: push() needs them
        x.setMta(gain_address)
        (gain,) = struct.unpack("<d", x.fetch(8))  # a characteristic
        (steps,) = struct.unpack("<I", x.shortUpload(4, address["steps"]))  # a measurement
        x.freeDaq()
        x.allocDaq(1)
        x.allocOdt(0, 2)
        x.allocOdtEntry(0, 0, 1)
        x.allocOdtEntry(0, 1, 2)
        x.setDaqPtr(0, 0, 0)
        x.writeDaq(0xFF, 4, 0, address["k_req_1_m"])
        x.setDaqPtr(0, 1, 0)
        x.writeDaq(0xFF, 4, 0, address["steering_angle_deg"])
        x.writeDaq(0xFF, 1, 0, address["mode"])
        x.setDaqListMode(0x10, 0, 0, 1, 0)  # timestamps, event 0 (the step), every step
        x.startStopDaqList(2, 0)  # select
        x.startStopSynch(1)  # start the selected
        print("DAQ running", flush=True)  # whoever drives the ECU may start now
        # a steady turn: 50 samples at 20 deg or more, the gain halved, 50 more
        daq.wait(lambda s: sum(x["steering_angle_deg"] > 19.9 for x in s) >= 50)
        written_after = len(daq.samples)
        x.push(gain_address, 0, struct.pack("<d", gain / 2))
        daq.wait(lambda s: sum(x["steering_angle_deg"] > 19.9 for x in s[written_after:]) >= 50)
        x.startStopSynch(0)
        x.setMta(gain_address)
        (gain_after,) = struct.unpack("<d", x.fetch(8))
        x.disconnect()
    result = {
        "gain_before": gain,
        "steps_at_connect": steps,
        "gain_after": gain_after,
        "written_after_sample": written_after,
        "samples": daq.samples,
        "hstv_hil_imported": "hstv_hil" in sys.modules,
    }
    text = json.dumps(result)
    if out_path:
        with open(out_path, "w") as f:
            f.write(text)
    else:
        print(text)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3] if len(sys.argv) > 3 else None)
