"""The host build of the C core (``hstv-hil firmware build``): the sources compiled with the
strict flags an ECU project would use, then wrapped by cffi into a Python extension, cached
by the hash of the sources (``~/.cache/hstv-hil/firmware-<hash>``)."""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.resources
import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

from hstv_hil.config import ConfigError

CORE_SOURCES = ("hstv_controller.c", "hstv_task.c")
CORE_HEADERS = ("hstv_controller.h", "hstv_task.h")
STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-fPIC")
MODULE = "_hstv_firmware"

# The declarations cffi needs (hstv_controller.h without the preprocessor lines).
CDEF = """
typedef struct {
    double track_gauge_m, track_base_m, drive_wheel_radius_m, planetary_k, final_drive_ratio;
    int forward_gears;
    double forward_ratios[7];
    double reverse_ratio, pto_ratio, add_ratio, pump_displacement_cm3, motor_displacement_cm3;
    double pump_volumetric_efficiency, motor_volumetric_efficiency, slip_correction;
} hstv_calibration_t;
typedef struct {
    int law;
    double alpha_max_deg, dead_zone_deg, k_max_1_m, centre_to_lock_ratio;
    double lateral_accel_max_m_s2, hard_link_h_at_lock;
    double proportional_gain, integral_gain_1_s, integral_limit, h_rate_limit_per_s;
    double min_engine_rad_s;
    double pivot_speed_limit_m_s, pivot_yaw_rate_max_rad_s, emergency_h_at_lock;
    double wheel_speed_max_rad_s, engine_speed_max_rad_s;
    int debounce_ticks;
    double stuck_time_s, stuck_other_change_rad_s, implausible_margin, implausible_offset_rad_s;
    double implausible_time_s, recovery_time_s;
    int feedback_enabled;
    double fb_integral_gain_1_s, fb_min_speed_m_s, fb_min_curvature_1_m;
    double fb_adapt_tracking_tolerance, fb_correction_min, fb_correction_max;
} hstv_config_t;
typedef struct {
    double steering_angle_deg;
    int turn_in_place;
    int gear;
    double accelerator;
    double wheel_left_rad_s, wheel_right_rad_s, engine_rad_s, yaw_rate_rad_s;
    unsigned sensor_ok;
} hstv_measurements_t;
typedef struct {
    double pump_h;
    int gearbox_brake;
    int mode;
    int fault;
    double curvature_req_1_m;
} hstv_command_t;
typedef struct { ...; } hstv_controller_t;
void hstv_controller_init(hstv_controller_t *c, const hstv_calibration_t *cal,
                          const hstv_config_t *cfg);
hstv_command_t hstv_controller_step(hstv_controller_t *c, const hstv_measurements_t *m);
typedef struct { uint8_t data[8]; } hstv_frame_t;
typedef struct { ...; } hstv_task_t;
void hstv_task_init(hstv_task_t *t, const hstv_calibration_t *cal, const hstv_config_t *cfg);
int hstv_task_rx(hstv_task_t *t, uint32_t id, const uint8_t *data, size_t len, hstv_frame_t *out);
int hstv_task_10ms(hstv_task_t *t, hstv_frame_t *out);
"""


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
    for name in (*CORE_SOURCES, *CORE_HEADERS):
        h.update((source_dir() / name).read_bytes())
    h.update(CDEF.encode() + " ".join(STRICT_FLAGS).encode() + sys.version.encode())
    return h.hexdigest()[:16]


def build_dir() -> Path:
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return cache / "hstv-hil" / f"firmware-{_digest()}"


def compile_strict(out_dir: Path, cc: str) -> list[Path]:
    """The generated codec and each core source to an object file with STRICT_FLAGS (a
    warning fails the build)."""
    from hstv_hil.firmware.generate import CODEC_SOURCE, codec_sources

    for name, text in codec_sources().items():
        (out_dir / name).write_text(text)
    sources = [out_dir / CODEC_SOURCE, *(source_dir() / n for n in CORE_SOURCES)]
    objects = []
    for src in sources:
        obj = out_dir / (src.stem + ".o")
        cmd = [cc, *STRICT_FLAGS, "-I", str(source_dir()), "-I", str(out_dir), "-c", str(src)]
        done = subprocess.run([*cmd, "-o", str(obj)], capture_output=True, text=True)
        if done.returncode != 0:
            first = (done.stderr.strip().splitlines() or ["(no message)"])[0]
            raise ConfigError(f"{src.name}: the C build failed: {first}")
        objects.append(obj)
    return objects


def load() -> Any:
    """The compiled library (``lib``, ``ffi``), built now if this version is not cached."""
    out_dir = build_dir()
    found = sorted(out_dir.glob(f"{MODULE}*.so")) + sorted(out_dir.glob(f"{MODULE}*.pyd"))
    if not found:
        found = [_build(out_dir)]
    return _import(found[0])


def _build(out_dir: Path) -> Path:
    import cffi

    cc = compiler()  # the core's strict build; cffi's wrapper uses Python's own compiler setup
    out_dir.mkdir(parents=True, exist_ok=True)
    work = out_dir / "work"
    work.mkdir(exist_ok=True)
    objects = compile_strict(work, cc)
    ffi = cffi.FFI()
    ffi.cdef(CDEF)
    ffi.set_source(
        MODULE,
        '#include "hstv_task.h"',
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
    return target


def _import(path: Path) -> ModuleType:
    loader = importlib.machinery.ExtensionFileLoader(MODULE, str(path))
    spec = importlib.util.spec_from_file_location(MODULE, path, loader=loader)
    if spec is None:
        raise ConfigError(f"{path}: cannot load the firmware library")
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module
