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
