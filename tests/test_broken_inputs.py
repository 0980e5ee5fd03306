"""No tracebacks: every python-can backend name, a corpus of broken config files of every
kind, broken recordings and bus logs given to `replay`, and absurd `--inject` rules each give
one line on stderr and exit code 2."""

from __future__ import annotations

from pathlib import Path

import can
import pytest

from hstv_hil.cli import main
from hstv_hil.config import resolve

BAD_UTF8 = b'name = "caf\xe9"\n'


def one_line_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, (argv, err)
    assert len(err) == 1 and err[0].startswith("hstv-hil: error: "), (argv, err)
    return err[0]


@pytest.mark.parametrize("interface", sorted(set(can.VALID_INTERFACES) - {"virtual"}))
def test_every_python_can_backend_without_its_hardware_is_one_line(
    interface: str, capsys: pytest.CaptureFixture[str]
) -> None:
    line = one_line_error(
        ["ecu", "--interface", interface, "--channel", "hstv-none", "--seconds", "0"], capsys
    )
    assert repr(interface) in line


def test_the_virtual_backend_opens(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ecu", "--interface", "virtual", "--channel", "walk", "--seconds", "0"]) == 0


def shipped(kind: str, name: str) -> str:
    return resolve(kind, name).read_text()


# (what the file is for, how to pass it, a good file's text to break)
CONFIG_KINDS = {
    "vehicle": (["simulate", "s-manoeuvre", "--vehicle"], shipped("vehicle", "hstv-18t")),
    "scenario": (["simulate"], shipped("scenarios", "s-manoeuvre")),
    "controller": (
        ["simulate", "s-manoeuvre-steering", "--controller", "in-process", "--controller-config"],
        shipped("controller", "paper"),
    ),
    "calibration": (
        ["simulate", "s-manoeuvre-steering", "--controller", "in-process", "--calibration"],
        shipped("calibration", "hstv-18t"),
    ),
    "bus": (["ecu", "--seconds", "0", "--bus-config"], shipped("can", "virtual")),
    "course": (["race", "course"], shipped("courses", "slalom")),
    "driver": (
        ["race", "run", "--course", "slalom", "--laws", "linear", "--driver-config"],
        shipped("drivers", "auto"),
    ),
}


def breakages(text: str) -> dict[str, bytes]:
    """Ways a config file is broken: encoding, syntax, and wrong types at every level."""
    lines = [line for line in text.splitlines() if line and not line.startswith("#")]
    first_key = next(line.split("=")[0].strip() for line in lines if "=" in line)
    first_table = next((line for line in lines if line.startswith("[")), None)
    if first_table is None:  # a flat file: its first key becomes a table and a nested one
        table_broken = text.replace(f"{first_key} =", f"[{first_key}]\nx =", 1)
        nested_broken = text.replace(f"{first_key} =", f"{first_key} = {{deep = [1]}}\n#", 1)
    else:
        name = first_table.strip("[]")
        table_broken = text.replace(first_table, f"{name} = 3\n[{name}_moved]", 1)
        nested_broken = text.replace(first_table, f"{first_table}\nextra = {{deep = [1]}}", 1)
    return {
        "not-utf8": BAD_UTF8 + text.encode(),
        "syntax": text.encode() + b"\n[[[\n",
        "empty": b"",
        "binary": bytes(range(256)),
        "top-level-wrong-type": f"{first_key} = [[1], {{a = 2}}]\n".encode()
        + text.replace(f"{first_key} =", "#", 1).encode(),
        "table-is-a-number": table_broken.encode(),
        "nested-wrong-type": nested_broken.encode(),
    }


EVERY_FIELD_DEFAULTED = ("controller", "driver")
CASES = [(kind, how) for kind in CONFIG_KINDS for how in breakages(CONFIG_KINDS[kind][1])]


@pytest.mark.parametrize(("kind", "how"), CASES, ids=[f"{k}-{h}" for k, h in CASES])
def test_a_broken_config_file_is_one_line(
    kind: str, how: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv, text = CONFIG_KINDS[kind]
    path = tmp_path / f"broken-{kind}.toml"
    path.write_bytes(breakages(text)[how])
    if how == "empty" and kind in EVERY_FIELD_DEFAULTED:
        assert main([*argv, str(path)]) == 0  # an empty file is the defaults: not broken
        return
    one_line_error([*argv, str(path)], capsys)


@pytest.fixture(scope="module")
def good_recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One short lock-step run over the software ECU: an MF4, a CSV, a BLF and an ASC."""
    d = tmp_path_factory.mktemp("recordings")
    out = {s: d / f"run.{s}" for s in ("mf4", "csv", "blf", "asc")}
    argv = ["run", "step-steer-wheel", "--controller", "virtual-ecu"]
    for suffix in ("mf4", "csv"):
        argv += ["--record", str(out[suffix])]
    assert main([*argv, "--log", str(out["blf"])]) == 0
    assert (
        main(["run", "step-steer-wheel", "--controller", "virtual-ecu", "--log", str(out["asc"])])
        == 0
    )
    return out


def broken_recordings(good: dict[str, Path]) -> dict[str, bytes]:
    out: dict[str, bytes] = {}
    for suffix, path in good.items():
        data = path.read_bytes()
        out[f"empty.{suffix}"] = b""
        out[f"torn-header.{suffix}"] = data[:40]
        out[f"random.{suffix}"] = bytes((i * 7919) % 256 for i in range(5000))
    out["foreign.csv"] = b"time,voltage\n0.0,12.1\n0.1,12.2\n"
    out["foreign.asc"] = (
        b"date Wed Dec 16 10:00:00.000 am 2026\nbase hex  timestamps absolute\n"
        b"   0.010000 1  123             Rx   d 2 01 02\n"
    )
    out["unknown.txt"] = b"hello\n"
    return out


BROKEN_NAMES = [
    *(
        f"{kind}.{s}"
        for s in ("mf4", "csv", "blf", "asc")
        for kind in ("empty", "torn-header", "random")
    ),
    "foreign.csv",
    "foreign.asc",
    "unknown.txt",
]


@pytest.mark.parametrize("name", BROKEN_NAMES)
def test_a_broken_recording_given_to_replay_is_one_line(
    name: str,
    good_recordings: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    capsys.readouterr()
    path = tmp_path / name
    path.write_bytes(broken_recordings(good_recordings)[name])
    one_line_error(["replay", str(path), "--plot", str(tmp_path / "p.png")], capsys)


@pytest.mark.parametrize("suffix", ["csv", "blf", "asc"])
def test_a_recording_cut_off_mid_write_is_read_up_to_the_cut(
    suffix: str,
    good_recordings: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """What a killed run leaves (MF4 excepted: its blocks are written whole)."""
    data = good_recordings[suffix].read_bytes()
    path = tmp_path / f"cut.{suffix}"
    path.write_bytes(data[: len(data) // 3 + 5])  # + 5: mid-row, mid-container
    capsys.readouterr()
    assert main(["replay", str(path), "--plot", str(tmp_path / "p.png")]) == 0
    out = capsys.readouterr().out
    ticks = int(out.split(": ", 1)[1].split()[0 if suffix == "csv" else 2])
    assert 50 < ticks < 300  # a third of the 400 ticks, give or take the header and packing


@pytest.mark.parametrize(
    "rule",
    [
        "garbage:count=-5",
        "garbage:count=2000",
        "delay:message=ECU_Command,ticks=-2",
        "delay:message=ECU_Command,ticks=1e9",
        "drop:message=ECU_Command,start_s=-1",
        "drop:message=ECU_Command,start_s=nan",
        "drop:message=ECU_Command,start_s=3,end_s=2",
        "explode",
        ":",
    ],
)
def test_an_absurd_inject_rule_is_one_line(rule: str, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["run", "step-steer-wheel", "--controller", "virtual-ecu", "--inject", rule]
    one_line_error(argv, capsys)


def test_an_inject_rule_that_overloads_the_bus_warns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [
        "run",
        "step-steer-wheel",
        "--controller",
        "virtual-ecu",
        "--inject",
        "garbage:count=100,start_s=1,end_s=1.05",
    ]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "warning: --inject garbage: 100 frames a tick plus the link's 4 is 266 %" in err


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["bus", "serve", "--seconds", "-1"], "must be a number of seconds >= 0"),
        (["ecu", "--seconds", "-0.5"], "must be a number of seconds >= 0"),
    ],
)
def test_quirky_arguments_are_one_line(
    argv: list[str], words: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        code = main(argv)
        raise SystemExit(code)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


def test_an_inject_key_given_twice_is_refused() -> None:
    from hstv_hil.canbus.inject import parse_rule
    from hstv_hil.config import ConfigError

    with pytest.raises(ConfigError, match="start_s is given twice"):
        parse_rule("drop:message=ECU_Command,start_s=1,start_s=2,end_s=3")


def test_an_absurd_slip_correction_is_refused(tmp_path: Path) -> None:
    from hstv_hil.config import ConfigError, build, read_toml
    from hstv_hil.control.calibration import Calibration

    data = read_toml(resolve("calibration", "hstv-18t"))
    data["slip_correction"] = 1e300
    with pytest.raises(ConfigError, match="slip_correction"):
        build(Calibration, data)
