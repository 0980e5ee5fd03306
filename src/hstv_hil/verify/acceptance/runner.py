"""Running an acceptance suite on one controller link, case by case.

Every case runs in a lock-step Session (each tick waits for its answer): on
``in-process`` the controller is called directly (sensor faults applied to its inputs;
frame faults do not exist there: those cases are skipped); on ``virtual-ecu`` and ``sil`` the
software ECU (Python or the C task) answers over python-can's virtual bus and its 10 ms
period follows simulated time (``EcuNode.clock_tick``); on ``can`` whatever ECU is on the
bus answers on its own clock, so there the cases are paced on the wall clock at 100 Hz (as
``hil --lockstep``): an ECU polling in its 10 ms task, with its timers and debounces on its
own clock, then sees one set per period and answers within it (0-10 ms), as the contract
has it, and every expectation's window allows it one tick of that latency
(``CAN_LATENCY_S``). Faults are injected on the simulator's side, as ``--inject`` does.
Each case's record (every telemetry channel) is judged against its expectations.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hstv_hil.canbus.bus import BusConfig
from hstv_hil.canbus.inject import Injector, InjectRule
from hstv_hil.canbus.linkstats import LinkPolicy
from hstv_hil.config import ConfigError
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import Controller, ControllerConfig
from hstv_hil.control.laws import SteeringLaw, speed_difference_required
from hstv_hil.model.params import VehicleParams
from hstv_hil.realtime.links import Link, open_link
from hstv_hil.realtime.session import Session
from hstv_hil.realtime.telemetry import CHANNELS
from hstv_hil.realtime.xcprun import XcpRun
from hstv_hil.signals import Command, CommandSource, Measurements
from hstv_hil.verify.acceptance.expect import ALIASES, LABELS, Array, Check, Expectation, judge
from hstv_hil.verify.acceptance.suite import ECU_PREFIX, Case
from hstv_hil.xcp.record import Write, on_ticks

#: Named numbers an expectation may use besides the mode and fault names, from the vehicle,
#: its calibration, and the steering law the suite specifies (its ``controller``'s, not the
#: ECU's: a law case checks the ECU against the specification, never against itself).
CONSTANTS: dict[str, Callable[[VehicleParams, Calibration, SteeringLaw], float]] = {
    "relief_pa": lambda v, _, __: v.hydrostatics.relief_pressure_pa,
    "relief_override_pa": lambda v, _, __: v.hydrostatics.relief_override_pa,
    "charge_pa": lambda v, _, __: v.hydrostatics.charge_pressure_pa,
    "slip_ratio": lambda _, cal, __: cal.slip_ratio,
    "k_max": lambda _, __, law: law.k_max_1_m,
    "alpha_max_deg": lambda _, __, law: law.alpha_max_deg,
    "dead_zone_deg": lambda _, __, law: law.dead_zone_deg,
}
_CHANNEL_NAMES = {c.name for c in CHANNELS}


#: Signals of what the specified law asks for, tick by tick, from the plant's own signals
#: (never the ECU's reports): the pump command is judged by what it makes the tracks do.
LAW_SIGNALS = ("dw_law_rad_s",)


def known_name(name: str) -> bool:
    return (
        name.startswith(ECU_PREFIX)  # checked against the ECU's A2L when the case runs
        or name in ALIASES
        or name in LABELS
        or name in _CHANNEL_NAMES
        or name in CONSTANTS
        or name in LAW_SIGNALS
    )


def law_signals(
    columns: Mapping[str, Array], cal: Calibration, law: SteeringLaw
) -> dict[str, Array]:
    """``dw_law_rad_s``: Eq. 14's drive-wheel speed difference for the curvature Eq. 12 asks
    at the wheel's angle (the calibration's slip map applied, no gyro correction), at the
    plant's drive-wheel speeds: what the pump must make the tracks do in a steady turn."""
    left, right = columns["drive_wheel_left_rad_s"], columns["drive_wheel_right_rad_s"]
    dw = np.empty_like(left)
    for i, (alpha, wl, wr, g) in enumerate(
        zip(columns["steering_angle_deg"], left, right, columns["gear"], strict=True)
    ):
        speed = 0.5 * (wl + wr) * cal.drive_wheel_radius_m
        k_req = law.required_curvature(float(alpha), abs(speed))
        gear = "R" if g < 0 else "N" if g == 0 else str(int(g))
        k_cmd = k_req * cal.slip_factor(gear, speed, k_req)
        dw[i] = speed_difference_required(k_cmd, float(wl), float(wr), cal)
    return {"dw_law_rad_s": dw}


def constants(vehicle: VehicleParams, cal: Calibration, law: SteeringLaw) -> dict[str, float]:
    return {**LABELS, **{name: value(vehicle, cal, law) for name, value in CONSTANTS.items()}}


@dataclass
class CaseResult:
    name: str
    verdict: str  # pass | fail | skip | error
    message: str = ""  # the first failure, the skip reason or the error
    failures: list[str] = field(default_factory=list)
    simulated_s: float = 0.0
    wall_s: float = 0.0
    record: dict[str, Array] | None = None  # every channel, when asked for (``keep``)
    link: dict[str, float | int | None] = field(default_factory=dict)  # the link's figures

    def link_line(self) -> str:
        """The ECU's timing in the case, so a failure can be told from a late ECU."""
        if not self.link:
            return ""
        lk = self.link
        return (
            f"link: answer latency p50 {lk['answer_latency_ms_p50']} / p99 "
            f"{lk['answer_latency_ms_p99']} / max {lk['answer_latency_ms_max']} ms, late "
            f"{lk['late_ticks']}, stale {lk['stale_ticks']}, unanswered {lk['unanswered_ticks']} "
            f"of {lk['ticks']} ticks"
        )

    def to_json(self) -> dict[str, object]:
        return {
            "name": self.name,
            "verdict": self.verdict,
            "message": self.message,
            "failures": self.failures,
            "simulated_s": round(self.simulated_s, 2),
            "wall_s": round(self.wall_s, 3),
            **({"link": self.link} if self.link else {}),
        }


class SensorFaults:
    """In-process (the Python controller or an FMU): the case's sensor faults applied to what
    the controller reads (over CAN the link's injector does the same before encoding the
    frames)."""

    def __init__(self, controller: CommandSource, rules: tuple[InjectRule, ...]) -> None:
        self.controller = controller
        self.injector = Injector(rules, {})

    @property
    def diagnostics(self) -> object:
        return getattr(self.controller, "diagnostics", None)

    def reset(self) -> None:
        self.controller.reset()

    def step(self, m: Measurements, t: float) -> Command:
        return self.controller.step(self.injector.sensors(m, t), t)


#: ``can``: the ECU outlives the cases. Silent this long before each case (longer than its
#: 30 ms sensor timeout), it enters its safe mode and leaves it, reset, at the case's first
#: set (every case starts with the wheel neutral): no state carried from the case before.
ECU_RESET_SILENCE_S = 0.1


@dataclass(frozen=True)
class LinkSetup:
    """The link every case runs on."""

    kind: str  # in-process | virtual-ecu | sil | can
    bus: BusConfig | None = None
    policy: LinkPolicy = field(default_factory=LinkPolicy)
    a2l: Path | None = None  # can: the ECU's A2L, for the XCP cases (sil: the library's)


def has_frames(kind: str) -> bool:
    """Whether the link carries CAN frames (the frame-fault cases need them)."""
    return kind != "in-process" and not kind.startswith("fmu:")


def _a2l_for(link: LinkSetup, cal: Calibration, where: Path) -> Path | None:
    """The A2L the XCP cases use on this link, or None (they are skipped)."""
    if link.kind == "can":
        return link.a2l
    if link.kind != "sil":
        return None
    from hstv_hil.firmware import a2l

    path = where / "hstv.a2l"
    a2l.write(path, cal, "the acceptance suite's SIL ECU")
    return path


def run_case(
    case: Case,
    vehicle: VehicleParams,
    config: ControllerConfig,
    cal: Calibration,
    link: LinkSetup,
    keep: bool = False,
    law: SteeringLaw | None = None,
) -> CaseResult:
    """One case; ``law`` is the specified steering law its constants come from (default: the
    controller's own)."""
    t0 = time.perf_counter()
    if case.needs == "frames" and not has_frames(link.kind):
        return CaseResult(case.name, "skip", "needs CAN frames (frame faults): not in-process")
    with tempfile.TemporaryDirectory() as tmp:
        a2l = _a2l_for(link, cal, Path(tmp)) if case.needs_xcp else None
        if case.needs_xcp and a2l is None:
            why = "needs XCP: --controller sil, or can with --xcp-a2l F"
            return CaseResult(case.name, "skip", why)
        return _run_case(case, vehicle, config, cal, link, keep, law, a2l, t0)


def _run_case(
    case: Case,
    vehicle: VehicleParams,
    config: ControllerConfig,
    cal: Calibration,
    link: LinkSetup,
    keep: bool,
    law: SteeringLaw | None,
    a2l: Path | None,
    t0: float,
) -> CaseResult:
    checks = [Check(e.check, known_name) for e in case.expect]
    scenario = case.load_scenario()
    scenario.check_gears(vehicle)
    controller = Controller(config, cal)
    source: CommandSource
    if not has_frames(link.kind):  # in-process, or an FMU in this process
        opened = open_link(link.kind, controller)
        source = SensorFaults(opened.source, case.faults)
    else:
        if link.kind == "can":
            time.sleep(ECU_RESET_SILENCE_S)  # a lower bound of silence, not a race
        opened = open_link(
            link.kind,
            controller,
            bus=link.bus,
            lockstep=True,
            inject=case.faults,
            policy=link.policy,
        )
        source = opened.source
    xcp: XcpRun | None = None
    try:
        if a2l is not None:
            writes = [Write(c.at_s, c.name, (c.value,)) for c in case.calibrate]
            xcp = XcpRun(a2l, opened.bus or BusConfig(), case.ecu_measurements(), writes,
                         restore=True)  # fmt: skip
            xcp.start()
        session = Session(
            vehicle,
            source if xcp is None else xcp.wrap(source),
            realtime=link.kind == "can",  # an ECU on its own clock: sets 10 ms apart, as on a bench
            initial=scenario.initial_state(vehicle),
            script=scenario.driver_timeline(vehicle),
            gyro=case.gyro,
        )
        if xcp is not None:
            xcp.emit = session.emit
            xcp.follow()
        session.start()
        session.wait_finished()
        session.stop()
        if xcp is not None:
            xcp.finish(())
    finally:
        opened.close()
    link_figures = link_figures_of(opened)
    errors = [e.message for e in session.drain_events() if e.kind == "error"]
    batch = session.read_since(0)
    wall = time.perf_counter() - t0
    if errors or batch.lost or not len(batch.rows):
        why = errors[0] if errors else f"{batch.lost} ticks lost from the record"
        return CaseResult(
            case.name, "error", why if len(batch.rows) else "no ticks ran", wall_s=wall
        )
    columns = {c.name: batch.rows[:, i] for i, c in enumerate(CHANNELS)}
    spec_law = law or config.law
    values = signal_values(columns, constants(vehicle, cal, spec_law))
    values.update(law_signals(columns, cal, spec_law))
    if xcp is not None:
        for name in case.ecu_measurements():
            values[ECU_PREFIX + name] = on_ticks(xcp.samples, name, columns["tick"])
    t = columns["t_s"]
    failures = [
        f"expect[{i}] {msg}"
        for i, (exp, check) in enumerate(zip(case.expect, checks, strict=True))
        if (msg := judge(allow_latency(exp, link.kind), check, values, t)) is not None
    ]
    return CaseResult(
        case.name,
        "fail" if failures else "pass",
        failures[0] if failures else "",
        failures,
        simulated_s=float(t[-1]),
        wall_s=wall,
        record=columns if keep else None,
        link=link_figures,
    )


def link_figures_of(opened: Link) -> dict[str, float | int | None]:
    """The simulator side's timing figures of a CAN link (none in-process)."""
    if opened.can_link is None:
        return {}
    summary = opened.can_link.stats.summary(opened.bitrate)
    return {k: summary[k] for k in LINK_KEYS}


LINK_KEYS = (
    "ticks",
    "answer_latency_ms_p50",
    "answer_latency_ms_p99",
    "answer_latency_ms_max",
    "late_ticks",
    "stale_ticks",
    "unanswered_ticks",
    "max_command_age_ticks",
)


#: ``can``: an ECU on its own clock answers 0-10 ms after a set, as the contract allows; an
#: answer after the tick's cutoff takes effect a tick later. Every window there starts (or
#: ends, for ``within``) this much later; the simulated-clock links are judged exactly. The
#: link's ages are not shifted: counting staleness a tick later hid the unanswered sets the
#: frame cases look for (the C ECU failed them).
CAN_LATENCY_S = 0.01


def allow_latency(exp: Expectation, link_kind: str) -> Expectation:
    """The expectation as judged on this link (``CAN_LATENCY_S`` of slack on ``can``)."""
    if link_kind != "can":
        return exp
    if exp.kind == "within":  # true up to a tick later, and then held to the same end
        hold = max(exp.hold_s - CAN_LATENCY_S, 0.0)
        return dataclasses.replace(exp, within_s=exp.within_s + CAN_LATENCY_S, hold_s=hold)
    # from the start too: the first row (one tick in) holds the answer to the first set,
    # which may come a tick late
    start = max(exp.from_s, CAN_LATENCY_S) + CAN_LATENCY_S
    if exp.to_s is None or exp.to_s > start:
        return dataclasses.replace(exp, from_s=start)
    return exp


def signal_values(columns: Mapping[str, Array], numbers: Mapping[str, float]) -> dict[str, Array]:
    values: dict[str, Array] = dict(columns)
    values.update({name: derive(columns) for name, derive in ALIASES.items()})
    values.update({name: np.asarray(v) for name, v in numbers.items()})
    return values


def run_suite(
    cases: tuple[Case, ...],
    vehicle: VehicleParams,
    config: ControllerConfig,
    cal: Calibration,
    link: LinkSetup,
    progress: Callable[[int, CaseResult], None] | None = None,
    keep: bool = False,
    law: SteeringLaw | None = None,
) -> list[CaseResult]:
    """Every case in order; a case that raises is an error, the rest still run. Every
    expectation is compiled first: a mistake in the file stops before any case runs."""
    for case in cases:
        for exp in case.expect:
            try:
                Check(exp.check, known_name)
            except ConfigError as exc:
                raise ConfigError(f"case {case.name!r}: {exc}") from None
    results = []
    for i, case in enumerate(cases):
        try:
            result = run_case(case, vehicle, config, cal, link, keep, law)
        except Exception as exc:  # one broken case (or ECU) must not hide the others
            result = CaseResult(case.name, "error", f"{type(exc).__name__}: {exc}")
        results.append(result)
        if progress is not None:
            progress(i, result)
    return results
