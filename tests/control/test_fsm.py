"""The state machine: every transition of the table, and every condition that blocks one."""

from __future__ import annotations

import pytest

from hstv_hil.control.fsm import TRANSITIONS, Conditions, mermaid, next_mode
from hstv_hil.signals import Mode

S, D, B2, E = Mode.STRAIGHT, Mode.TRN_DEFAULT, Mode.TRN_B2, Mode.TRN_EMERGENCY


def cond(
    turned: bool = False, pivot: bool = False, fault: bool = False, recovered: bool = True
) -> Conditions:
    return Conditions(
        wheel_turned=turned, pivot_allowed=pivot, sensor_fault=fault, sensors_recovered=recovered
    )


# (from, conditions, expected, why)
CASES = [
    # straight
    (S, cond(), S, "nothing happens: stay"),
    (S, cond(turned=True), D, "wheel leaves neutral"),
    (S, cond(pivot=True), B2, "pivot conditions"),
    (S, cond(turned=True, pivot=True), B2, "pivot conditions win over the turned wheel"),
    (S, cond(fault=True, recovered=False), E, "sensor fault"),
    (S, cond(turned=True, pivot=True, fault=True, recovered=False), E, "fault wins over all"),
    # trn_default
    (D, cond(turned=True), D, "wheel still turned: stay"),
    (D, cond(), S, "wheel back to neutral"),
    (D, cond(turned=True, pivot=True), B2, "pivot conditions while turning"),
    (D, cond(pivot=True), B2, "pivot conditions with the wheel neutral"),
    (D, cond(turned=True, fault=True, recovered=False), E, "sensor fault"),
    # trn_b2
    (B2, cond(pivot=True), B2, "button held, wheel neutral: stay"),
    (B2, cond(turned=True, pivot=True), B2, "pivoting: stay"),
    (B2, cond(), S, "wheel neutral and a pivot condition lost"),
    (B2, cond(turned=True), D, "wheel turned and a pivot condition lost"),
    (B2, cond(pivot=True, fault=True, recovered=False), E, "sensor fault"),
    # trn_emergency
    (E, cond(fault=True, recovered=False), E, "fault persists: stay"),
    (E, cond(recovered=False), E, "fault gone but not for the recovery time: stay"),
    (E, cond(turned=True, recovered=True), E, "recovered but the wheel is turned: stay"),
    (E, cond(pivot=True, recovered=False), E, "no way out to trn_b2 directly"),
    (E, cond(recovered=True), S, "recovered and wheel neutral"),
    (E, cond(recovered=True, pivot=True), S, "recovery always goes through straight"),
]


@pytest.mark.parametrize(("source", "conditions", "expected", "why"), CASES)
def test_transition(source: Mode, conditions: Conditions, expected: Mode, why: str) -> None:
    assert next_mode(source, conditions) is expected, why


def test_every_table_row_is_exercised_by_a_case() -> None:
    fired = {(src, exp) for src, _c, exp, _w in CASES if src is not exp}
    assert {(t.source, t.target) for t in TRANSITIONS} == fired


def test_paper_transitions_and_no_others() -> None:
    """Exactly the paper's transitions (with trn_b2 -> trn_default read as in fsm.py), plus
    the emergency state's entry from each state and its single exit."""
    pairs = {(t.source, t.target) for t in TRANSITIONS}
    paper = {(S, D), (S, B2), (D, B2), (B2, S), (D, S), (B2, D)}
    emergency = {(S, E), (D, E), (B2, E), (E, S)}
    assert pairs == paper | emergency


def test_mermaid_lists_every_transition() -> None:
    text = mermaid()
    assert text.startswith("stateDiagram-v2")
    for t in TRANSITIONS:
        assert f"{t.source.label} --> {t.target.label}: {t.condition}" in text
