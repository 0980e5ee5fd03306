"""What is generated for the C build, never edited by hand: the CAN codec (cantools' C source
generator on the shipped DBC) and the calibration header (from the TOML files the simulator
uses); and ``hstv-hil firmware export``, which writes the whole set for an ECU project."""

from __future__ import annotations

import shutil
from pathlib import Path

from cantools.database.can.c_source import generate

from hstv_hil.canbus.codec import load_database
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import ControllerConfig
from hstv_hil.firmware import a2l
from hstv_hil.firmware.cconfig import calibration_header

CODEC_HEADER, CODEC_SOURCE = "hstv_can.h", "hstv_can.c"
HAND_WRITTEN = (
    "hstv_controller.h",
    "hstv_controller.c",
    "hstv_task.h",
    "hstv_task.c",
    "hstv_xcp.h",
    "hstv_xcp.c",
)
SAMPLE_TASK = "hstv_ecu_main.c"
A2L_NAME = "hstv.a2l"


def codec_sources() -> dict[str, str]:
    """The DBC's pack / unpack / encode / decode functions (``hstv_*``), rounding to the
    nearest raw value (``use_round``) as the Python codec does; only exact ties differ (C
    rounds them away from zero, Python to even)."""
    header, source, _, _ = generate(
        load_database(), "hstv", CODEC_HEADER, CODEC_SOURCE, "hstv_can_fuzzer.c", use_round=True
    )
    return {CODEC_HEADER: header, CODEC_SOURCE: source}


_MAIN = """\
/* A sample 10 ms task for an ECU project (hstv-hil firmware export): replace the three
 * can_* / wait_* functions with the platform's own (on a TTC 580: the I/O driver's CAN
 * receive / transmit and the 10 ms cyclic task). Calibration and configuration come from
 * hstv_calibration.h, generated from the same TOML files the simulator uses. The image
 * hstv_ecu answers XCP on CAN (hstv_xcp.h): after linking, `hstv-hil firmware a2l hstv.a2l
 * --elf YOUR.elf` writes the A2L with this binary's addresses. */
#include "hstv_calibration.h"
#include "hstv_xcp.h"

/* platform: a received frame (1) or none (0); send one (11-bit identifier for XCP's); the
 * start of the next 10 ms slot */
extern int can_receive(uint32_t *id, uint8_t *data, size_t *len);
extern void can_send(uint32_t id, const uint8_t *data, size_t len);
extern void wait_next_10ms(void);

hstv_ecu_t hstv_ecu; /* global: the A2L's addresses are this symbol's (sizeof: docs/ecu.md) */

static void send_all(const hstv_can_frame_t *out, int n)
{
    int i;
    for (i = 0; i < n; i++) can_send(out[i].id, out[i].data, out[i].len);
}

int main(void)
{
    static hstv_can_frame_t out[HSTV_ECU_MAX_OUT];
    uint32_t id;
    uint8_t data[8];
    size_t len;
    hstv_ecu_init(&hstv_ecu, &HSTV_CALIBRATION, &HSTV_CONFIG, (uint32_t)(uintptr_t)&hstv_ecu);
    for (;;) {
        while (can_receive(&id, data, &len))
            send_all(out, hstv_ecu_rx(&hstv_ecu, id, data, len, out));
        send_all(out, hstv_ecu_10ms(&hstv_ecu, out));
        wait_next_10ms();
    }
}
"""


def export(directory: Path, config: ControllerConfig, cal: Calibration, source: str) -> list[Path]:
    """Write the core, the generated codec and calibration header, and the sample task."""
    from hstv_hil.firmware.build import source_dir

    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name in HAND_WRITTEN:
        shutil.copyfile(source_dir() / name, directory / name)
        written.append(directory / name)
    files = {**codec_sources(), "hstv_calibration.h": calibration_header(config, cal, source)}
    files[SAMPLE_TASK] = _MAIN
    for name, text in files.items():
        (directory / name).write_text(text)
        written.append(directory / name)
    a2l.write(directory / A2L_NAME, cal, source + " (SIL addresses: rewrite with --elf)")
    written.append(directory / A2L_NAME)
    return written
