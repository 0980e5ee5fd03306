"""The Session: lock-step determinism, telemetry consistency, control, events."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from hstv_hil.closedloop import DriverControls, run_scenario
from hstv_hil.config import ConfigError
from hstv_hil.control.controller import Controller, load_controller
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import InitialState
from hstv_hil.model.state import S
from hstv_hil.realtime.session import Session, SessionEvent
from hstv_hil.realtime.telemetry import COLUMN, WALL_CLOCK_CHANNELS
from hstv_hil.scenarios.timetable import Scenario, load_scenario
from hstv_hil.signals import Command, Measurements


def controller(name: str = "curvature-feedback") -> Controller:
    config, cal = load_controller(name)
    return Controller(config, cal)


def ten_minute_scenario(tmp_path: Path) -> Scenario:
    """600 s of slalom-like steering at 30 km/h in 3rd, with a shift to 4th and back."""
    t = np.arange(0.0, 600.0, 4.0)
    angles = 20.0 * np.sin(t / 6.0) * (t % 40 < 32)
    text = (
        'name = "ten-minutes"\nduration_s = 600.0\n[initial]\nspeed_kmh = 30.0\ngear = "3"\n'
        "[channels.accelerator]\nt_s = [0.0, 300.0, 310.0]\nvalue = [0.52, 0.52, 0.7]\n"
        f"[channels.steering_deg]\nt_s = {t.tolist()}\nvalue = {angles.tolist()}\n"
        '[channels.gear]\nt_s = [0.0, 200.0, 400.0]\nvalue = ["3", "4", "3"]\n'
    )
    path = tmp_path / "ten.toml"
    path.write_text(text)
    return load_scenario(str(path))


def lockstep(vehicle: VehicleParams, scenario: Scenario, **kw: object) -> Session:
    return Session(
        vehicle,
        controller(),
        realtime=False,
        initial=scenario.initial_state(vehicle),
        script=scenario.driver_timeline(vehicle),
        **kw,  # type: ignore[arg-type]
    )


def run_to_end(session: Session) -> np.ndarray:
    with session:
        assert session.wait_finished(120.0)
    return session.read_since(0).rows


def test_ten_minute_lockstep_runs_are_bit_identical(vehicle: VehicleParams, tmp_path: Path) -> None:
    scenario = ten_minute_scenario(tmp_path)
    a = run_to_end(lockstep(vehicle, scenario))
    b = run_to_end(lockstep(vehicle, scenario))
    assert a.shape == b.shape == (60_000, len(COLUMN))
    compared = [i for name, i in COLUMN.items() if name not in WALL_CLOCK_CHANNELS]
    np.testing.assert_array_equal(a[:, compared], b[:, compared])
    assert np.all(a[:, COLUMN["lateness_us"]] == 0.0)  # lock-step: nothing waited for
    assert np.abs(a[:, COLUMN["yaw_rate_rad_s"]]).max() > 0.1  # it did turn


def test_session_and_batch_closed_loop_agree_exactly(vehicle: VehicleParams) -> None:
    scenario = load_scenario("s-manoeuvre-steering")
    rows = run_to_end(lockstep(vehicle, scenario))
    batch = run_scenario(vehicle, controller(), scenario)
    np.testing.assert_array_equal(rows[:, COLUMN["vx_m_s"]], batch.trajectory.states[1:, S.VX])
    np.testing.assert_array_equal(rows[:, COLUMN["pump_h_cmd"]], batch.channels["pump_h_cmd"])


def test_telemetry_is_consistent_under_a_60_hz_reader(vehicle: VehicleParams) -> None:
    """Real-time loop, a reader thread pulling at 60 Hz for 3 s: every row once, in order,
    each row whole (its t_s, tick and seq agree with each other)."""
    session = Session(vehicle, controller(), initial=InitialState(speed_m_s=8.0, gear="3"))
    session.set_driver(steering_angle_deg=15.0, accelerator=0.52, gear="3")
    batches = []
    stop = threading.Event()

    def reader() -> None:
        seq = 0
        while not stop.is_set():
            batch = session.read_since(seq)
            batches.append(batch)
            seq = batch.last_seq
            time.sleep(1 / 60)

    thread = threading.Thread(target=reader)
    with session:
        thread.start()
        time.sleep(3.0)
        stop.set()
        thread.join()
    rows = np.concatenate([b.rows for b in batches])
    assert sum(b.lost for b in batches) == 0
    assert rows.shape[0] >= 250
    seq = rows[:, COLUMN["seq"]]
    np.testing.assert_array_equal(seq, np.arange(1, rows.shape[0] + 1))
    tick = rows[:, COLUMN["tick"]]
    np.testing.assert_array_equal(tick, seq - 1)
    np.testing.assert_allclose(rows[:, COLUMN["t_s"]], (tick + 1) * 0.01, rtol=0, atol=1e-9)
    assert len(batches) >= 120  # ~60 reads a second


def test_pause_resume_reset_and_driver_input(vehicle: VehicleParams) -> None:
    events: list[SessionEvent] = []
    session = Session(vehicle, controller(), realtime=False, on_event=events.append)
    session.set_driver(DriverControls(accelerator=0.5, gear="2"))
    with session:
        time.sleep(0.3)
        session.pause()
        time.sleep(0.05)
        paused_at = session.seq
        time.sleep(0.2)
        assert session.seq == paused_at and session.paused
        session.set_driver(steering_angle_deg=25.0)
        session.resume()
        time.sleep(0.3)
        assert session.seq > paused_at
        session.reset(InitialState(speed_m_s=3.0, gear="2"))
        time.sleep(0.2)
    rows = session.read_since(0).rows
    t = rows[:, COLUMN["t_s"]]
    restart = int(np.flatnonzero(np.diff(t) < 0)[0]) + 1
    assert rows[restart, COLUMN["tick"]] == 0 and t[restart] == pytest.approx(0.01)
    assert rows[restart, COLUMN["vx_m_s"]] == pytest.approx(3.0, abs=0.05)
    assert rows[-1, COLUMN["steering_angle_deg"]] == 25.0
    kinds = [e.kind for e in events]
    assert "reset" in kinds and ("mode", "trn_default") in [(e.kind, e.message) for e in events]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"gear": "5"}, "gear '5': unknown"),
        ({"accelerator": 1.5}, "accelerator = 1.5: must be in [0, 1]"),
        ({"steering_angle_deg": float("nan")}, "steering_angle_deg = nan"),
    ],
)
def test_bad_driver_input_is_refused(
    vehicle: VehicleParams, change: dict[str, object], message: str
) -> None:
    session = Session(vehicle, controller(), realtime=False)
    with pytest.raises(ConfigError) as exc:
        session.set_driver(**change)
    assert message in str(exc.value)
    assert session.driver == DriverControls(gear="N")  # unchanged


class Exploding:
    """A controller link that fails after 50 ticks."""

    def __init__(self) -> None:
        self.n = 0

    def reset(self) -> None:
        self.n = 0

    def step(self, m: Measurements, t: float) -> Command:
        self.n += 1
        if self.n > 50:
            raise RuntimeError("ECU went away")
        return Command()


def test_a_failing_link_is_reported_and_ends_the_loop(vehicle: VehicleParams) -> None:
    events: list[SessionEvent] = []
    session = Session(vehicle, Exploding(), realtime=False, on_event=events.append)
    with session:
        assert session.wait_finished(5.0)
    assert session.seq == 50
    errors = [e for e in events if e.kind == "error"]
    assert len(errors) == 1 and "RuntimeError: ECU went away" in errors[0].message
    assert errors[0] in session.drain_events()  # also queued for polling


def test_script_end_is_an_event(vehicle: VehicleParams) -> None:
    session = lockstep(vehicle, load_scenario("step-steer-wheel"))
    run_to_end(session)
    kinds = [e.kind for e in session.drain_events()]
    assert kinds[-1] == "finished" and session.seq == 400


class StuckAtFullPump:
    """An ECU whose pump command is stuck at full displacement."""

    def reset(self) -> None:
        pass

    def step(self, m: Measurements, t: float) -> Command:
        return Command(pump_h=1.0)


def test_an_engine_stall_is_an_event(vehicle: VehicleParams, tmp_path: Path) -> None:
    """Full braking at 30 km/h against a stuck pump drags the engine below its stall speed."""
    path = tmp_path / "brake.toml"
    path.write_text(
        'name = "brake"\nduration_s = 4.0\n[initial]\nspeed_kmh = 30.0\ngear = "auto"\n'
        "[channels.brake]\nt_s = [0.0]\nvalue = [1.0]\n"
        "[channels.steering_deg]\nt_s = [0.0]\nvalue = [0.0]\n"
    )
    sc = load_scenario(str(path))
    session = Session(
        vehicle,
        StuckAtFullPump(),
        realtime=False,
        initial=sc.initial_state(vehicle),
        script=sc.driver_timeline(vehicle),
    )
    rows = run_to_end(session)
    engine = [e for e in session.drain_events() if e.kind == "engine"]
    assert len(engine) == 1 and "stalled" in engine[0].message and "starter" in engine[0].message
    assert 0.5 < engine[0].t_s < 4.0
    assert abs(rows[-1, COLUMN["engine_rad_s"]]) < 1.0


def test_the_session_in_its_own_process_gives_the_same_telemetry(vehicle: VehicleParams) -> None:
    """ProcessSession (the GUI's): the loop in a child process, rows shipped to the parent."""
    from hstv_hil.realtime.process import ProcessSession, SessionSpec

    scenario = load_scenario("step-steer-wheel")
    config, cal = load_controller("curvature-feedback")
    here = run_to_end(lockstep(vehicle, scenario))
    spec = SessionSpec(
        vehicle,
        config,
        cal,
        realtime=False,
        initial=scenario.initial_state(vehicle),
        script=scenario.driver_timeline(vehicle),
    )
    remote = ProcessSession(spec)
    remote.start()  # sent before the child is up: it waits in the pipe
    assert remote.wait_finished(60.0)
    assert remote.ready  # it has reported
    deadline = time.monotonic() + 10
    while remote.seq < here.shape[0] and time.monotonic() < deadline:
        time.sleep(0.05)
    remote.stop()
    rows = remote.read_since(0).rows
    compared = [i for name, i in COLUMN.items() if name not in WALL_CLOCK_CHANNELS]
    np.testing.assert_array_equal(rows[:, compared], here[:, compared])
    assert remote.stats().ticks == 400 and [e.kind for e in remote.drain_events()][-1] == "finished"
