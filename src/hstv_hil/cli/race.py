"""`hstv-hil race run | report | course`: virtual races (docs/races.md)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from hstv_hil.closedloop import mismatch_line
from hstv_hil.config import ConfigError
from hstv_hil.control.controller import load_controller
from hstv_hil.fmu.controller import FmuController, parse_link
from hstv_hil.race.campaign import Campaign, law_label, open_or_create
from hstv_hil.race.driver import AutoDriverConfig, load_driver
from hstv_hil.race.runner import drive_campaign
from hstv_hil.race.timing import LapResult
from hstv_hil.scenarios.course import load_course


def _lap_json(lap: LapResult) -> dict[str, Any]:
    out = dataclasses.asdict(lap)
    del out["path_x_m"], out["path_y_m"]
    out["total_s"] = lap.total_s
    return out


def cmd_race_run(args: argparse.Namespace) -> int:
    if args.driver != "auto":
        raise ConfigError(
            f"--driver {args.driver}: headless races are driven by the automatic driver "
            "(--driver auto); people drive in the GUI: hstv-hil gui --campaign FILE"
        )
    driver = load_driver(args.driver_config)
    if (fmu := parse_link(args.controller)) is not None:
        return _race_fmu(args, driver, FmuController(*fmu))
    with tempfile.TemporaryDirectory() as tmp:
        path = args.campaign or Path(tmp) / "campaign.sqlite"
        campaign = open_or_create(
            path,
            course=args.course,
            laws=args.laws,
            laps=args.laps,
            controller=args.controller_config,
            vehicle=args.vehicle,
            seed=args.seed,
            calibration=args.calibration,
        )
        with campaign:
            line = mismatch_line(campaign.vehicle(), campaign.controller()[1])
            if line is not None:
                print(f"hstv-hil: warning: {line}", file=sys.stderr)
            s = campaign.settings
            config, course = campaign.controller()[0], campaign.course()
            # a campaign file stays blind: its letters only (`race report` unblinds); a
            # throw-away campaign says which law each letter is
            blind = args.campaign is not None
            labels = {
                k: "" if blind else law_label(law, config.law) for k, law in campaign.laws.items()
            }

            def progress(letter: str, lap: LapResult) -> None:
                state = "" if lap.finished else "  DNF"
                name = f"{letter} {labels[letter]}".strip()
                print(
                    f"[{name}] lap {lap.lap}/{s.laps}: {lap.lap_time_s:.2f} s"
                    f" + {lap.penalty_s:.1f} s penalties ({lap.cones_hit} cones, "
                    f"{lap.gates_missed} gates missed, {lap.off_course_s:.1f} s off){state}",
                    file=sys.stderr,
                )

            drive_campaign(campaign, driver, gyro=not args.no_gyro, on_lap=progress)
            stints = {st.letter: st for st in campaign.stints(driver.name)}
            result = {
                "course": course.name,
                "course_length_m": round(course.length_m, 2),
                "laps_per_law": s.laps,
                "driver": driver.name,
                "controller": s.controller,
                "campaign": str(args.campaign) if args.campaign else None,
                "seed": s.seed,
                "laws": [
                    {
                        "letter": letter,
                        "law": labels[letter] or None,  # None: blind
                        "laps": [_lap_json(lap) for lap in stints[letter].laps],
                    }
                    for letter in sorted(stints)
                ],
            }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        _print_table(result)
    return 0


def _print_table(result: dict[str, Any]) -> None:
    print(f"{result['course']} ({result['course_length_m']} m), driver {result['driver']}")
    head = f"{'law':28s} {'lap':>3s} {'time s':>7s} {'pen s':>6s} {'total s':>7s} {'cones':>5s}"
    head += f" {'gates':>5s} {'off s':>5s} {'dev m':>5s} {'rev/min':>7s} {'ay m/s2':>7s}"
    print(head)
    for law in result["laws"]:
        for lap in law["laps"]:
            m = lap["measures"]
            print(
                f"{law['letter'] + ' ' + (law['law'] or ''):28s} {lap['lap']:3d} "
                f"{lap['lap_time_s']:7.2f}"
                f" {lap['penalty_s']:6.1f} {lap['total_s']:7.2f} {lap['cones_hit']:5d}"
                f" {lap['gates_missed']:5d} {lap['off_course_s']:5.1f}"
                f" {m['path_deviation_rms_m']:5.2f} {m['steering_reversals_per_min']:7.1f}"
                f" {m['lateral_accel_peak_m_s2']:7.2f}"
            )
    print("mean per law (hstv-hil race report draws them with confidence intervals):")
    for law in result["laws"]:
        laps = law["laps"]
        if not laps:
            continue
        total = sum(lap["total_s"] for lap in laps) / len(laps)
        cones = sum(lap["cones_hit"] for lap in laps) / len(laps)
        dev = sum(lap["measures"]["path_deviation_rms_m"] for lap in laps) / len(laps)
        print(
            f"  {law['letter']} {law['law'] or '':26s} total {total:7.2f} s, {cones:.1f} cones "
            f"a lap, path deviation {dev:.2f} m RMS, {len(laps)} laps"
        )


def cmd_race_report(args: argparse.Namespace) -> int:
    from hstv_hil.race.report import write_report

    out = args.out or args.campaign.with_suffix(".html")
    sesoi = _sesoi(args.sesoi)
    with Campaign.open(args.campaign) as campaign:
        write_report(campaign, out, sesoi, real_names=args.names)
    print(f"wrote {out}")
    return 0


def cmd_race_analysis_check(args: argparse.Namespace) -> int:
    from hstv_hil.cli.batch import percent_printer
    from hstv_hil.race.check import Truth, run_check, verdict_failures

    if args.studies < 1:
        raise ConfigError(f"--studies {args.studies}: need at least 1")
    truth = Truth(
        drivers=args.drivers,
        laps=args.laps,
        interaction_sd=args.interaction_sd,
        effect=args.effect,
        dnf=args.dnf,
    )
    out = run_check(truth, args.studies, args.seed, percent_printer("studies"))
    failures = verdict_failures(out)
    out["failures"] = failures
    for line in failures:
        print(f"hstv-hil: race analysis-check: FAIL {line}", file=sys.stderr)
    if args.json:
        print(json.dumps(out))
        return 1 if failures else 0
    print(
        f"{args.studies} synthetic studies: {args.drivers} drivers x 3 laws x {args.laps} laps, "
        f"driver x law SD {args.interaction_sd} s, law B {args.effect} s slower, "
        f"{args.dnf} DNF laps each"
    )
    for key in ("false_positive_rate", "worded_without_a_difference", "power", "coverage",
                "rating_false_positive_rate"):  # fmt: skip
        r = out[key]
        text = (
            "no such pairs"
            if r["rate"] is None
            else (f"{r['rate']:.3f} [{r['low']:.3f}, {r['high']:.3f}] of {r['n']} pairs")
        )
        print(f"  {key:28s} {text}")
    print(f"  {'PASS' if not failures else 'FAIL'}")
    return 1 if failures else 0


def _sesoi(text: str | None) -> dict[str, float]:
    """``score_s=0.5,rating=1`` -> the smallest differences of interest (defaults otherwise)."""
    from hstv_hil.race.analysis import DEFAULT_SESOI

    out = dict(DEFAULT_SESOI)
    for item in filter(None, (text or "").split(",")):
        key, _, value = item.partition("=")
        if key.strip() not in DEFAULT_SESOI:
            raise ConfigError(f"--sesoi {item!r}: the keys are {', '.join(DEFAULT_SESOI)}")
        try:
            number = float(value)
        except ValueError:
            raise ConfigError(f"--sesoi {item!r}: {value!r} is not a number") from None
        if not number > 0:
            raise ConfigError(f"--sesoi {item!r}: must be > 0")
        out[key.strip()] = number
    return out


def cmd_race_course(args: argparse.Namespace) -> int:
    course = load_course(args.course)
    c = course.config
    kind = "closed circuit" if course.closed else "open course"
    print(f"{course.name}: {c.description}")
    print(
        f"  {kind}, {course.length_m:.1f} m, gear {c.gear}, {c.speed_kmh:g} km/h, "
        f"{course.cones.shape[0]} cones, time limit {c.time_limit_s:g} s"
    )
    for g in course.gates:
        print(f"  {g.kind:12s} {g.name:28s} at {g.at_m:7.1f} m, {2 * g.half_width_m:.2f} m wide")
    if args.png:
        from hstv_hil.race.plots import course_figure

        course_figure(course, args.png)
        print(f"wrote {args.png}")
    return 0


def cmd_race_status(args: argparse.Namespace) -> int:
    """Who has driven what: per driver, each stint's laps and rating, and what is next."""
    with Campaign.open(args.campaign) as campaign:
        s = campaign.settings
        print(
            f"{args.campaign}: course {s.course}, {len(campaign.laws)} laws, {s.laps} laps each,"
            f" controller {s.controller}"
        )
        if (warning := campaign.balance()) is not None:
            print(f"  warning: {warning}")
        for driver in campaign.drivers():
            kind = " (automatic)" if campaign.is_automatic(driver) else ""
            print(f"  {driver}{kind}")
            counted = {}
            for st in campaign.stints(driver):
                rated = "rated" if st.rating else ("-" if kind else "not rated")
                restarts = sum(lap.restarted for lap in st.laps)
                counted[st.letter] = len(st.laps) - restarts
                more = f" (+{restarts} restarted)" if restarts else ""
                print(
                    f"    {st.position}. law {st.letter}: {counted[st.letter]}/{s.laps} laps"
                    f"{more}, {rated}"
                )
            todo = campaign.next_stint(driver)
            if todo is None:
                print("    done")
            elif counted.get(todo[0], 0) >= s.laps:
                print(f"    next: rate law {todo[0]}")
            else:
                print(f"    next: law {todo[0]}, lap {counted.get(todo[0], 0) + 1}")
    return 0


def _race_fmu(args: argparse.Namespace, driver: AutoDriverConfig, fmu: FmuController) -> int:
    """``race run --controller fmu:PATH``: the automatic driver's laps with the FMU steering
    (its own law): no campaign, no laws to compare."""
    from hstv_hil.model.params import load_vehicle
    from hstv_hil.race.runner import run_stint

    if args.campaign is not None or args.laws:
        fmu.close()
        raise ConfigError("race run --controller fmu:...: the FMU is the law; no --campaign/--laws")
    if not args.course:
        fmu.close()
        raise ConfigError("race run --controller fmu:...: which course? (--course C)")
    vehicle, course = load_vehicle(args.vehicle), load_course(args.course)
    config, cal = load_controller(args.controller_config or "paper")
    laps = args.laps or 2

    def progress(lap: LapResult) -> None:
        state = "" if lap.finished else "  DNF"
        print(f"[{fmu.path.name}] lap {lap.lap}/{laps}: {lap.lap_time_s:.2f} s + "
              f"{lap.penalty_s:.1f} s penalties ({lap.cones_hit} cones, {lap.gates_missed} "
              f"gates missed){state}", file=sys.stderr)  # fmt: skip

    try:
        results = run_stint(vehicle, config, cal, config.law, course, laps, driver,
                            gyro=not args.no_gyro, on_lap=progress, source=fmu)  # fmt: skip
    finally:
        fmu.close()
    out = {
        "course": course.name,
        "controller": str(fmu.path),
        "driver": driver.name,
        "laps": [dataclasses.asdict(r) for r in results],
        "finished": sum(r.finished for r in results),
    }
    if args.json:
        print(json.dumps(out))
    else:
        for r in results:
            state = "finished" if r.finished else "DNF"
            print(f"  lap {r.lap}: {r.lap_time_s:.2f} s + {r.penalty_s:.1f} s ({state})")
    return 0


def cmd_race_limit(args: argparse.Namespace) -> int:
    from hstv_hil.cli.batch import controller_for
    from hstv_hil.config import build
    from hstv_hil.model.params import load_vehicle
    from hstv_hil.race.campaign import check_laws, parse_laws
    from hstv_hil.race.limit import LimitSettings, SeedLimit, law_limits, ranked

    fields = {
        "low_kmh": args.low,
        "high_kmh": args.high,
        "tolerance_kmh": args.tolerance,
        "seeds": args.seeds,
    }
    settings = build(LimitSettings, fields, "race limit")
    driver = load_driver(args.driver_config)
    campaign = None
    if args.campaign is not None:  # its vehicle, controller, course and laws (by letter)
        if args.course or args.laws:
            raise ConfigError("race limit --campaign F: the campaign names course and laws")
        campaign = Campaign.open(args.campaign)
        vehicle, (config, cal), course = (
            campaign.vehicle(),
            campaign.controller(),
            campaign.course(),
        )
        letters = {law_label(law, config.law): k for k, law in campaign.laws.items()}
        named = {name: campaign.laws[k] for name, k in letters.items()}
    else:
        if not (args.course and args.laws):
            raise ConfigError("race limit: give --course and --laws (or --campaign F)")
        vehicle = load_vehicle(args.vehicle)
        config, cal = controller_for(args, vehicle)
        course = load_course(args.course)
        laws = parse_laws(args.laws, config.law)
        check_laws(laws)
        named = {law_label(law, config.law): law for law in laws}
        letters = {}

    def progress(name: str, seed: SeedLimit) -> None:
        value = (
            f"none ({seed.why_none})" if seed.limit_kmh is None else f"{seed.limit_kmh:.2f} km/h"
        )
        cap = " (clean at --high: above the search)" if seed.capped else ""
        print(
            f"  [{name}] seed {seed.seed}: limit {value}{cap}, {len(seed.tried)} runs",
            file=sys.stderr,
            flush=True,
        )

    try:
        limits = law_limits(vehicle, config, cal, named, course, driver, settings, progress)
        if campaign is not None:
            name = campaign.add_driver(driver.name, automatic=True)
            campaign.keep_auto_driver(name, dataclasses.asdict(driver))
            campaign.keep_limits(name, {letters[lim.law]: lim.to_json() for lim in limits})
    finally:
        if campaign is not None:
            campaign.close()
    result = {
        "course": course.name,
        "vehicle": vehicle.name,
        "driver": driver.name,
        "search_kmh": [settings.low_kmh, settings.high_kmh],
        "laws": {
            lim.law: lim.to_json() | ({"letter": letters[lim.law]} if letters else {})
            for lim in limits
        },
    }
    order = ranked(result["laws"])  # type: ignore[arg-type]
    result["ranking"] = [name for name, _ in order]
    if args.json:
        print(json.dumps(result))
        return 0
    print(
        f"Limit test on {course.name} ({vehicle.name}, automatic driver {driver.name}, "
        f"{settings.seeds} seeds, bisection to {settings.tolerance_kmh:g} km/h)"
    )
    print(f"  {'law':28s} {'limit km/h':>10s} {'spread':>7s} {'path rms m':>10s} {'peak ay':>8s}")
    for name, row in order:
        print(
            f"  {name:28s} {row['limit_kmh']:10.2f} {row['limit_kmh_spread']:7.2f} "
            f"{row['path_error_rms_m']:10.3f} {row['peak_ay_m_s2']:8.2f}"
        )
    for name, row in result["laws"].items():  # type: ignore[attr-defined]
        if row["no_limit"]:
            print(f"  {name:28s} no limit: {'; '.join(row['no_limit'])}")
    return 0
