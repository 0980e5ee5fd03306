from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hstv_hil.cli import main
from hstv_hil.model.state import S


def test_simulate_writes_csv_and_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run.csv"
    assert main(["simulate", "s-manoeuvre", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "s-manoeuvre on hstv-18t" in text and "line pressure" in text
    data = np.genfromtxt(out, delimiter=",", names=True)
    assert data.shape[0] == 1601
    assert data["t_s"][-1] == pytest.approx(16.0)
    assert abs(data["vx_m_s"][0] * 3.6 - 30.0) < 0.01


def test_verify_stage1_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "s1.png"
    argv = ["verify", "stage1", "--json", "--plot", str(png), "--scenario", "reverse-at-speed"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("worst_rel_err", "worst_pressure_rel_err", "mirror_max_rel_diff"):
        assert 0.0 <= out[key] <= 0.02
    assert out["vehicle"] == "hstv-18t" and out["convergence_monotone"] is True
    assert [row["scenario"] for row in out["scenarios"]] == ["reverse-at-speed"]
    assert png.exists()


def test_bench_json_keys(capsys: pytest.CaptureFixture[str]) -> None:
    """Keys and consistency only: the figures are for the reader (a benchmark, not a test)."""
    assert main(["bench", "--json", "--steps", "500"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in (
        "rhs_eval_us_median",
        "plant_tick_us_median",
        "plant_tick_rhs_evals_median",
        "plant_tick_rhs_evals_p99_stiff",
        "plant_step_us_median",
        "controller_step_us_median",
        "can_tick_us_median",
        "can_raw_roundtrip_us_median",
        "realtime_factor",
    ):
        assert out[key] > 0, key
    assert out["fmu_over_c_step_ratio"] == pytest.approx(
        out["fmu_controller_step_us_median"] / out["sil_controller_step_us_median"], rel=0.01
    )
    assert out["sil_over_python_step_ratio"] == pytest.approx(
        out["sil_controller_step_us_median"] / out["controller_step_us_median"], rel=0.01
    )
    assert out["batch_over_plant_tick_ratio"] == pytest.approx(
        out["batch_tick_us_median"] / out["plant_tick_us_median"], rel=0.01
    )
    assert out["batch_speedup_c_over_python"] == pytest.approx(
        out["batch_runs_per_s_c"] / out["batch_runs_per_s_python"], rel=0.01
    )
    assert out["can_tick_over_raw_ratio"] == pytest.approx(
        out["can_tick_us_median"] / out["can_raw_roundtrip_us_median"], rel=0.01
    )
    assert out["plant_tick_rhs_evals_median"] == pytest.approx(
        out["plant_tick_us_median"] / out["rhs_eval_us_median"], rel=0.01
    )
    assert out["plant_tick_rhs_evals_max_stiff"] >= out["plant_tick_rhs_evals_p99_stiff"]
    # XCP: the figures are the reader's; their consistency is checked here
    assert out["xcp_daq_samples"] + out["xcp_daq_lost"] >= out["xcp_daq_seconds"] * 100
    assert out["xcp_write_to_effect_steps"] >= 1 and isinstance(
        out["xcp_slave_step_us_median"], float
    )
    assert 0 < out["xcp_bus_load_pct"] < 100 and out["xcp_daq_measurements"] == 12


def test_simulate_with_the_controller_in_process(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "closed.csv"
    argv = ["simulate", "s-manoeuvre-steering", "--controller", "in-process", "--out", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "modes: straight" in text and "trn_default" in text and "faults: none" in text
    data = np.genfromtxt(out, delimiter=",", names=True)
    assert data.shape[0] == 1601
    assert set(np.unique(data["mode"])) == {0.0, 1.0}
    assert data["pump_h_cmd"].max() > 0.2 and data["pump_h_cmd"].min() < -0.2
    np.testing.assert_allclose(data["pump_h"][:-1], data["pump_h_cmd"][:-1])


def test_simulate_takes_the_sweeps_dotted_overrides(tmp_path: Path) -> None:
    """--set changes the files as a sweep case's dotted names do: the run equals the one
    built from the overridden files through the API, and differs from the plain one."""
    from hstv_hil.closedloop import controller_on, run_scenario
    from hstv_hil.control.controller import Controller
    from hstv_hil.model.params import load_vehicle
    from hstv_hil.scenarios.timetable import load_scenario

    sets = {
        "vehicle.body.mass_kg": 21000,
        "soil.mu_y_max": 0.5,
        "controller.law.k_max_1_m": 0.05,
        "scenario.initial.speed_kmh": 20.0,
    }
    out, plain = tmp_path / "set.csv", tmp_path / "plain.csv"
    argv = ["simulate", "s-manoeuvre-steering", "--controller", "in-process"]
    assert main([*argv, "--out", str(plain)]) == 0
    flags = [f for k, v in sets.items() for f in ("--set", f"{k}={v}")]
    assert main([*argv, *flags, "--out", str(out)]) == 0
    vehicle = load_vehicle("hstv-18t", {"body.mass_kg": 21000, "soil.mu_y_max": 0.5})
    config, cal = controller_on(vehicle, "paper", overrides={"law.k_max_1_m": 0.05})
    scenario = load_scenario("s-manoeuvre-steering", {"initial.speed_kmh": 20.0})
    run = run_scenario(vehicle, Controller(config, cal), scenario)
    data = np.genfromtxt(out, delimiter=",", names=True)
    np.testing.assert_allclose(data["x_m"], run.trajectory.states[:, S.X], rtol=1e-8, atol=1e-9)
    assert abs(data["x_m"][-1] - np.genfromtxt(plain, delimiter=",", names=True)["x_m"][-1]) > 1


def test_simulate_warns_about_a_mismatched_calibration(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cal = tmp_path / "cal.toml"
    shipped = Path(__file__).parents[1] / "configs" / "calibration" / "hstv-18t.toml"
    cal.write_text(shipped.read_text().replace("add_ratio = 3 ", "add_ratio = 3.3 "))
    ctrl = tmp_path / "ctrl.toml"
    ctrl.write_text(f'calibration = "{cal}"\n')
    argv = ["simulate", "s-manoeuvre-steering", "--controller", "in-process"]
    assert main([*argv, "--controller-config", str(ctrl)]) == 0
    err = capsys.readouterr().err
    assert "warning: calibration (made for hstv-18t) does not match vehicle hstv-18t" in err
    assert "add_ratio: calibration 3.3, vehicle 3" in err
    assert main([*argv, "--calibration", str(cal)]) == 0  # the flag says the same
    assert "add_ratio: calibration 3.3" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["simulate", "no-such-scenario"], "scenarios 'no-such-scenario': no such file"),
        (["simulate", "s-manoeuvre", "--rtol", "0.5"], "--rtol 0.5: must be > 0 and <= 0.1"),
        (
            ["verify", "curvature", "--vehicle", "hstv-32t", "--calibration", "hstv-18t"],
            "does not match vehicle hstv-32t: track_gauge_m: calibration 2.7, vehicle 2.875",
        ),
        (
            ["verify", "stage1", "--vehicle", "hstv-32t", "--calibration", "hstv-18t"],
            "does not match vehicle hstv-32t",
        ),
        (["bench", "--steps", "3"], "--steps 3"),
        (["simulate", "s-manoeuvre", "--controller", "in-process"], "scripts the pump"),
        (["simulate", "s-manoeuvre-steering"], "run it with a controller"),
        (["simulate", "s-manoeuvre", "--set", "mass=3"], "--set mass=3: NAME=VALUE"),
        (
            ["simulate", "s-manoeuvre", "--set", "vehicle.body.mas_kg=3"],
            "body.mas_kg: unknown key",
        ),
        (["simulate", "s-manoeuvre", "--set", "controller.law.k_max_1_m=1"], "only with"),
        (
            [
                "simulate",
                "s-manoeuvre-steering",
                "--controller",
                "in-process",
                "--controller-config",
                "x",
            ],
            "controller 'x': no such file",
        ),
        (["replay", "nope.mf4"], "nope.mf4: file not found"),
        (["run", "s-manoeuvre"], "scripts the pump"),
        (["run", "s-manoeuvre-steering", "--record", "x.txt"], "unknown recording format"),
        (["bench", "--realtime", "--seconds", "0.1"], "--seconds 0.1"),
        (
            [
                "run",
                "step-steer-wheel",
                "--controller",
                "can",
                "--interface",
                "socketcan",
                "--channel",
                "vcan-missing",
            ],
            "CAN interface 'socketcan', channel 'vcan-missing': cannot open",
        ),
        (
            ["run", "step-steer-wheel", "--controller", "can", "--interface", "nope"],
            "not a python-can interface",
        ),
        (["run", "step-steer-wheel", "--bitrate", "123"], "bitrate = 123: must be one of"),
        (["run", "step-steer-wheel", "--inject", "drop:message=ECU_Command"], "use a CAN link"),
        (
            ["hil", "step-steer-wheel", "--interface", "remote", "--inject", "bad"],
            "kind = 'bad'",
        ),
    ],
)
def test_cli_user_errors(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_fsm_prints_mermaid_and_draws_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    png = tmp_path / "fsm.png"
    assert main(["fsm", "--png", str(png)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("stateDiagram-v2") and "trn_b2 --> trn_default" in text
    assert png.stat().st_size > 10_000


def test_docs_show_the_current_state_machine(capsys: pytest.CaptureFixture[str]) -> None:
    """docs/control.md embeds the Mermaid text of the transition table: regenerate it with
    `hstv-hil fsm --png docs/fsm.png` when the table changes."""
    assert main(["fsm"]) == 0
    current = capsys.readouterr().out.strip()
    doc = (Path(__file__).parents[1] / "docs" / "control.md").read_text()
    assert f"```mermaid\n{current}\n```" in doc


def test_simulate_plot(tmp_path: Path) -> None:
    png = tmp_path / "run.png"
    argv = ["simulate", "pivot-turn-steering", "--controller", "in-process", "--plot", str(png)]
    assert main(argv) == 0
    assert png.stat().st_size > 20_000


def test_run_lockstep_records_and_replay_summarises(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mf4 = tmp_path / "run.mf4"
    assert main(["run", "s-manoeuvre-steering", "--record", str(mf4)]) == 0
    out = capsys.readouterr().out
    assert "1600 ticks (16.00 s simulated)" in out and "lock-step" in out
    png = tmp_path / "replay.png"
    assert main(["replay", str(mf4), "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "1600 ticks, t 0.01 .. 16.00 s, 0 gaps" in out
    assert "modes: straight 40 %, trn_default 60 %" in out
    assert png.stat().st_size > 20_000


def test_bench_realtime_json_keys(capsys: pytest.CaptureFixture[str]) -> None:
    """Keys only: the figures are for the reader (`hstv-hil bench --realtime`), not asserted."""
    assert main(["bench", "--realtime", "--seconds", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("lateness_us_p50", "lateness_us_p99", "lateness_us_max", "tick_us_median"):
        assert out[key] >= 0 and out[f"{key}_loaded"] >= 0
    assert isinstance(out["overruns"], int) and isinstance(out["overruns_loaded"], int)
    assert out["ticks"] >= 90 and out["sched_fifo"].startswith(("on", "off"))


def test_verify_stage2_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Paper stage 2 through the virtual bus: lock-step within 1 %; free-running reported."""
    png = tmp_path / "s2.png"
    assert main(["verify", "stage2", "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["vx_rel_err"] <= 0.01 and out["vy_rel_err"] <= 0.01
    assert 0.0 <= out["vx_rel_err_free"] < 1.0 and 0.0 <= out["vy_rel_err_free"] < 1.0
    lock = out["link_stats"]["lockstep"]["simulator"]
    assert lock["link_down_ticks"] == 0 and lock["checksum_errors"] == 0
    assert png.stat().st_size > 20_000


def test_run_over_the_virtual_ecu_logs_the_bus(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import can

    blf = tmp_path / "bus.blf"
    argv = ["run", "step-steer-wheel", "--controller", "virtual-ecu", "--log", str(blf)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "CAN simulator" in out and "CAN software_ecu" in out and "link_down_ticks 0" in out
    frames = list(can.BLFReader(str(blf)))
    assert len(frames) == 4 * 400  # 3 sensor frames out, 1 command in, every tick
    sent = [f for f in frames if f.arbitration_id != 0x18FF2027]
    assert not any(f.is_rx for f in sent) and all(f.is_rx for f in frames if f not in sent)
    assert {f.arbitration_id for f in frames} == {0x18FF1080, 0x18FF1180, 0x18FF1280, 0x18FF2027}


def test_can_doc_and_dbc(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["can", "dbc"]) == 0
    assert capsys.readouterr().out.startswith('VERSION "hstv-hil')
    assert main(["can", "doc"]) == 0
    assert "| ECU_Command | 0x18FF2027 |" in capsys.readouterr().out


def test_gui_without_a_display_runs_headless(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The README's main command on a machine without a screen (CI, a server)."""
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.chdir(tmp_path)
    assert main(["gui"]) == 0
    err = capsys.readouterr().err
    assert "no window here: no display (DISPLAY unset)" in err and "next:\n  hstv-hil doctor" in err
    (first,) = tmp_path.glob("hstv-run-*")
    assert (first / "run.csv").stat().st_size > 100_000 and (first / "run.png").exists()
    assert "controller     modes:" in (first / "summary.txt").read_text()
    assert main(["gui"]) == 0  # a second run: a folder of its own, the first one untouched
    assert len(list(tmp_path.glob("hstv-run-*"))) == 2
    assert main(["gui", "--out", str(first)]) == 2
    assert "not empty (the headless run never overwrites)" in capsys.readouterr().err


def test_gui_campaign_without_a_display_says_how_to_race_headless(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM"):
        monkeypatch.delenv(var, raising=False)
    assert main(["gui", "--campaign", str(tmp_path / "c.sqlite")]) == 2
    assert "hstv-hil race run --campaign" in capsys.readouterr().err
    assert not (tmp_path / "c.sqlite").exists()
