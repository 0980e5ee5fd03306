"""The command line's parser: one subcommand per job, shared option groups."""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path

from hstv_hil import __version__
from hstv_hil.canbus.limits import LinkLimits, limit_flag
from hstv_hil.realtime import LINKS


def seconds(text: str) -> float:
    """An argparse type: a duration >= 0 (0: stop at once, after the start; a negative one
    is a mistake)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (value >= 0.0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"{text}: must be a number of seconds >= 0")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hstv-hil",
        description="Real-time HIL simulator of a high-speed tracked vehicle's curvilinear motion.",
    )
    p.add_argument("--version", action="version", version=f"hstv-hil {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser("simulate", help="run a scenario in batch and summarise it")
    sim.add_argument("scenario", help="scenario name (configs/scenarios) or a .toml path")
    sim.add_argument("--vehicle", default="hstv-18t", help="vehicle name or .toml path")
    integrator_options(sim)
    sim.add_argument("--out", type=Path, help="write the time series as CSV")
    sim.add_argument("--plot", type=Path, help="write a PNG of path, inputs and curvature")
    sim.add_argument(
        "--controller",
        type=lambda text: link_choice(text, ("none", "in-process")),
        default="none",
        help="none: the scenario scripts the pump (open loop); in-process: the controller "
        "turns the scenario's steering angle into the pump command (lock-step, 10 ms); "
        "fmu:PATH.fmu: an FMU does (docs/fmu.md)",
    )
    fmu_map_option(sim)
    controller_options(sim)
    sim.add_argument("--no-gyro", action="store_true", help="the vehicle has no yaw-rate gyro")
    sim.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a field of the vehicle, soil, controller or scenario file by the sweeps' dotted "
        "name (vehicle.body.mass_kg=20000, soil.mu_y_max=0.5, controller.law.k_max_1_m=0.04, "
        "scenario.initial.speed_kmh=20); VALUE as in TOML; repeatable",
    )

    ver = sub.add_parser("verify", help="verification against references (paper stage 1)")
    ver_sub = ver.add_subparsers(dest="stage", required=True, metavar="STAGE")
    s1 = ver_sub.add_parser(
        "stage1", help="the real-time plant vs Radau, a tolerance ladder and the mirror image"
    )
    s1.add_argument("--vehicle", default="hstv-18t")
    s1.add_argument("--scenario", default="s-manoeuvre")
    s1.add_argument("--all", action="store_true", help="every shipped scenario")
    s1.add_argument(
        "--random",
        type=int,
        metavar="N",
        help="N generated closed-loop drives instead (docs/model.md, 'Generated inputs')",
    )
    s1.add_argument("--seed", type=int, default=0, help="--random: the first seed (0)")
    s1.add_argument(
        "--random-vehicles",
        type=int,
        default=0,
        metavar="M",
        help="--random: on M vehicles drawn from the documented box, each with its own "
        "calibration derived from its file (0: on --vehicle)",
    )
    s1.add_argument(
        "--drive-seconds", type=float, default=15.0, help="--random: length of a drive (15)"
    )
    s1.add_argument(
        "--out",
        type=Path,
        default=Path("stage1-random"),
        help="--random: failing cases as vehicle + scenario TOML here (stage1-random)",
    )
    s1.add_argument("--rtol", type=float, default=1e-8, help="reference tolerance (1e-8)")
    s1.add_argument("--plot", type=Path, default=Path("stage1.png"), help="PNG (stage1.png)")
    s1.add_argument(
        "--plot-dir", type=Path, default=Path("."), help="--all: stage1-<scenario>.png here (.)"
    )
    controller_options(s1)
    workers_option(s1, default=os.cpu_count() or 1)
    s1.add_argument("--json", action="store_true", help="print one JSON object on stdout")

    cal = sub.add_parser(
        "calibrate", help="write the ECU calibration of a vehicle, slip correction fitted"
    )
    cal.add_argument("--vehicle", default="hstv-18t", help="vehicle name or .toml path")
    cal.add_argument("--out", type=Path, required=True, help="the calibration TOML to write")
    cal.add_argument(
        "--fit-slip",
        action="store_true",
        help="also fit the slip map: the curvature correction per gear over speed x curvature "
        "(steady turns of the paper's law, no gyro; docs/control.md)",
    )
    cal.add_argument(
        "--force",
        action="store_true",
        help="write the calibration although the slip map misses its targets (marked as such "
        "in the file; without it such a fit is not written and the command exits 1)",
    )
    cal.add_argument(
        "--lateral-fraction",
        type=float,
        default=None,
        help="with --fit-slip, the fit's envelope: k_req up to this x mu_y g / v^2 (0.6; "
        "above it a light "
        "vehicle on soft soil is near spinning out and no map holds, docs/control.md)",
    )
    gears_option(cal, "with --fit-slip, fit only these gears' maps")
    workers_option(cal, default=1)
    cal.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    controller_options(cal)

    s2 = ver_sub.add_parser(
        "stage2", help="the controller in-process vs behind the virtual CAN bus (paper stage 2)"
    )
    s2.add_argument("--vehicle", default="hstv-18t")
    s2.add_argument("--scenario", default="s-manoeuvre-steering")
    controller_options(s2)
    s2.add_argument("--plot", type=Path, default=Path("stage2.png"), help="PNG (stage2.png)")
    s2.add_argument("--json", action="store_true", help="print one JSON object on stdout")

    cv = ver_sub.add_parser(
        "curvature",
        help="steady turns per gear: hard link vs paper's law vs feedback, and the two laws "
        "over the whole envelope (every gear and R); exits 1 past 3 %%",
    )
    cv.add_argument("--vehicle", default="hstv-18t")
    controller_options(cv)
    cv.add_argument("--plot", type=Path, default=Path("curvature.png"), help="PNG")
    cv.add_argument(
        "--no-gyro",
        action="store_true",
        help="the vehicle has no gyro: every law without one (paper+feedback left out); the "
        "paper's law then stands on the calibration's slip map",
    )
    gears_option(cv, "cover only these gears' envelopes (the gear comparison runs in all)")
    workers_option(cv, default=1)
    cv.add_argument("--json", action="store_true", help="print one JSON object on stdout")

    run = sub.add_parser(
        "run", help="run a scenario through the real-time Session (paced or lock-step)"
    )
    run.add_argument("scenario", help="a scenario the controller can drive (steering_deg)")
    run.add_argument(
        "--vehicle", default="hstv-18t", help="new campaign: the vehicle (a campaign keeps its own)"
    )
    run.add_argument(
        "--realtime",
        action="store_true",
        help="pace the 10 ms ticks on the wall clock (default: lock-step, as fast as possible)",
    )
    run.add_argument(
        "--controller",
        type=link_choice,
        default="in-process",
        help="in-process (a direct call), virtual-ecu (the software ECU behind python-can's "
        "virtual bus, frames only), sil (the same with the C ECU task), can (whatever ECU "
        "answers on --interface/--channel), fmu:PATH.fmu (an FMI co-simulation FMU)",
    )
    fmu_map_option(run)
    session_options(run)

    hil = sub.add_parser(
        "hil", help="run a scenario against the ECU on a CAN bus (real-time, free-running)"
    )
    hil.add_argument("scenario", nargs="?", help="what to drive (not with --probe)")
    hil.add_argument(
        "--probe",
        action="store_true",
        help="only check that the ECU answers: neutral sets until its first answer (2 s at "
        "most), then 1 s of them timed; latency, echo, mode and fault, the link's verdict",
    )
    hil.add_argument("--vehicle", default="hstv-18t")
    hil.add_argument(
        "--lockstep",
        action="store_true",
        help="wait each tick for the ECU's answer to that tick (needs ECU_Command.SensorCounter)",
    )
    session_options(hil)

    ecu = sub.add_parser("ecu", help="run the software ECU on a CAN bus until stopped")
    bus_options(ecu)
    controller_options(ecu)
    ecu.add_argument(
        "--no-timeout",
        action="store_true",
        help="never enter the safe mode on missing sensor frames (for lock-step simulators)",
    )
    ecu.add_argument("--seconds", type=seconds, help="stop after this long (default: Ctrl-C)")
    ecu.add_argument(
        "--sil", action="store_true", help="run the C ECU task (hstv-hil firmware) instead"
    )
    ecu.add_argument(
        "--answer-delay-ms",
        type=float,
        default=0.0,
        help="hold each answer back this long: a slow ECU, to try the simulator's stale-command "
        "handling (0)",
    )
    ecu.add_argument(
        "--drop-every",
        type=int,
        default=0,
        metavar="N",
        help="leave out every N-th answer: a lossy ECU (0: none)",
    )
    ecu.add_argument(
        "--answers-per-set",
        type=int,
        default=1,
        metavar="N",
        help="send each answer N times: a chattering ECU (1)",
    )

    fw = sub.add_parser("firmware", help="the controller in C: host build (SIL), ECU export")
    fw_sub = fw.add_subparsers(dest="firmware_command", required=True, metavar="WHAT")
    fw_sub.add_parser(
        "build", help="compile the C core for this host (cffi and the system C compiler)"
    )
    foot = fw_sub.add_parser(
        "footprint",
        help="measure the C core's struct sizes and stack frames (gcc -fstack-usage)",
    )
    foot.add_argument("--docs", type=Path, help="write the table into this doc's footprint section")
    exp = fw_sub.add_parser(
        "export",
        help="write the C core, the generated CAN codec and calibration header, and a sample "
        "10 ms task for an ECU project",
    )
    exp.add_argument("directory", type=Path)
    exp.add_argument("--vehicle", default="hstv-18t", help="whose calibration (hstv-18t)")
    controller_options(exp)

    a2l = fw_sub.add_parser(
        "a2l",
        help="write the ECU image's A2L (ASAP2 1.7, XCP on CAN): addresses from the SIL "
        "library, or from --elf",
    )
    a2l.add_argument("out", type=Path, help="the .a2l to write")
    a2l.add_argument(
        "--elf", type=Path, help="the ECU's linked binary (its hstv_ecu symbol); default: SIL"
    )
    a2l.add_argument("--vehicle", default="hstv-18t", help="whose calibration (hstv-18t)")
    controller_options(a2l)

    fmu = fw_sub.add_parser(
        "fmu",
        help="write the C controller as an FMI co-simulation FMU (sources and a linux64 "
        "binary; the calibration as parameters) for other tools",
    )
    fmu.add_argument("out", type=Path, help="the .fmu to write")
    fmu.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (2)")
    fmu.add_argument("--vehicle", default="hstv-18t", help="whose calibration (hstv-18t)")
    controller_options(fmu)

    from hstv_hil.cli import xcp

    xcp.add_parser(sub)

    bus = sub.add_parser("bus", help="a CAN bus shared by several processes")
    bus_sub = bus.add_subparsers(dest="bus_command", required=True, metavar="WHAT")
    serve = bus_sub.add_parser(
        "serve",
        help="serve a bus over python-can-remote on loopback: the simulator, an ECU process "
        "and a logger join it with --interface remote --channel ws://127.0.0.1:PORT/TOKEN/ "
        "(the URL it prints)",
    )
    bus_options(serve)
    serve.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to listen on (127.0.0.1); any other is refused without --insecure-listen",
    )
    serve.add_argument(
        "--insecure-listen",
        action="store_true",
        help="allow a non-loopback --host (the bus is then reachable from the network)",
    )
    serve.add_argument(
        "--token",
        help="the URL's secret path (default: a new random one, printed); 16+ letters, "
        "digits, - and _",
    )
    serve.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        metavar="ORIGIN",
        help="a browser origin allowed to connect (none by default; tools send no Origin)",
    )
    serve.add_argument(
        "--port", type=int, default=54701, help="TCP port (54701; 0: any free one, as printed)"
    )
    serve.add_argument("--cert", type=Path, help="TLS: the server certificate (PEM)")
    serve.add_argument("--key", type=Path, help="TLS: its private key (PEM), if not in --cert")
    serve.add_argument("--seconds", type=seconds, help="stop after this long (default: Ctrl-C)")

    can_p = sub.add_parser("can", help="the CAN interface (DBC)")
    can_sub = can_p.add_subparsers(dest="can_command", required=True, metavar="WHAT")
    doc = can_sub.add_parser("doc", help="write docs/can-interface.md from the DBC")
    doc.add_argument("--out", type=Path, help="write here (default: print)")
    can_sub.add_parser("dbc", help="print the DBC (to load into other tools)")

    rep = sub.add_parser(
        "replay", help="summarise a recording (.mf4 / .csv) or a bus log (.blf / .asc) and plot it"
    )
    rep.add_argument("recording", type=Path)
    rep.add_argument(
        "--vehicle",
        default="hstv-18t",
        help="bus logs: the vehicle whose drive-wheel radius and gauge give speed and path",
    )
    rep.add_argument("--plot", type=Path, help="PNG (default: the recording's name + .png)")

    gui = sub.add_parser("gui", help="the driver's window (needs the gui extra)")
    gui.add_argument("--vehicle", default="hstv-18t")
    gui.add_argument("--controller", type=link_choice, default="in-process", help=FMU_HELP)
    fmu_map_option(gui)
    controller_options(gui, default=None)
    bus_options(gui)
    gui.add_argument(
        "--xcp-a2l",
        type=Path,
        metavar="F",
        help="show the ECU panel: its measurements live and its parameters to edit over XCP "
        "(--controller can, or sil with --screenshot)",
    )
    gui.add_argument(
        "--drive",
        help="drive this scenario's script instead of the keyboard; with --course: auto (the "
        "automatic driver's lap, replayed)",
    )
    gui.add_argument("--course", help="race this course (timing in the window)")
    gui.add_argument(
        "--campaign",
        type=Path,
        help="a race campaign (.sqlite): drive its laws blind and rate them; a new file "
        "needs --course and --laws (and --laps)",
    )
    gui.add_argument("--driver", help="--campaign: the driver's name (asked if not given)")
    gui.add_argument("--laws", help="new --campaign: the laws, e.g. linear,progressive,hard-link")
    gui.add_argument("--laps", type=int, help="new --campaign: laps per law (2)")
    gui.add_argument("--seed", type=int, help="new --campaign: seed of letters and orders")
    gui.add_argument(
        "--practice",
        action="store_true",
        help="new --campaign: each person first drives a practice stint (the controller's "
        "own law, unrated, left out of the analysis)",
    )
    gui.add_argument(
        "--joystick",
        nargs="?",
        const="default",
        help="use an SDL2 wheel / joystick; mapping from configs/joystick/<name>.toml or a path "
        "(default) (needs the joystick extra)",
    )
    gui.add_argument("--seconds", type=seconds, help="--drive / --bench: how long")
    gui.add_argument(
        "--camera",
        choices=("chase", "heading-up", "follow", "fixed"),
        help="the view to open with (default: the last one used; chase the first time)",
    )
    gui.add_argument(
        "--screenshot", type=Path, help="with --drive: run headless, save the window as PNG"
    )
    gui.add_argument(
        "--bench",
        action="store_true",
        help="redraw at 60 Hz for --seconds (60), the loop alone first for a third of that; "
        "print fps, redraw / paint ms p99, the loop's lateness with and without the window "
        "(--json: as one JSON object)",
    )

    gui.add_argument("--json", action="store_true", help="--bench: print one JSON object")
    gui.add_argument(
        "--out",
        type=Path,
        help="where the headless run writes when no window can open (a new folder; default "
        "./hstv-run-<date>-<time>/)",
    )

    race_parser(sub)

    doctor = sub.add_parser(
        "doctor",
        help="what this machine has for each use (packages, kernel cache, window, joystick, "
        "CAN adapters, C compiler, sweeps), one line each with the fix; exit 1 when something "
        "every command needs is missing",
    )
    doctor.add_argument("--json", action="store_true", help="one JSON object")

    tst = sub.add_parser(
        "test",
        help="run an acceptance suite (e.g. ecu-acceptance) on a controller link: verdicts, "
        "JUnit XML",
    )
    tst.add_argument("suite", help="suite name (configs/tests) or a .toml path")
    tst.add_argument(
        "--controller",
        type=link_choice,
        default="in-process",
        help="the link the cases run on (in-process), or fmu:PATH.fmu; every case is lock-step",
    )
    fmu_map_option(tst)
    tst.add_argument("--vehicle", help="the vehicle (default: the suite's)")
    controller_options(tst, default=None)
    bus_options(tst)
    tst.add_argument(
        "--answer-timeout",
        type=float,
        metavar="S",
        help="how long a tick waits for the ECU's answer, from its start (0.5 s; on can "
        "0.009 s: the period but the plant's step, as the contract gives an ECU on its clock)",
    )
    tst.add_argument(
        "--case", action="append", default=[], metavar="PATTERN", help="only these (fnmatch)"
    )
    tst.add_argument(
        "--xcp-a2l",
        type=Path,
        metavar="F",
        help="can: the ECU's A2L, for the cases that calibrate or measure over XCP (sil: the "
        "library's; without XCP those cases are skipped)",
    )
    tst.add_argument("--junit", type=Path, help="write JUnit XML here (one testcase per case)")
    tst.add_argument("--json", action="store_true", help="print one JSON object on stdout")

    sweep_parser(sub)

    fsm = sub.add_parser("fsm", help="print the controller's state machine (Mermaid text)")
    fsm.add_argument("--png", type=Path, help="also draw it to this PNG")

    bench = sub.add_parser("bench", help="time the plant step and the batch real-time factor")
    bench.add_argument("--vehicle", default="hstv-18t")
    bench.add_argument("--steps", type=int, default=20000, help="steps timed (20000)")
    bench.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    bench.add_argument(
        "--realtime",
        action="store_true",
        help="instead: the full tick at 100 Hz on the wall clock, quiet and with a CPU hog",
    )
    bench.add_argument(
        "--seconds", type=seconds, default=20.0, help="--realtime: seconds per run (20)"
    )
    return p


def race_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    race = sub.add_parser("race", help="virtual races: courses, campaigns, reports")
    race_sub = race.add_subparsers(dest="race_command", required=True, metavar="WHAT")
    run = race_sub.add_parser(
        "run", help="the automatic driver drives every law's laps of a course (headless)"
    )
    run.add_argument("--course", help="course name (configs/courses) or a .toml path")
    run.add_argument(
        "--laws",
        help="laws to compare, e.g. linear,progressive,hard-link; parameters as "
        "progressive:centre_to_lock_ratio=3",
    )
    run.add_argument("--laps", type=int, help="laps per law (2)")
    run.add_argument("--driver", default="auto", help="auto (the only headless driver)")
    run.add_argument(
        "--driver-config",
        default="auto",
        help="the automatic driver's parameters: configs/drivers name or a .toml path (auto)",
    )
    run.add_argument(
        "--campaign", type=Path, help="store in this SQLite file; an existing one is resumed"
    )
    run.add_argument(
        "--vehicle", default="hstv-18t", help="new campaign: the vehicle (a campaign keeps its own)"
    )
    run.add_argument(
        "--controller-config", help="controller name or .toml path whose law is varied (paper)"
    )
    run.add_argument(
        "--calibration", help="new campaign: the ECU's calibration (default: the vehicle's)"
    )
    run.add_argument("--seed", type=int, help="new campaign: seed of letters, order, noise")
    run.add_argument("--no-gyro", action="store_true", help="the vehicle has no yaw-rate gyro")
    run.add_argument(
        "--controller",
        type=lambda text: link_choice(text, ("in-process",)),
        default="in-process",
        help="in-process (the laws of --laws), or fmu:PATH.fmu: the FMU's own law drives the "
        "laps (no campaign, no --laws)",
    )
    fmu_map_option(run)
    run.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    rep = race_sub.add_parser("report", help="write a campaign's HTML report with plots")
    rep.add_argument("campaign", type=Path, help="the campaign's .sqlite file")
    rep.add_argument("--out", type=Path, help="HTML file (default: beside the campaign)")
    rep.add_argument(
        "--names", action="store_true", help="print the people's names (default: D1, D2, ...)"
    )
    rep.add_argument(
        "--sesoi",
        help="smallest differences of interest, e.g. score_s=0.5,rating=1 (lap time + "
        "penalties 0.2 s, ratings 1 point)",
    )
    chk = race_sub.add_parser(
        "analysis-check",
        help="the analysis's false-positive rate, power and coverage, by simulated studies "
        "made through the campaign API (exits 1 past the targets)",
    )
    chk.add_argument("--drivers", type=int, default=6, help="people per study (6)")
    chk.add_argument("--laps", type=int, default=5, help="laps per stint (5)")
    chk.add_argument("--interaction-sd", type=float, default=0.8, help="driver x law SD, s (0.8)")
    chk.add_argument(
        "--effect", type=float, default=0.0, help="law B slower than A and C by this, s (0)"
    )
    chk.add_argument("--dnf", type=int, default=0, help="DNF laps per study, at random (0)")
    chk.add_argument("--studies", type=int, default=300, help="simulated studies (300)")
    chk.add_argument("--seed", type=int, default=0, help="the draws' seed (0)")
    chk.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    st = race_sub.add_parser("status", help="who has driven what in a campaign, what is next")
    st.add_argument("campaign", type=Path, help="the campaign's .sqlite file")
    lim = race_sub.add_parser(
        "limit",
        help="per law, the highest entry speed the automatic driver gets through an open "
        "course without a penalty (bisection, several seeds)",
    )
    lim.add_argument("--course", help="an open course, e.g. double-lane-change")
    lim.add_argument("--laws", help="e.g. linear,progressive,hard-link")
    lim.add_argument(
        "--campaign",
        type=Path,
        help="instead: a campaign's course, laws, vehicle and controller; the limits are "
        "stored in it (the report ranks the automatic driver by them)",
    )
    lim.add_argument("--vehicle", default="hstv-18t")
    controller_options(lim)
    lim.add_argument("--driver-config", default="auto", help="the automatic driver (auto)")
    lim.add_argument("--low", type=float, default=10.0, help="lowest speed tried, km/h (10)")
    lim.add_argument("--high", type=float, default=80.0, help="highest speed tried, km/h (80)")
    lim.add_argument(
        "--tolerance", type=float, default=0.5, help="bisection stops at this, km/h (0.5)"
    )
    lim.add_argument("--seeds", type=int, default=3, help="driver noise draws per law (3)")
    lim.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    crs = race_sub.add_parser("course", help="describe a course, draw it")
    crs.add_argument("course", help="course name (configs/courses) or a .toml path")
    crs.add_argument("--png", type=Path, help="draw it to this PNG")


def sweep_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    sw = sub.add_parser(
        "sweep",
        help="many closed-loop runs on dask (a spec's design); `sweep report DIR` to look",
        description="hstv-hil sweep SPEC [--workers N | --scheduler tcp://HOST:PORT] [--out DIR]"
        " [--json] [--compare-serial K] [--case I];  hstv-hil sweep report DIR [--out F.html]"
        " [--metric M ...] [--x INPUT] [--y INPUT];  hstv-hil sweep case DIR I [--plot F.png]"
        " [--record F.mf4|F.csv]. docs/sweeps.md",
    )
    sw.add_argument("spec", help="a spec name (configs/sweeps) or .toml path; or: report, case")
    sw.add_argument("dir", nargs="?", type=Path, help="report, case: the sweep's output directory")
    sw.add_argument("index", nargs="?", type=int, help="case: the case's index (its row's index)")
    sw.add_argument("--plot", type=Path, help="case: draw its run as PNG")
    sw.add_argument(
        "--record",
        "--csv",
        type=Path,
        help="case: its run's every channel as .mf4 or .csv (steady-turn and scenario cases)",
    )
    workers_option(sw, default=os.cpu_count() or 1)
    sw.add_argument("--scheduler", help="an existing dask scheduler, tcp://HOST:PORT")
    sw.add_argument(
        "--out", type=Path, help="results directory (sweeps/<spec>); report: the HTML file"
    )
    sw.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    sw.add_argument(
        "--compare-serial",
        type=int,
        default=0,
        metavar="K",
        help="run K cases serially first, to report speedup_vs_serial",
    )
    sw.add_argument("--case", type=int, help="run this one case alone, here, and print it")
    sw.add_argument(
        "--allow-failures",
        type=float,
        default=0.0,
        metavar="F",
        help="exit 0 while at most this fraction of the cases run failed (0: any failure: 1)",
    )
    sw.add_argument(
        "--retry-failed",
        action="store_true",
        help="resume: run the cases that failed again (their failed rows are replaced)",
    )
    sw.add_argument(
        "--allow-code-change",
        action="store_true",
        help="resume although the code differs from the sweep's (recorded in sweep.json)",
    )
    sw.add_argument("--metric", action="append", help="report: a metric to plot (repeatable)")
    sw.add_argument("--x", help="report: the heat map's x input")
    sw.add_argument("--y", help="report: the heat map's y input")


def gears_option(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--gears",
        type=lambda text: tuple(g.strip() for g in text.split(",") if g.strip()),
        default=None,
        metavar="G,G",
        help=f"{what}, e.g. 2,R (default: every forward gear and R)",
    )


def workers_option(p: argparse.ArgumentParser, default: int) -> None:
    p.add_argument(
        "--workers",
        type=int,
        default=default,
        help=f"run the cases on a LocalCluster of N processes; 1: serially here ({default})",
    )


def controller_options(p: argparse.ArgumentParser, default: str | None = "paper") -> None:
    p.add_argument(
        "--controller-config",
        default=default,
        help="controller name (configs/controller) or a .toml path (paper)",
    )
    p.add_argument(
        "--calibration",
        help="the ECU's calibration (configs/calibration name or .toml; default: the one the "
        "vehicle file names, else the controller config's)",
    )


def integrator_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--rtol",
        type=float,
        default=1e-3,
        help="the plant's error tolerance per sub-step (1e-3, the real-time setting)",
    )
    p.add_argument(
        "--fixed-substeps",
        type=int,
        choices=range(1, 65),
        metavar="N",
        help="instead: N equal sub-steps a tick, no error control (for comparison)",
    )


FMU_HELP = "in-process, virtual-ecu, sil, can, or fmu:PATH.fmu (an FMI co-simulation FMU)"


def link_choice(text: str, kinds: tuple[str, ...] = LINKS) -> str:
    """A controller link's name, or fmu:PATH.fmu (docs/fmu.md)."""
    if text in kinds or text.startswith("fmu:"):
        return text
    raise argparse.ArgumentTypeError(
        f"invalid choice: {text!r} (choose from {', '.join(kinds)}, or fmu:PATH.fmu)"
    )


def fmu_map_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--fmu-map",
        type=Path,
        metavar="MAP.toml",
        help="--controller fmu:...: which FMU variables take and give which signals "
        "(default: those named like ours; docs/fmu.md)",
    )


def bus_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--interface",
        help="python-can interface (virtual, socketcan, pcan, kvaser, slcan, gs_usb, ixxat, "
        "vector, remote, ...), or 'config' for python-can's own can.ini / environment",
    )
    p.add_argument("--channel", help="interface channel (hstv for virtual)")
    p.add_argument("--bitrate", type=int, help="125000, 250000, 500000 (default), 1000000")
    p.add_argument(
        "--bus-config", help="a TOML file (or configs/can name) with a [can] section; flags win"
    )


LINK_HELP = """\
A command's age is the number of ticks since the sensor set it answers (its
SensorCounter echo) was sent: 0 at best in lock-step, 1 free-running. A command is late when
older than that, stale at --stale-ticks: then the fallback applies (hold: the stale command is
kept until --zero-after-ticks old, then the swashplate goes to 0; zero: at once). A tick is
link-down when no ECU command is applied (none yet, or h set to 0). The run's verdict fails
(exit 1) when no ECU answered or more than --max-link-loss % of the ticks were link-down."""


def link_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("CAN link", LINK_HELP)
    g.add_argument("--stale-ticks", type=int, default=2, metavar="N", help="stale at this age (2)")
    g.add_argument(
        "--fallback", choices=("hold", "zero"), default="hold", help="for a stale command (hold)"
    )
    g.add_argument(
        "--zero-after-ticks", type=int, default=3, metavar="N", help="hold: h = 0 at this age (3)"
    )
    g.add_argument(
        "--answer-timeout",
        type=float,
        metavar="S",
        help="lock-step: how long a tick waits for its answer while the link is up, from its "
        "start (0.009 s, the period but the plant's step, for an ECU on its own clock; 0.5 s "
        "in-process)",
    )
    for f in dataclasses.fields(LinkLimits):
        unit = f.metadata["unit"].replace("%", "%%")
        g.add_argument(
            limit_flag(f.name),
            type=float,
            default=f.default,
            metavar="MS" if f.metadata["unit"] == "ms" else "PCT",
            help=f"fail the run above this: {f.metadata['doc']} ({f.default:g} {unit})",
        )
    g.add_argument(
        "--json", action="store_true", help="print one JSON summary on stdout (the rest: stderr)"
    )


def session_options(p: argparse.ArgumentParser) -> None:
    controller_options(p)
    bus_options(p)
    g = p.add_argument_group("XCP", "measure and calibrate an ECU with XCP (sil, hil): docs/xcp.md")
    g.add_argument("--xcp-a2l", type=Path, metavar="F", help="the ECU's A2L (hstv.a2l)")
    g.add_argument(
        "--xcp-measure",
        metavar="NAMES",
        help="DAQ these measurements (comma-separated) on the step event into each --record .mf4",
    )
    g.add_argument(
        "--xcp-set",
        action="append",
        default=[],
        metavar="NAME=V@T",
        help="write a characteristic at simulated time T s (repeatable; each is an event)",
    )
    p.add_argument("--no-gyro", action="store_true", help="the vehicle has no yaw-rate gyro")
    p.add_argument(
        "--record",
        type=Path,
        action="append",
        default=[],
        help="record to this .mf4 or .csv, flushed every 0.5 s (repeatable)",
    )
    p.add_argument(
        "--log", type=Path, help="CAN links: log the bus (.blf, .asc, .log), flushed every 0.5 s"
    )
    link_options(p)
    p.add_argument(
        "--inject",
        action="append",
        default=[],
        metavar="RULE",
        help="CAN links: a fault, kind:key=value,... e.g. drop:message=ECU_Command,start_s=2,"
        "end_s=2.1 (repeatable; docs/bench.md)",
    )
    p.add_argument(
        "--overrun-policy",
        choices=("skip", "catch-up"),
        default="skip",
        help="after a missed tick: skip to the next slot, or catch up (skip)",
    )
