"""The expectation language: what parses, what is refused (one line), and how a window is
judged, on hand-made signals whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest

from hstv_hil.config import ConfigError, build
from hstv_hil.verify.acceptance.expect import Check, Expectation, judge
from hstv_hil.verify.acceptance.runner import known_name, signal_values

T = np.round(np.arange(1, 301) * 0.01, 2)  # 3 s of ticks, the record's t_s


def signals(**overrides: np.ndarray) -> dict[str, np.ndarray]:
    zeros = np.zeros_like(T)
    cols = {
        "t_s": T,
        "tick": np.arange(1, len(T) + 1, dtype=float),
        "command_age_ticks": zeros,
        "pump_h_cmd": zeros,
        "curvature_req_1_m": zeros,
        "curvature_actual_1_m": zeros,
        "curvature_theoretical_1_m": zeros,
        "pressure_pr_pa": zeros + 2e6,
        "pressure_ret_pa": zeros + 1.5e6,
        "speed_m_s": zeros,
        "drive_wheel_left_rad_s": zeros,
        "drive_wheel_right_rad_s": zeros,
        "steering_angle_deg": zeros,
        "mode": zeros,
        "fault": zeros,
    }
    cols.update(overrides)
    return signal_values(cols, {"straight": 0.0, "trn_emergency": 3.0, "relief_pa": 4e7})


def verdict(text: str, values: dict[str, np.ndarray], **fields: object) -> str | None:
    exp = build(Expectation, {"check": text, **fields})
    return judge(exp, Check(text, known_name), values, T)


def test_within_finds_the_first_tick_and_says_what_was_seen_when_late() -> None:
    mode = np.where(T >= 1.5, 3.0, 0.0)
    v = signals(mode=mode)
    assert verdict("mode == trn_emergency", v, kind="within", from_s=1.45, within_s=0.05) is None
    late = verdict("mode == trn_emergency", v, kind="within", from_s=1.4, within_s=0.05)
    assert late is not None
    assert "never true" in late and "1.45 s" in late and "mode = straight" in late


def test_within_hold_fails_when_the_condition_drops_out() -> None:
    mode = np.where((T >= 1.0) & (T < 1.2), 3.0, 0.0)
    msg = verdict(
        "mode == trn_emergency", signals(mode=mode), kind="within", from_s=1.0, hold_s=0.5
    )
    assert msg is not None and "false again at 1.20 s" in msg


def test_always_and_never_name_the_first_offending_tick_and_count() -> None:
    h = np.where((T > 2.0) & (T <= 2.1), 0.5, 0.0)
    v = signals(pump_h_cmd=h)
    assert verdict("abs(h) <= 0.1", v, to_s=2.0) is None
    msg = verdict("abs(h) <= 0.1", v, from_s=1.0)
    assert msg is not None and "false at 2.01 s (10 of 201 ticks)" in msg and "h = 0.5" in msg
    never = verdict("h > 0.4", v, kind="never")
    assert never is not None and "true at 2.01 s" in never


def test_constants_aliases_chained_comparisons_and_nan() -> None:
    v = signals()
    assert verdict("line_pressure_pa == 2e6 and line_pressure_pa < relief_pa", v) is None
    assert verdict("0 <= speed_kmh < 1", v) is None
    assert verdict("not (mode == trn_emergency)", v) is None
    nan = signals(pump_h_cmd=np.full_like(T, np.nan))
    assert verdict("h <= 0 or h > 0", nan) is not None, "NaN satisfies no ordering"
    assert verdict("h <= 1", nan) is not None


def test_a_window_the_run_does_not_reach_is_a_failure_not_a_pass() -> None:
    v = signals()
    assert "before the window does" in (verdict("h == 0", v, from_s=1.0, to_s=5.0) or "")
    assert "before the window" in (
        verdict("h == 0", v, kind="within", from_s=4.0, within_s=0.1) or ""
    )


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("mode ==", "not an expression"),
        ("speed", "'speed' is no signal or constant"),
        ("__import__('os')", "only abs, min and max"),
        ("h.real > 0", "Attribute is not allowed"),
        ("h > 'a'", "Constant is not allowed"),
        ("abs(h, 1) > 0", "abs(x), min(a, b), max(a, b)"),
        ("[h] == 0", "List is not allowed"),
    ],
)
def test_bad_expressions_are_one_line_errors(text: str, words: str) -> None:
    with pytest.raises(ConfigError) as info:
        Check(text, known_name)
    assert words in str(info.value) and "\n" not in str(info.value)


def test_a_number_is_not_a_condition() -> None:
    with pytest.raises(ConfigError, match="is a number, not a condition"):
        Check("h + 1", known_name).evaluate(signals())


def test_expectation_fields_are_checked() -> None:
    with pytest.raises(ConfigError, match="kind = 'sometimes'"):
        build(Expectation, {"check": "h == 0", "kind": "sometimes"})
    with pytest.raises(ConfigError, match=r"to_s = 1\.0: must be > from_s"):
        build(Expectation, {"check": "h == 0", "from_s": 2.0, "to_s": 1.0})


def test_a_division_by_zero_is_undefined_and_fails_never_passes() -> None:
    """`x / 0 > 1` is inf > 1, true: an expectation must not pass on arithmetic that gives no
    number (issue 26). Undefined ticks fail whatever the kind, with the tick named."""
    v = signals()  # speed 0 everywhere
    for kind in ("always", "never"):
        msg = verdict("pump_h_cmd / speed_m_s < 1", v, kind=kind)
        assert msg is not None and f"undefined at {T[0]:.2f} s" in msg and "division by" in msg
    late = signals(speed_m_s=np.where(T >= 1.0, 0.0, 2.0))
    msg = verdict("1 / speed_m_s > 0", late)
    assert msg is not None and "undefined at 1.00 s" in msg
    assert verdict("1 / speed_m_s > 0", late, to_s=0.5) is None  # outside the window: fine


def test_on_can_every_window_allows_one_tick_of_ecu_latency() -> None:
    """An ECU on its own clock answers 0-10 ms after a set: on ``can`` each window starts
    (or, for within, ends) a tick later; the simulated-clock links are judged exactly."""
    from hstv_hil.verify.acceptance.expect import Expectation
    from hstv_hil.verify.acceptance.runner import CAN_LATENCY_S, allow_latency

    within = Expectation(
        check="mode == straight", kind="within", from_s=1.0, within_s=0.02, hold_s=0.5
    )
    always = Expectation(check="mode == straight", from_s=1.01, to_s=2.0)
    whole = Expectation(check="mode == straight")
    assert allow_latency(within, "sil") is within and allow_latency(always, "in-process") is always
    on_can = allow_latency(within, "can")
    assert on_can.within_s == 0.02 + CAN_LATENCY_S and on_can.hold_s == 0.5 - CAN_LATENCY_S
    assert allow_latency(always, "can").from_s == 1.01 + CAN_LATENCY_S
    assert allow_latency(whole, "can").from_s == 2 * CAN_LATENCY_S  # the first row's may be late


def test_the_h_rate_counts_the_ecus_own_steps() -> None:
    """A late answer held for a tick (age 1), then the next on time: the applied h moves two
    of the ECU's rate-limited steps in one tick, which is the ECU's rate, not twice it."""
    h = np.arange(len(T)) * 0.003  # the ECU at a 0.3 /s rate limit, a step each tick
    age = np.zeros_like(T)
    held = h.copy()
    held[100], age[100] = h[99], 1.0  # the answer to set 100 late: set 99's command applied
    values = signals(pump_h_cmd=held, command_age_ticks=age)
    check = "abs(h_rate_per_s) <= 0.3 + 1e-6"
    assert verdict(check, values, kind="always") is None
    values = signals(pump_h_cmd=held)  # the same h with no age to explain the hold: too fast
    assert "h_rate_per_s = 0.6" in str(verdict(check, values, kind="always"))
