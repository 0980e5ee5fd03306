"""The plant and a compiled controller in one compiled loop, for batch runs (sweeps).

A closed-loop tick from Python costs the plant's own tick several times over: the
measurements, the controller call and the command are Python objects every 10 ms. Here the
whole run is one numba loop, and the controller is any C function

    void step(void *state, const double *in, double *out)

given by its address (the C core's ``hstv_controller_step_flat``, firmware/c/hstv_host.h),
so the model does not depend on the controller: it only fills ``in`` with what an ECU
measures and applies ``out``'s pump and gearbox-brake command. One tick does what
``closedloop.ClosedLoop.tick`` does, operation for operation: the speed keeper's pedal, the
sensors, the controller, the inputs, the plant's tick (tests/test_coupled.py: bit-identical).
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from hstv_hil.model._integrator import advance
from hstv_hil.model._kernels import unpack
from hstv_hil.model.state import A, S, T, U


class D(IntEnum):
    """Columns of the per-tick drive table (what the driver does, and the keeper's inputs)."""

    STEERING_DEG = 0
    TURN_IN_PLACE = 1
    GEAR_CODE = 2  # as the controller reads it: -1 R, 0 N, 1..n (99: unknown)
    GEAR_RATIO = 3  # as the plant's gearbox applies it
    ACCELERATOR = 4  # used where TARGET_SPEED is NaN
    BRAKE = 5
    TARGET_SPEED_M_S = 6  # NaN: no speed keeper
    KEEPER_FEED = 7  # the keeper's feed-forward pedal for this target in this gear
    STARTER = 8


class F(IntEnum):
    """Columns of the controller's flat output (hstv_host.h), one row per tick."""

    PUMP_H = 0
    GEARBOX_BRAKE = 1
    MODE = 2
    FAULT = 3
    CURVATURE_REQ_1_M = 4
    FACTOR = 5  # k_cmd / k_req: the slip map's x the feedback's correction
    DW_REQ_RAD_S = 6
    DW_MEAS_RAD_S = 7


N_DRIVE = len(D)
N_IN, N_OUT = 9, len(F)  # hstv_host.h's HSTV_FLAT_IN / HSTV_FLAT_OUT


@intrinsic
def _call(typingctx: Any, fn: Any, state: Any, inp: Any, out: Any) -> Any:
    """Call ``void fn(void *state, double *in, double *out)`` given as integer addresses
    (cache-safe: the addresses are run-time arguments, nothing is baked in)."""
    sig = types.void(types.intp, types.intp, inp, out)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fn_addr, state_addr, in_arr, out_arr = args
        void_p, double_p = ir.IntType(8).as_pointer(), ir.DoubleType().as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [void_p, double_p, double_p])
        target = builder.inttoptr(fn_addr, fnty.as_pointer())
        a_in = context.make_array(signature.args[2])(context, builder, in_arr)
        a_out = context.make_array(signature.args[3])(context, builder, out_arr)
        builder.call(target, [builder.inttoptr(state_addr, void_p), a_in.data, a_out.data])
        return context.get_dummy_value()

    return sig, codegen


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


_clip_jit = njit(cache=True, inline="always")(_clip)


@njit(cache=True, nogil=True)
def run(  # type: ignore[no-untyped-def]
    x0, u, pv, dt, mats, vecs, piv, mem, cfg, aux0,
    drive, keeper, fn, state, sensor_ok, gyro,
    states, auxs, stats, commands,
):  # fmt: skip
    """len(drive) ticks from x0 (u: the plant's input vector, updated as the plant's own is;
    keeper: proportional, integral gain, integral limit, and its integral on entry, left
    there on return). states / auxs: n + 1 rows (row 0: x0, aux0); stats, commands: n."""
    kp = unpack(pv)
    n = drive.shape[0]
    inp, out = np.zeros(N_IN), np.zeros(N_OUT)
    states[0, :] = x0
    auxs[0, :] = aux0
    for k in range(n):
        x, aux, d = states[k], auxs[k], drive[k]
        accel = d[D.ACCELERATOR]
        target = d[D.TARGET_SPEED_M_S]
        if not np.isnan(target):  # scenarios/speed_keeper.py SpeedKeeper.pedal
            error = abs(target) - abs(x[S.VX])
            keeper[3] = _clip_jit(keeper[3] + keeper[1] * error * dt, -keeper[2], keeper[2])
            accel = _clip_jit(d[D.KEEPER_FEED] + keeper[0] * error + keeper[3], 0.0, 1.0)
        inp[0] = d[D.STEERING_DEG]
        inp[1] = d[D.TURN_IN_PLACE]
        inp[2] = d[D.GEAR_CODE]
        inp[3] = accel
        inp[4] = aux[A.W_DW_L]
        inp[5] = aux[A.W_DW_R]
        inp[6] = x[S.W_ICE]
        inp[7] = x[S.WZ] if gyro else 0.0
        inp[8] = sensor_ok
        _call(fn, state, inp, out)  # type: ignore[call-arg]  # numba types it
        commands[k, :] = out
        u[U.ACCEL] = accel
        u[U.BRAKE] = d[D.BRAKE]
        u[U.GB_BRAKE] = out[1]
        u[U.PUMP_H] = out[0]
        u[U.GEAR_RATIO] = d[D.GEAR_RATIO]
        u[U.STARTER] = d[D.STARTER]
        advance(x, u, kp, dt, states[k + 1], auxs[k + 1], mats, vecs, piv, mem, cfg, stats[k])
        u[U.ENGINE_ON] = stats[k, T.ENGINE_ON]
