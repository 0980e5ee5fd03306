"""Named slots of the plant's float64 vectors: state, input and auxiliary outputs."""

from __future__ import annotations

from enum import IntEnum


class S(IntEnum):
    """State vector. Body frame: x forward, y left, z up; positive yaw = turning left."""

    VX = 0  # m/s, longitudinal velocity of the centre of mass
    VY = 1  # m/s, lateral velocity
    WZ = 2  # rad/s, yaw rate
    W_ICE = 3  # rad/s, engine
    W_CAR = 4  # rad/s, carriers of the summing planetaries (gearbox output)
    W_M = 5  # rad/s, HSSM motor (> 0 speeds up the right track: left turn)
    P_PR = 6  # Pa, "pressure" line (high when the pump delivers with e_p > 0)
    P_RET = 7  # Pa, "return" line
    E_P = 8  # -, swashplate position e_p in [-1, 1]
    X = 9  # m, ground-frame position
    Y = 10  # m
    THETA = 11  # rad, heading


N_STATE = len(S)
#: States whose derivatives depend on them: everything but the ground-frame position and heading.
N_DYN = int(S.X)


class U(IntEnum):
    """Input vector, held constant over one step."""

    ACCEL = 0  # accelerator pedal 0..1
    BRAKE = 1  # service brake 0..1
    GB_BRAKE = 2  # gearbox output-shaft brake 0..1
    PUMP_H = 3  # swashplate command h in [-1, 1] (clipped)
    GEAR_RATIO = 4  # gearbox ratio of the engaged gear, 0 in neutral
    STARTER = 5  # > 0.5: the starter cranks the engine (and it is fuelled again after a stall)
    ENGINE_ON = 6  # set by the plant, not the driver: 0 after a stall until the starter runs


N_INPUT = len(U)


class A(IntEnum):
    """Auxiliary outputs computed with the derivatives (sensors, forces, power terms)."""

    W_DW_L = 0  # rad/s drive wheels
    W_DW_R = 1
    AX = 2  # m/s^2 acceleration of the centre of mass in body axes
    AY = 3
    FX_SUM = 4  # N, sum of longitudinal contact forces
    FY_SUM = 5  # N, sum of lateral contact forces
    MZ_CONTACT = 6  # N m, yaw moment of the contact forces (incl. turning resistance)
    FX_LEFT = 7  # N, longitudinal contact force on the left track
    FX_RIGHT = 8
    RZ_LEFT = 9  # N, vertical load of the left track
    RZ_RIGHT = 10
    T_ENGINE = 11  # N m, engine brake torque
    T_CLUTCH = 12  # N m
    T_PUMP = 13  # N m, on the pump shaft
    T_MOTOR = 14  # N m, from the motor shaft
    DRAG = 15  # N air drag
    P_ENGINE = 16  # W, engine brake power
    P_DISSIPATED = 17  # W, all losses (contacts, drag, rolling, brakes, gears, hydraulics)
    P_CHARGE_NET = 18  # W, hydraulic power in from the charge circuit (makeup - flushing)
    E_KINETIC = 19  # J, bodies and shafts
    E_FLUID = 20  # J, elastic energy of the compressed fluid
    FUEL = 21  # governor fuel fraction 0..1


N_AUX = len(A)


class M(IntEnum):
    """The integrator's memory between ticks (deterministic: cleared by ``Plant.reset``)."""

    H_NEXT = 0  # s, sub-step the error control proposes for the next tick (0 = one whole tick)
    JAC_AGE = 1  # ticks since the Jacobian was taken
    JAC_VALID = 2  # 1 once a Jacobian exists
    ENGINE_ON = 3  # 1 running, 0 stalled
    JAC_SWITCHES = 4  # N_SWITCHES slots: the switching elements' openings where J was taken


class W(IntEnum):
    """The switching elements of the derivatives: every place where ``rhs`` changes its
    stiffness or its slope abruptly. ``_kernels.switch_openings`` gives each row's opening
    (0 .. 1, how far into its transition band) and ``_kernels.switch_time_constants`` the
    shortest time constant it has there; the integrator knows them only by this table
    (docs/model.md, "Switching elements"). A new element is one row here and one in each of
    those two functions."""

    RELIEF_PR = 0  # relief valve of the pressure line
    RELIEF_RET = 1  # relief valve of the return line
    MAKEUP_PR = 2  # make-up check valve from the charge circuit, pressure line
    MAKEUP_RET = 3  # make-up check valve, return line
    ENGINE_HOLD = 4  # a stalled engine's one-way hold below zero speed
    LEAK_TURNOVER = 5  # leakage and mechanical losses turning over where the lines cross
    CLUTCH_STICK = 6  # launch clutch sticking (slip inside its band) x engagement of its ramp
    DRIVE_WHEEL_L = 7  # left drive wheel at rest: service brake, rolling resistance stick
    DRIVE_WHEEL_R = 8  # right drive wheel at rest
    GEARBOX_BRAKE = 9  # gearbox output-shaft brake sticking (carrier at rest)
    CONTACT_L = 10  # left track's ground contact: slip stiffness, at its largest at rest
    CONTACT_R = 11  # right track's (one row a track: one side spinning up alone shifts J too)
    GOVERNOR = 12  # fuel at its limits (0 or full): the governor's two kinks
    ACTUATOR_RATE = 13  # swashplate actuator at its rate limit
    WHEEL_LIFT = 14  # a road wheel's load reaching zero (relu)
    ENGINE_AT_REST = 15  # engine friction turning over at zero engine speed
    MOTOR_AT_REST = 16  # HSSM motor losses turning over at zero motor speed (x line pressure)


N_SWITCHES = len(W)
#: The inputs of the last tick (N_INPUT slots after the openings): a step in any of them
#: restarts the sub-steps short (``_integrator.advance``).
M_U_PREV = M.JAC_SWITCHES + N_SWITCHES
N_MEM = M_U_PREV + N_INPUT


class C(IntEnum):
    """Integrator settings (``IntegratorSettings.as_array``)."""

    RTOL = 0  # relative error tolerance of one sub-step; <= 0: fixed sub-steps, no control
    MAX_ATTEMPTS = 1  # cap on sub-step attempts (accepted + rejected) per tick
    JAC_MAX_AGE = 2  # a Jacobian is reused for at most this many ticks
    FIXED_SUBSTEPS = 3  # sub-steps per tick when RTOL <= 0
    REPLAY_ENGINE = 4  # 1: the engine state comes from the inputs (a replay), not a stall check
    MAX_JACOBIANS = 5  # cap on Jacobians taken per tick
    CHECK_PASSES = 6  # a tick that switched is checked by up to this many finer solutions


N_CFG = len(C)


class T(IntEnum):
    """Per-tick integrator statistics."""

    RHS_EVALS = 0  # derivative evaluations, Jacobian columns and output evaluation included
    SUBSTEPS = 1  # accepted sub-steps
    REJECTED = 2  # rejected sub-step attempts
    JACOBIANS = 3  # Jacobians taken
    CAP_HIT = 4  # 1 when the attempt cap forced the tick through
    STALLED = 5  # 1 when the engine stalled in this tick
    ENGINE_ON = 6  # the engine state the tick was integrated with (a reference replays it)
    CHECK_PASSES = 7  # finer solutions the tick's check took (0: no element switched)
    CHECK_ERR = 8  # the check's last pass-to-pass difference, in units of what it accepts
    CHECK_FAILED = 9  # 1 when the check ran out of passes or budget above its tolerance


N_STATS = len(T)
