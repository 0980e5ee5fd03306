"""The plant: one vehicle, stepped at a fixed dt (real-time use) or run in batch."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from hstv_hil.config import ConfigError
from hstv_hil.model import _integrator, _kernels, coupled
from hstv_hil.model.params import VehicleParams, pack, to_kernel
from hstv_hil.model.state import N_AUX, N_CFG, N_INPUT, N_STATE, N_STATS, A, C, M, S, T, U

FloatArray = npt.NDArray[np.float64]
Number = TypeVar("Number", float, FloatArray)


@dataclass(frozen=True)
class DriverInput:
    """What the driver does directly to the vehicle (not through the steering controller)."""

    accelerator: float = 0.0  # 0..1
    brake: float = 0.0  # 0..1, service brake
    gear: str = "N"  # 'R', 'N', '1'..'n'
    starter: bool = False  # crank the engine (restarts it after a stall)


@dataclass(frozen=True)
class IntegratorSettings:
    """How the plant integrates one tick (docs/model.md, "Integrator").

    Default: error-controlled sub-steps with relative tolerance ``rtol`` (absolute tolerance
    rtol x each state's typical magnitude). ``rtol = 0`` gives ``fixed_substeps`` equal
    sub-steps with a fresh Jacobian every tick and no error control (the old fixed step).
    """

    rtol: float = 1e-3
    max_attempts: int = 100  # sub-step attempts per tick before the tick is forced through
    max_jacobians: int = 10  # Jacobians per tick (each costs 18 derivative evaluations)
    jacobian_max_age_ticks: int = 10
    fixed_substeps: int = 1
    check_passes: int = 1  # finer solutions of a tick in which an element switched (0: none)

    def __post_init__(self) -> None:
        if not (self.rtol >= 0.0 and min(self.max_attempts, self.max_jacobians) >= 1):
            raise ConfigError(f"integrator {self}: need rtol >= 0, max_attempts/jacobians >= 1")
        if self.fixed_substeps < 1:
            raise ConfigError("integrator: fixed_substeps must be >= 1")
        if self.jacobian_max_age_ticks < 1:
            raise ConfigError("integrator: jacobian_max_age_ticks must be >= 1")

    def as_array(self) -> npt.NDArray[np.float64]:
        cfg: npt.NDArray[np.float64] = np.zeros(N_CFG)
        cfg[C.RTOL] = self.rtol
        cfg[C.MAX_ATTEMPTS] = self.max_attempts
        cfg[C.MAX_JACOBIANS] = self.max_jacobians
        cfg[C.JAC_MAX_AGE] = self.jacobian_max_age_ticks
        cfg[C.FIXED_SUBSTEPS] = self.fixed_substeps
        cfg[C.CHECK_PASSES] = self.check_passes
        return cfg

    def describe(self) -> str:
        if self.rtol == 0.0:
            return f"fixed {self.fixed_substeps} sub-step(s) a tick"
        return f"error-controlled sub-steps, rtol {self.rtol:g}"


REAL_TIME = IntegratorSettings()


def offline(rtol: float) -> IntegratorSettings:
    """Settings for a convergence study: the tolerance alone decides (no real-time caps; the
    tick's check as in real time: the ladder measures the plant as it runs)."""
    return IntegratorSettings(rtol=rtol, max_attempts=1_000_000, max_jacobians=1_000_000)


@dataclass(frozen=True)
class ActuatorCommand:
    """What the steering controller commands."""

    pump_h: float = 0.0  # swashplate command h in [-1, 1]
    gearbox_brake: float = 0.0  # 0..1, brake on the gearbox output shaft (pivot turn)


@dataclass(frozen=True)
class InitialState:
    speed_m_s: float = 0.0
    gear: str = "N"
    x_m: float = 0.0
    y_m: float = 0.0
    heading_rad: float = 0.0


@dataclass(frozen=True)
class PlantOutputs:
    """Everything a sensor, the recorder or the GUI reads after a step (SI units)."""

    t_s: float
    vx_m_s: float
    vy_m_s: float
    yaw_rate_rad_s: float
    x_m: float
    y_m: float
    heading_rad: float
    speed_m_s: float
    ax_m_s2: float
    ay_m_s2: float
    engine_rad_s: float
    carrier_rad_s: float
    motor_rad_s: float
    drive_wheel_left_rad_s: float
    drive_wheel_right_rad_s: float
    pressure_pr_pa: float
    pressure_ret_pa: float
    swashplate: float
    curvature_actual_1_m: float
    curvature_theoretical_1_m: float
    engine_torque_nm: float
    motor_torque_nm: float
    fuel: float
    engine_running: bool
    contact_fx_n: tuple[float, ...]  # per road wheel, left front..rear then right front..rear
    contact_fy_n: tuple[float, ...]
    contact_fz_n: tuple[float, ...]


def initial_state_vector(params: VehicleParams, initial: InitialState) -> FloatArray:
    """A consistent state: tracks rolling without slip at the given speed, engine matched to
    the gear (at least idle), pressures at charge pressure, swashplate centred."""
    kp = to_kernel(params)
    x = np.zeros(N_STATE)
    x[S.VX] = initial.speed_m_s
    x[S.W_CAR] = initial.speed_m_s / (kp.r_dw * kp.dw_per_car)
    i_g = params.gear_ratio(initial.gear)
    x[S.W_ICE] = max(i_g * x[S.W_CAR], kp.w_idle) if i_g != 0.0 else kp.w_idle
    x[S.P_PR] = x[S.P_RET] = kp.p_charge
    x[S.X], x[S.Y], x[S.THETA] = initial.x_m, initial.y_m, initial.heading_rad
    return x


def theoretical_curvature(w_left: Number, w_right: Number, half_gauge: float) -> Number:
    """Eq. 1: 1/R_T from the drive-wheel speeds (regularised where both are near zero).
    Plain arithmetic: works element-wise on arrays too."""
    s = w_right + w_left
    return (w_right - w_left) * s / (half_gauge * (s * s + 1e-6))


CHECK_EVERY = 100  # ticks between a long run's checks (Plant.run_coupled's check)
MAX_DT_S = 0.05  # a longer tick would hold the driver's and ECU's inputs too long


def check_dt(dt_s: float) -> None:
    if not (0.0 < dt_s <= MAX_DT_S):
        raise ConfigError(f"dt = {dt_s}: must be > 0 and <= {MAX_DT_S} s")


@dataclass(frozen=True)
class CoupledRun:
    """A run with a compiled controller in the loop (:meth:`Plant.run_coupled`)."""

    states: FloatArray  # n + 1 rows: the state at the start of each tick, and at the end
    aux: FloatArray  # n + 1 rows, as states
    stats: FloatArray  # n rows, indexed by T
    commands: FloatArray  # n rows: the controller's flat output (model.coupled)


class Plant:
    """The vehicle model, one tick of ``dt_s`` at a time (inputs held over the tick, the
    integrator's sub-steps inside it); ``step`` allocates nothing but its outputs."""

    def __init__(
        self,
        params: VehicleParams,
        dt_s: float = 0.01,
        integrator: IntegratorSettings = REAL_TIME,
    ) -> None:
        check_dt(dt_s)
        self.params = params
        self.dt_s = dt_s
        self._kp = to_kernel(params)
        self._pv = pack(self._kp)
        self._cfg = integrator.as_array()
        self._gear_ratio = {g: params.gear_ratio(g) for g in params.gear_names()}
        self._mats, self._vecs, self._piv = _integrator.make_workspace(
            params.body.road_wheels_per_side
        )
        self._mem = _integrator.new_memory()
        self._stats = np.zeros(N_STATS)
        self._x = np.zeros(N_STATE)
        self._x_next = np.zeros(N_STATE)
        self._u = np.zeros(N_INPUT)
        self._aux = np.zeros(N_AUX)
        self._t = 0.0
        self.reset()

    def reset(self, initial: InitialState | None = None) -> PlantOutputs:
        initial = initial or InitialState()
        self._x[:] = initial_state_vector(self.params, initial)
        self._t = 0.0
        self._mem[:] = _integrator.new_memory()
        self._stats[:] = 0.0
        self._u[:] = 0.0
        self._u[U.GEAR_RATIO] = self._gear_ratio[initial.gear]
        self._u[U.ENGINE_ON] = 1.0
        _kernels.evaluate(self._x, self._u, self._pv, self._x_next, self._aux, self.per_wheel)
        return self.outputs()

    @property
    def per_wheel(self) -> FloatArray:
        """Per-road-wheel scratch of the last evaluation (see ``_kernels.rhs``)."""
        row: FloatArray = self._vecs[_integrator.WK]
        return row

    @property
    def tick_stats(self) -> FloatArray:
        """The last tick's integrator statistics, indexed by ``state.T``."""
        return self._stats.copy()

    @property
    def stalled_last_tick(self) -> bool:
        return bool(self._stats[T.STALLED])

    @property
    def cap_hit_last_tick(self) -> bool:
        """The last tick needed more sub-steps than the cap allows (it was forced through)."""
        return bool(self._stats[T.CAP_HIT])

    @property
    def engine_running(self) -> bool:
        """False from the tick the engine stalled in until the starter is used."""
        return bool(self._mem[M.ENGINE_ON] > 0.5)

    @property
    def state(self) -> FloatArray:
        return self._x.copy()

    @property
    def aux(self) -> FloatArray:
        return self._aux.copy()

    @property
    def inputs(self) -> FloatArray:
        return self._u.copy()

    @property
    def t_s(self) -> float:
        return self._t

    def sensors(self) -> tuple[float, float, float, float]:
        """What an ECU's sensors see, cheaply (no outputs object): left and right drive-wheel
        speeds, engine speed (rad/s) and yaw rate (rad/s)."""
        aux, x = self._aux, self._x
        return (
            float(aux[A.W_DW_L]),
            float(aux[A.W_DW_R]),
            float(x[S.W_ICE]),
            float(x[S.WZ]),
        )

    def set_inputs(self, command: ActuatorCommand, driver: DriverInput) -> None:
        try:
            ratio = self._gear_ratio[driver.gear]
        except KeyError:
            allowed = ", ".join(self._gear_ratio)
            raise ConfigError(f"gear {driver.gear!r}: unknown; allowed: {allowed}") from None
        u = self._u
        u[U.ACCEL] = driver.accelerator
        u[U.BRAKE] = driver.brake
        u[U.GB_BRAKE] = command.gearbox_brake
        u[U.PUMP_H] = command.pump_h
        u[U.GEAR_RATIO] = ratio
        u[U.STARTER] = 1.0 if driver.starter else 0.0

    def set_input_vector(self, u: FloatArray) -> None:
        """Inputs as a recorded row (``Trajectory.inputs``): for replays and benchmarks."""
        self._u[:] = u

    def step(self, command: ActuatorCommand, driver: DriverInput) -> PlantOutputs:
        self.set_inputs(command, driver)
        self.advance()
        return self.outputs()

    def advance(self) -> None:
        """One tick with the inputs last set (no output object built)."""
        _integrator.tick(
            self._x,
            self._u,
            self._pv,
            self.dt_s,
            self._x_next,
            self._aux,
            self._mats,
            self._vecs,
            self._piv,
            self._mem,
            self._cfg,
            self._stats,
        )
        self._u[U.ENGINE_ON] = self._stats[T.ENGINE_ON]  # as applied, for a replay
        self._x, self._x_next = self._x_next, self._x
        self._t += self.dt_s

    def run_coupled(
        self,
        drive: FloatArray,
        keeper: FloatArray,
        controller: tuple[int, int],
        gyro: bool,
        sensor_ok: int,
        check: Callable[[float], None] | None = None,
    ) -> CoupledRun:
        """``len(drive)`` ticks with a compiled controller in the loop (``model.coupled``:
        ``drive`` its table, ``keeper`` the speed keeper's gains and integral, ``controller``
        the step function's and its state's addresses), from the plant's state as it is;
        ``check(t)`` after each CHECK_EVERY ticks (it may raise to stop the run)."""
        n = drive.shape[0]
        run = CoupledRun(
            states=np.empty((n + 1, N_STATE)),
            aux=np.empty((n + 1, N_AUX)),
            stats=np.empty((n, N_STATS)),
            commands=np.empty((n, coupled.N_OUT)),
        )
        run.states[0], run.aux[0] = self._x, self._aux
        drive = np.ascontiguousarray(drive, dtype=np.float64)
        chunk = CHECK_EVERY if check is not None else max(n, 1)
        for k0 in range(0, n, chunk):
            k1 = min(k0 + chunk, n)
            coupled.run(
                run.states[k0].copy(), self._u, self._pv, self.dt_s, self._mats, self._vecs,
                self._piv, self._mem, self._cfg, run.aux[k0].copy(), drive[k0:k1], keeper,
                controller[0], controller[1], float(sensor_ok), gyro,
                run.states[k0 : k1 + 1], run.aux[k0 : k1 + 1], run.stats[k0:k1],
                run.commands[k0:k1],
            )  # fmt: skip
            if check is not None:
                check(self._t + k1 * self.dt_s)
        if n:
            self._x[:], self._aux[:], self._stats[:] = run.states[-1], run.aux[-1], run.stats[-1]
            self._t += n * self.dt_s
        return run

    def outputs(self) -> PlantOutputs:
        x, aux, kp = self._x.tolist(), self._aux.tolist(), self._kp
        nw = 2 * kp.wheel_x.shape[0]
        per_wheel = self.per_wheel
        rz = per_wheel[3 * nw : 4 * nw]
        return PlantOutputs(
            t_s=self._t,
            vx_m_s=x[S.VX],
            vy_m_s=x[S.VY],
            yaw_rate_rad_s=x[S.WZ],
            x_m=x[S.X],
            y_m=x[S.Y],
            heading_rad=x[S.THETA],
            speed_m_s=math.hypot(x[S.VX], x[S.VY]),
            ax_m_s2=aux[A.AX],
            ay_m_s2=aux[A.AY],
            engine_rad_s=x[S.W_ICE],
            carrier_rad_s=x[S.W_CAR],
            motor_rad_s=x[S.W_M],
            drive_wheel_left_rad_s=aux[A.W_DW_L],
            drive_wheel_right_rad_s=aux[A.W_DW_R],
            pressure_pr_pa=x[S.P_PR],
            pressure_ret_pa=x[S.P_RET],
            swashplate=x[S.E_P],
            curvature_actual_1_m=float(actual_curvature(x[S.VX], x[S.VY], x[S.WZ], kp.eps_v)),
            curvature_theoretical_1_m=theoretical_curvature(
                aux[A.W_DW_L], aux[A.W_DW_R], kp.half_gauge
            ),
            engine_torque_nm=aux[A.T_ENGINE],
            motor_torque_nm=aux[A.T_MOTOR],
            fuel=aux[A.FUEL],
            engine_running=self.engine_running,
            contact_fx_n=tuple((per_wheel[:nw] * rz).tolist()),
            contact_fy_n=tuple((per_wheel[nw : 2 * nw] * rz).tolist()),
            contact_fz_n=tuple(rz.tolist()),
        )


def actual_curvature(vx: Number, vy: Number, wz: Number, eps_v: float) -> Number:
    """The curvature of the centre of mass's path, the one definition every output, check and
    report uses: yaw rate over the speed |v|, signed by the direction of travel (v_x), so that
    positive = the wheel's left, forwards and backwards (the sign Eq. 1 gives and the
    controller's car convention). The path's exact curvature is (w_z + d(beta)/dt) / |v|:
    in a steady turn (sideslip beta constant) it is this. w_z v_x / v^2, used before, is this
    times cos(beta): 0.7 % less at 7 deg of sideslip, 6 % at 19 deg. ``eps_v`` keeps it
    finite at rest. Plain arithmetic: works element-wise on arrays too."""
    speed = (vx * vx + vy * vy + eps_v * eps_v) ** 0.5
    return wz * vx / (speed * (vx * vx + eps_v * eps_v) ** 0.5)  # type: ignore[no-any-return]


@dataclass(frozen=True)
class Trajectory:
    """A batch run: states and auxiliaries at t = 0, dt, 2 dt, ... (one row per tick)."""

    t_s: FloatArray
    states: FloatArray  # (n + 1, N_STATE)
    aux: FloatArray  # (n + 1, N_AUX)
    inputs: FloatArray  # (n, N_INPUT), the engine state as the plant applied it
    half_gauge_m: float
    eps_v: float
    stats: FloatArray  # (n, N_STATS): the integrator's work per tick (state.T)

    def curvature_actual(self) -> FloatArray:
        vx, vy, wz = (self.states[:, s] for s in (S.VX, S.VY, S.WZ))
        return np.asarray(actual_curvature(vx, vy, wz, self.eps_v))

    def curvature_theoretical(self) -> FloatArray:
        wl, wr = self.aux[:, A.W_DW_L], self.aux[:, A.W_DW_R]
        return np.asarray(theoretical_curvature(wl, wr, self.half_gauge_m))


def simulate(
    params: VehicleParams,
    x0: FloatArray,
    inputs: FloatArray,
    dt_s: float = 0.01,
    integrator: IntegratorSettings = REAL_TIME,
    replay_engine: bool = False,
) -> Trajectory:
    """Batch run inside numba: ``inputs`` has one row (N_INPUT values) per tick of dt_s.
    ``replay_engine``: follow the inputs' ENGINE_ON column (a recorded run) instead of the
    plant's own stall detection."""
    n = inputs.shape[0]
    if inputs.ndim != 2 or inputs.shape[1] != N_INPUT or n == 0:
        raise ValueError(f"inputs must have shape (n >= 1, {N_INPUT}), got {inputs.shape}")
    check_dt(dt_s)
    kp = to_kernel(params)
    states = np.zeros((n + 1, N_STATE))
    aux = np.zeros((n + 1, N_AUX))
    stats = np.zeros((n, N_STATS))
    mats, vecs, piv = _integrator.make_workspace(params.body.road_wheels_per_side)
    applied = np.array(inputs, dtype=np.float64, order="C")
    cfg = integrator.as_array()
    cfg[C.REPLAY_ENGINE] = 1.0 if replay_engine else 0.0
    _integrator.simulate(
        np.ascontiguousarray(x0, dtype=np.float64),
        applied,
        pack(kp),
        dt_s,
        cfg,
        states,
        aux,
        stats,
        mats,
        vecs,
        piv,
        _integrator.new_memory(),
    )
    applied[:, U.ENGINE_ON] = stats[:, T.ENGINE_ON]
    return Trajectory(
        t_s=np.arange(n + 1) * dt_s,
        states=states,
        aux=aux,
        inputs=applied,
        half_gauge_m=kp.half_gauge,
        eps_v=kp.eps_v,
        stats=stats,
    )
