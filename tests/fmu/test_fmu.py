"""FMU controllers: the C core exported as an FMI 2.0 FMU (valid for fmpy, simulated by fmpy
alone against the law's formula), the same FMU in the loop bit for bit the SIL controller on
every steerable scenario and with the acceptance suite's verdicts, an FMU from another
exporter (pythonfmu) driven through a map, and what does not fit or fails: one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hstv_hil.cli import main
from hstv_hil.closedloop import controller_on, run_scenario
from hstv_hil.config import ConfigError
from hstv_hil.firmware.build import compiler
from hstv_hil.fmu.controller import FmuController, FmuError
from hstv_hil.model.params import load_vehicle
from hstv_hil.scenarios.timetable import load_scenario
from hstv_hil.signals import Command, Measurements, Mode
from tests.firmware.test_back_to_back import assert_identical, steerable

fmpy = pytest.importorskip("fmpy")
try:
    compiler()
    from hstv_hil.firmware.sil import SilController
except Exception as exc:
    pytest.skip(f"skipped: no C compiler / firmware build ({exc})", allow_module_level=True)

LAW = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class SimpleLaw(Fmi2Slave):
    """h = gain * alpha / alpha_lock, held in [-1, 1]: a law written for the test."""

    author = "hstv-hil tests"
    description = "the pump from the steering-wheel angle alone"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.alpha, self.h, self.gain, self.alpha_lock = 0.0, 0.0, 0.6, 60.0
        self.fail_after = 1e9  # a test's way to make a step fail
        self.register_variable(Real("alpha", causality=Fmi2Causality.input))
        self.register_variable(Real("h", causality=Fmi2Causality.output))
        for name in ("gain", "alpha_lock", "fail_after"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))

    def do_step(self, current_time, step_size):
        if self.alpha != self.alpha or current_time >= self.fail_after:  # refuse the step
            return False
        self.h = max(-1.0, min(1.0, self.gain * self.alpha / self.alpha_lock))
        return True
'''
MAP = """
[inputs]
steering_angle_deg = { variable = "alpha", unit = "deg" }
[outputs]
pump_h = "h"
[parameters]
gain = 0.5
"""


@pytest.fixture(scope="module")
def ours(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Our FMU for each vehicle (its calibration inside): FMI 2.0, and FMI 3.0 as
    ``<vehicle>-fmi3``."""
    out = {}
    for vehicle in ("hstv-18t", "hstv-32t"):
        for fmi in ("2", "3"):
            key = vehicle if fmi == "2" else f"{vehicle}-fmi3"
            path = tmp_path_factory.mktemp("fmu") / f"{key}.fmu"
            argv = ["firmware", "fmu", str(path), "--vehicle", vehicle, "--fmi", fmi]
            assert main(argv) == 0
            out[key] = path
    return out


@pytest.fixture(scope="module")
def simple_law(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from pythonfmu.builder import FmuBuilder

    folder = tmp_path_factory.mktemp("pythonfmu")
    script = folder / "simple_law.py"
    script.write_text(LAW)
    FmuBuilder.build_FMU(script, dest=folder)
    return folder / "SimpleLaw.fmu"


@pytest.mark.parametrize("key", ["hstv-18t", "hstv-18t-fmi3"])
def test_our_fmu_is_valid_and_fmpy_alone_simulates_the_law(ours: dict[str, Path], key: str) -> None:
    from fmpy import simulate_fmu
    from fmpy.validation import validate_fmu

    path = ours[key]
    assert validate_fmu(str(path)) == []
    inputs = {"gear": 3, "accelerator": 0.5, "wheel_left_rad_s": 20.0, "wheel_right_rad_s": 20.0,
              "engine_rad_s": 200.0, "steering_angle_deg": 30.0}  # fmt: skip
    result = simulate_fmu(str(path), stop_time=0.5, output_interval=0.01,
                          start_values={**inputs, "cfg.k_max_1_m": 0.05},
                          output=["curvature_req_1_m", "mode", "pump_h"])  # fmt: skip
    config, _ = controller_on(load_vehicle("hstv-18t"), "paper")
    law = config.law
    u = (30.0 - law.dead_zone_deg) / (law.alpha_max_deg - law.dead_zone_deg)
    assert result["curvature_req_1_m"][-1] == pytest.approx(0.05 * u, rel=1e-12)  # Eq. 12
    assert result["mode"][-1] == int(Mode.TRN_DEFAULT)
    h = result["pump_h"]
    assert np.all(np.diff(h) <= config.speed_loop.h_rate_limit_per_s * 0.01 + 1e-12)


@pytest.mark.parametrize(("vehicle", "fmi"), [("hstv-18t", 2), ("hstv-32t", 3)])
def test_in_the_loop_it_is_bit_identical_to_sil_on_every_steerable_scenario(
    vehicle: str, fmi: int, ours: dict[str, Path]
) -> None:
    v = load_vehicle(vehicle)
    config, cal = controller_on(v, "paper")
    path = ours[vehicle if fmi == 2 else f"{vehicle}-fmi3"]
    for scenario in steerable():
        both = Both(FmuController(path), SilController(config, cal))
        try:
            run_scenario(v, both, load_scenario(scenario))
        finally:
            both.fmu.close()
        assert_identical(both.pairs)


class Both:
    """The FMU in the loop, the SIL controller fed the same inputs: (sil, fmu) commands."""

    def __init__(self, fmu: FmuController, sil: SilController) -> None:
        self.fmu, self.sil = fmu, sil
        self.pairs: list[tuple[Command, Command]] = []

    def reset(self) -> None:
        self.fmu.reset()
        self.sil.reset()

    def step(self, m: Measurements, t: float) -> Command:
        a, b = self.fmu.step(m, t), self.sil.step(m, t)
        self.pairs.append((b, a))
        return a


def test_the_acceptance_suite_gives_the_verdicts_of_sil_where_it_can_run(
    ours: dict[str, Path],
) -> None:
    """Every case sil passes, the FMU passes, but those that need CAN frames or XCP: an FMU
    in this process has neither (skipped, as on in-process). Its commands are bit for bit
    the in-process controller's on every case (sil's own go through the DBC's rounding)."""
    from hstv_hil.verify.acceptance.runner import LinkSetup, run_suite
    from hstv_hil.verify.acceptance.suite import load_suite

    suite, _ = load_suite("ecu-acceptance")
    v = load_vehicle("hstv-18t")
    config, cal = controller_on(v, "paper")
    fmu = run_suite(suite.case, v, config, cal, LinkSetup(f"fmu:{ours['hstv-18t']}"), keep=True)
    sil = run_suite(suite.case, v, config, cal, LinkSetup("sil"))
    python = run_suite(suite.case, v, config, cal, LinkSetup("in-process"), keep=True)
    commands = ("pump_h_cmd", "gearbox_brake_cmd", "mode", "fault", "curvature_req_1_m")
    for case, a, b, p in zip(suite.case, fmu, sil, python, strict=True):
        cannot = case.needs == "frames" or case.needs_xcp
        assert b.verdict == "pass", case.name
        assert a.verdict == ("skip" if cannot else "pass"), (case.name, a.message)
        if not cannot:
            assert a.record is not None and p.record is not None
            for name in commands:
                np.testing.assert_array_equal(a.record[name], p.record[name], f"{case.name} {name}")


def test_a_pythonfmu_law_drives_a_course_through_a_map(
    simple_law: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mapping = tmp_path / "map.toml"
    mapping.write_text(MAP)
    fmu = ["--controller", f"fmu:{simple_law}", "--fmu-map", str(mapping)]
    assert main(["race", "run", *fmu, "--course", "slalom", "--laps", "1", "--json"]) == 0
    race = json.loads(capsys.readouterr().out)
    assert race["finished"] == 1 and race["laps"][0]["gates_missed"] == 0
    csv = tmp_path / "run.csv"
    assert main(["simulate", "s-manoeuvre-steering", *fmu, "--out", str(csv)]) == 0
    data = np.genfromtxt(csv, delimiter=",", names=True)
    alpha, h = data["steering_angle_deg"], data["pump_h_cmd"]
    # the map's gain, the law's formula, each tick (the command of a tick's own input)
    assert np.allclose(h, np.clip(0.5 * alpha / 60.0, -1, 1), atol=1e-12)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[inputs]\nsteering_angle_deg = "beta"\n[outputs]\npump_h = "h"\n', "no variable 'beta'"),
        ('[inputs]\nsteering_angle_deg = "h"\n[outputs]\npump_h = "h"\n', "'h' (for steering"),
        ('[outputs]\nmode = "h"\n', "[outputs] has no pump_h"),
        ('[inputs]\nspeed = "alpha"\n[outputs]\npump_h = "h"\n', "'speed' is not one of ours"),
        ('[outputs]\npump_h = "h"\n[parameters]\nnot_there = 1\n', "no variable 'not_there'"),
    ],
)
def test_a_map_that_does_not_fit_the_fmu_is_refused_naming_the_variable(
    simple_law: Path, tmp_path: Path, text: str, message: str,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    mapping = tmp_path / "map.toml"
    mapping.write_text(text)
    argv = ["simulate", "s-manoeuvre-steering", "--controller", f"fmu:{simple_law}"]
    assert main([*argv, "--fmu-map", str(mapping)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err


def test_without_a_map_an_fmu_without_our_names_is_refused(simple_law: Path) -> None:
    with pytest.raises(ConfigError, match="nothing gives pump_h"):
        FmuController(simple_law)


def test_a_unit_the_fmu_declares_otherwise_is_refused(
    ours: dict[str, Path], tmp_path: Path
) -> None:
    mapping = tmp_path / "map.toml"
    entry = '{ variable = "steering_angle_deg", unit = "rad", scale = 0.0174533 }'
    mapping.write_text(f'[inputs]\nsteering_angle_deg = {entry}\n[outputs]\npump_h = "pump_h"\n')
    with pytest.raises(ConfigError, match="is in deg, the map says rad"):
        FmuController(ours["hstv-18t"], mapping)


def test_an_fmu_that_fails_stops_the_run_in_one_line(
    simple_law: Path, ours: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A refused step (the test law refuses NaN), and an FMU whose parameters break its
    initialisation: one line each; in a Session the run fails with it as its error."""
    mapping = tmp_path / "map.toml"
    mapping.write_text(MAP)
    fmu = FmuController(simple_law, mapping)
    try:
        fmu.reset()
        fmu.step(Measurements(steering_angle_deg=10.0), 0.0)
        with pytest.raises(FmuError, match=r"at t = 0\.01 s returned (Discard|Error)"):
            fmu.step(Measurements(steering_angle_deg=float("nan")), 0.01)
    finally:
        fmu.close()
    failing = tmp_path / "failing.toml"
    failing.write_text(MAP.replace("gain = 0.5", "gain = 0.5\nfail_after = 1.0"))
    argv = ["run", "s-manoeuvre-steering", "--controller", f"fmu:{simple_law}"]
    assert main([*argv, "--fmu-map", str(failing), "--json"]) == 1  # the run's verdict
    out = json.loads(capsys.readouterr().out)
    (error,) = [e for e in out["events"] if e["kind"] == "error"]
    assert "doStep at t = 1.00 s returned Discard" in error["message"]
    assert out["ticks"] == 100  # the ticks before it
    broken = tmp_path / "broken.toml"
    broken.write_text('[outputs]\npump_h = "pump_h"\n[parameters]\n"cal.forward_gears" = 99\n')
    argv = ["run", "s-manoeuvre-steering", "--controller", f"fmu:{ours['hstv-18t']}"]
    assert main([*argv, "--fmu-map", str(broken)]) == 2  # it never starts: one line
    err = capsys.readouterr().err
    assert "exitInitializationMode at t = 0.00 s failed" in err and "Traceback" not in err


SWEEP = """
description = "two masses"
metrics = ["yaw_rate_max_rad_s", "path_deviation_max_m"]
[case]
kind = "scenario"
scenario = "s-manoeuvre-steering"
vehicle = "hstv-18t"
core = "CORE"
[design]
kind = "grid"
[[vary]]
name = "vehicle.body.mass_kg"
values = [17000.0, 19000.0]
"""


def test_a_sweep_on_the_fmu_gives_the_c_cores_rows_and_names_the_fmu(
    ours: dict[str, Path], tmp_path: Path
) -> None:
    from hstv_hil.sweep.dataset import read_results
    from hstv_hil.sweep.provenance import inputs
    from hstv_hil.sweep.run import run_sweep
    from hstv_hil.sweep.spec import load_spec

    rows = {}
    for core in (f"fmu:{ours['hstv-18t']}", "c"):
        spec_file = tmp_path / f"{core[:3]}.toml"
        spec_file.write_text(SWEEP.replace("CORE", core))
        spec = load_spec(str(spec_file))
        assert run_sweep(spec, tmp_path / core[:3], workers=1).ok == 2
        rows[core[:3]] = read_results(tmp_path / core[:3]).column("yaw_rate_max_rad_s").to_pylist()
        if core != "c":
            files = inputs(spec.cases())
            (fmu,) = [v for k, v in files.items() if k.startswith("fmu:")]
            assert fmu["path"] == str(ours["hstv-18t"]) and len(fmu["sha256"]) == 64
    assert rows["fmu"] == rows["c"]
