"""The paper's four-state machine (Fig. 8) as an explicit transition table.

Paper, "Operating algorithm of the curvilinear motion CS": start in ``straight``; the wheel
leaving neutral -> ``trn_default``; speed below the limit + neutral gear + turn-in-place
button (the "pivot conditions") -> ``trn_b2`` from ``straight`` or ``trn_default``; from
``trn_b2`` back to ``straight`` when the wheel is neutral and a pivot condition is lost;
``trn_default`` -> ``straight`` when the wheel is neutral. The paper's last transition reads
"trn_default -> trn_b2 ... similar to the condition for exiting trn_b2 to straight, but with
the wheel deviated"; that would duplicate the first trn_b2 entry with a contradicting guard, so
it is read as its mirror, ``trn_b2`` -> ``trn_default`` when a pivot condition is lost while the
wheel is turned (otherwise releasing the button mid-pivot with the wheel turned would leave
the machine stuck in trn_b2).

``trn_emergency`` (paper: "in case of sensor equipment failures") is entered from every state
on a detected sensor fault. The paper does not say how it is left; here only to ``straight``,
once the sensors have been healthy for the recovery time *and* the wheel is neutral, so the
steering law never changes under a driver who is holding a turn.

Rows are tried in order; the first whose source state and guard match fires. At most one
transition per 10 ms tick.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from hstv_hil.signals import Mode


@dataclass(frozen=True, slots=True)
class Conditions:
    """The FSM's inputs, evaluated once per tick."""

    wheel_turned: bool  # |alpha| beyond the dead zone
    pivot_allowed: bool  # speed below the limit, neutral gear, turn-in-place button held
    sensor_fault: bool  # a fault is detected now
    sensors_recovered: bool  # no fault for at least the recovery time


@dataclass(frozen=True)
class Transition:
    source: Mode
    target: Mode
    guard: Callable[[Conditions], bool]
    condition: str  # the guard in words (docs, diagram)


S, D, B2, E = Mode.STRAIGHT, Mode.TRN_DEFAULT, Mode.TRN_B2, Mode.TRN_EMERGENCY

TRANSITIONS: tuple[Transition, ...] = (
    *(
        Transition(m, E, lambda c: c.sensor_fault, "sensor fault")
        for m in (Mode.STRAIGHT, Mode.TRN_DEFAULT, Mode.TRN_B2)
    ),
    Transition(S, B2, lambda c: c.pivot_allowed, "pivot conditions"),
    Transition(S, D, lambda c: c.wheel_turned, "wheel turned"),
    Transition(D, B2, lambda c: c.pivot_allowed, "pivot conditions"),
    Transition(D, S, lambda c: not c.wheel_turned, "wheel neutral"),
    Transition(
        B2,
        S,
        lambda c: not c.wheel_turned and not c.pivot_allowed,
        "wheel neutral and a pivot condition lost",
    ),
    Transition(
        B2,
        D,
        lambda c: c.wheel_turned and not c.pivot_allowed,
        "wheel turned and a pivot condition lost",
    ),
    Transition(
        E,
        S,
        lambda c: c.sensors_recovered and not c.wheel_turned,
        "sensors healthy for the recovery time and wheel neutral",
    ),
)


def next_mode(mode: Mode, conditions: Conditions) -> Mode:
    for t in TRANSITIONS:
        if t.source is mode and t.guard(conditions):
            return t.target
    return mode


def mermaid() -> str:
    """The transition table as a Mermaid state diagram (docs/control.md)."""
    lines = ["stateDiagram-v2", f"    [*] --> {Mode.STRAIGHT.label}"]
    lines += [f"    {t.source.label} --> {t.target.label}: {t.condition}" for t in TRANSITIONS]
    return "\n".join(lines)
