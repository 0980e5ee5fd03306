"""An FMI 2.0 or 3.0 co-simulation FMU as the controller (``--controller fmu:PATH.fmu
[--fmu-map MAP.toml]``), through fmpy: each 10 ms tick sets the mapped inputs, steps the FMU
10 ms and reads the mapped outputs into a Command. An FMU whose model description does not
fit the map is refused in one line naming the variable; a failing call (status Error or
Fatal, a discarded step) or an FMU that ends the simulation stops the run with one line
(``FmuError``), never a traceback."""

from __future__ import annotations

import contextlib
import shutil
import tempfile
import weakref
from pathlib import Path
from typing import Any

from hstv_hil.config import ConfigError
from hstv_hil.fmu.mapping import REQUIRED_OUTPUTS, Binding, FmuMap, default_map, load_map
from hstv_hil.signals import Command, Fault, Measurements, Mode, gear_code

STEP_S = 0.01
PREFIX = "fmu:"
_TYPES = {  # FMI 2 and FMI 3 variable types -> how they are set and got
    "Real": "real", "Float64": "real", "Integer": "int", "Int32": "int", "Boolean": "bool",
}  # fmt: skip
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_MODES = {int(mode): mode for mode in Mode}
#: hstv_fmi_tick's in and out (hstv_host.h: hstv_controller_step_flat's in, then the command)
FLAT_IN = (
    "steering_angle_deg", "turn_in_place", "gear", "accelerator", "wheel_left_rad_s",
    "wheel_right_rad_s", "engine_rad_s", "yaw_rate_rad_s", "sensor_ok",
)  # fmt: skip
FLAT_OUT = ("pump_h", "gearbox_brake", "mode", "fault", "curvature_req_1_m")
_CALLS = ("set real", "set integer", "set boolean", "doStep", "get real", "get integer",
          "get boolean")  # fmt: skip


class FmuError(ConfigError):
    """The FMU refused, failed or ended: one line."""


def parse_link(kind: str) -> tuple[Path, Path | None] | None:
    """The FMU and its map of a ``fmu:PATH.fmu[?map=MAP.toml]`` controller link (the CLI's
    ``--controller fmu:PATH --fmu-map MAP``), or None for the other links."""
    if not kind.startswith(PREFIX):
        return None
    path_text, _, query = kind[len(PREFIX) :].partition("?map=")
    path = Path(path_text)
    if path.suffix.lower() != ".fmu":
        raise ConfigError(f"--controller {kind}: give fmu:PATH.fmu")
    if not path.exists():
        raise ConfigError(f"--controller {kind}: {path}: file not found")
    return path, Path(query) if query else None


def link_kind(controller: str, fmu_map: Path | None) -> str:
    """``--controller`` and ``--fmu-map`` as one link kind."""
    if fmu_map is None:
        return controller
    if not controller.startswith(PREFIX):
        raise ConfigError("--fmu-map: only with --controller fmu:PATH.fmu")
    return f"{controller}?map={fmu_map}"


class FmuController:
    """A ``CommandSource`` stepping the FMU at ``path``."""

    def __init__(self, path: Path, mapping: Path | FmuMap | None = None) -> None:
        from fmpy import read_model_description
        from fmpy.model_description import ModelDescription

        self.path = path
        try:
            md: ModelDescription = read_model_description(str(path), validate=False)
        except Exception as exc:  # fmpy raises what the zip and XML readers raise
            raise ConfigError(f"{path}: not a readable FMU ({type(exc).__name__}: {exc})") from None
        if md.coSimulation is None:
            raise ConfigError(f"{path}: no co-simulation interface (model exchange only)")
        if md.fmiVersion not in ("2.0", "3.0"):
            raise ConfigError(f"{path}: FMI {md.fmiVersion}: FMI 2.0 and 3.0 are supported")
        self.md = md
        self.version = 2 if md.fmiVersion == "2.0" else 3
        self.vars = {v.name: v for v in md.modelVariables}
        if isinstance(mapping, Path):
            mapping = load_map(mapping)
        self.map = mapping or default_map(set(self.vars))
        self._check()
        self._dir = tempfile.mkdtemp(prefix="hstv-fmu-")
        # the extracted FMU goes with the object, closed or not (a batch run never closes)
        self._cleanup = weakref.finalize(self, shutil.rmtree, self._dir, True)
        self._fmu: Any = None
        self.t = 0.0

    # ---- the model description against the map ----
    def _var(self, b: Binding, causality: tuple[str, ...]) -> Any:
        v = self.vars.get(b.variable)
        where = f"{self.path.name} ({self.map.source})"
        if v is None:
            raise ConfigError(f"{where}: no variable {b.variable!r} (for {b.ours})")
        if v.causality not in causality:
            raise ConfigError(
                f"{where}: {b.variable!r} (for {b.ours}) is {v.causality}, not "
                f"{' or '.join(causality)}"
            )
        if v.type not in _TYPES:
            raise ConfigError(f"{where}: {b.variable!r} is {v.type}: not a number or boolean")
        declared = getattr(v, "unit", None) or getattr(
            getattr(v, "declaredType", None), "unit", None
        )
        if b.unit is not None and declared is not None and str(declared) != b.unit:
            raise ConfigError(
                f"{where}: {b.variable!r} is in {declared}, the map says {b.unit} (for {b.ours})"
            )
        return v

    def _check(self) -> None:
        self._inputs = [(b, self._var(b, ("input",))) for b in self.map.inputs]
        self._outputs = [(b, self._var(b, ("output",))) for b in self.map.outputs]
        missing = [o for o in REQUIRED_OUTPUTS if o not in {b.ours for b, _ in self._outputs}]
        if missing:
            raise ConfigError(
                f"{self.path.name} ({self.map.source}): nothing gives {missing[0]} (an output "
                f"named so, or an [outputs] entry in --fmu-map)"
            )
        self._params = [
            (self._var(Binding(name, name), ("parameter",)), value)
            for name, value in self.map.parameters.items()
        ]

    # ---- the FMU's life ----
    def _call(self, what: str, fn: Any, *args: Any, **kw: Any) -> Any:
        try:
            return fn(*args, **kw)
        except Exception as exc:  # fmpy's FMICallException, or a crash reported as OSError
            raise FmuError(
                f"{self.path.name}: {what} at t = {self.t:.2f} s failed ({exc})"
            ) from None

    def reset(self) -> None:
        from fmpy import extract

        self.close_instance()
        if not any(Path(self._dir).iterdir()):
            extract(str(self.path), self._dir)
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

        slave = FMU2Slave if self.version == 2 else FMU3Slave
        identifier = self.md.coSimulation.modelIdentifier
        fmu = slave(guid=self.md.guid, unzipDirectory=self._dir, modelIdentifier=identifier,
                    instanceName="hstv")  # fmt: skip
        self._call("instantiate", fmu.instantiate)
        self._fmu = fmu
        self._set_params()
        if self.version == 2:
            self._call("setupExperiment", fmu.setupExperiment, startTime=0.0)
            self._call("enterInitializationMode", fmu.enterInitializationMode)
        else:  # FMI 3.0 takes the start time here
            self._call("enterInitializationMode", fmu.enterInitializationMode, startTime=0.0)
        self._call("exitInitializationMode", fmu.exitInitializationMode)
        self._tick = self._compiled_tick()
        self.t = 0.0

    def _set_params(self) -> None:
        for v, value in self._params:
            self._set(v, float(value))

    def _set(self, v: Any, value: float) -> None:
        """One variable through fmpy's wrappers (setup: parameters)."""
        kind, fmu, vr = _TYPES[v.type], self._fmu, [v.valueReference]
        if self.version == 2:
            setter = {"real": fmu.setReal, "int": fmu.setInteger, "bool": fmu.setBoolean}[kind]
        else:
            setter = {"real": fmu.setFloat64, "int": fmu.setInt32, "bool": fmu.setBoolean}[kind]
        typed: float | int | bool = (
            value if kind == "real" else round(value) if kind == "int" else bool(value)
        )
        self._call(f"set {v.name}", setter, vr, [typed])

    def _compiled_tick(self) -> Any:
        """The tick in C (``hstv_fmi_tick`` of the host library): one call instead of seven
        through ctypes, or None where the library cannot be built (then the ctypes calls)."""
        import ctypes

        from hstv_hil.firmware import build

        kinds = ("real", "int", "bool")
        groups = [
            [(b, v) for b, v in pairs if _TYPES[v.type] == kind]
            for pairs in (self._inputs, self._outputs)
            for kind in kinds
        ]
        try:
            module = build.load()
        except ConfigError:
            return None
        ffi, lib = module.ffi, module.lib
        if any(len(g) > lib.HSTV_FMI_GROUP_MAX for g in groups):
            return None
        k = ffi.new("hstv_fmi_tick_t *")
        k.component = ffi.cast("void *", self._fmu.component)
        k.fmi3 = int(self.version == 3)
        v, prefix = self.version, "fmi2" if self.version == 2 else "fmi3"
        suffixes = ("Real", "Integer", "Boolean") if v == 2 else ("Float64", "Int32", "Boolean")

        def address(name: str) -> Any:
            return ctypes.cast(self._fmu.dll[name], ctypes.c_void_p).value

        io_type = f"hstv_fmi{v}_io_t"
        for g in range(3):
            for direction, group, n, vr, index, scale, fns in (
                ("Set", groups[g], k.set_n, k.set_vr, k.set_src, k.set_scale, "set"),
                ("Get", groups[3 + g], k.get_n, k.get_vr, k.get_dst, k.get_scale, "get"),
            ):
                n[g] = len(group)
                for i, (b, var) in enumerate(group):
                    vr[g][i] = var.valueReference
                    index[g][i] = (FLAT_IN if direction == "Set" else FLAT_OUT).index(b.ours)
                    scale[g][i] = b.scale
                if group:
                    fn = ffi.cast(io_type, address(f"{prefix}{direction}{suffixes[g]}"))
                    getattr(k, f"{fns}{v}")[g] = fn
        setattr(k, f"step{v}", ffi.cast(f"hstv_fmi{v}_step_t", address(f"{prefix}DoStep")))
        self._ffi_keep = (module, k)
        self._in, self._out = ffi.new("double[9]"), ffi.new("double[5]")
        self._call_no, self._ended = ffi.new("int *"), ffi.new("int *")
        return lib.hstv_fmi_tick, k

    def _failed(self, what: str, status: int) -> None:
        """A call that returned Discard, Error or Fatal (never Pending: never asked for)."""
        name = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        raise FmuError(f"{self.path.name}: {what} at t = {self.t:.2f} s returned {name}")

    def step(self, m: Measurements, t: float) -> Command:
        if self._fmu is None:
            self.reset()
        if self._tick is not None:
            return self._step_compiled(m)
        return self._step_fmpy(m)

    def _step_compiled(self, m: Measurements) -> Command:
        fn, k = self._tick
        i, o = self._in, self._out
        i[0] = m.steering_angle_deg
        i[1] = m.turn_in_place
        i[2] = gear_code(m.gear)
        i[3] = m.accelerator
        i[4] = m.wheel_left_rad_s
        i[5] = m.wheel_right_rad_s
        i[6] = m.engine_rad_s
        i[7] = m.yaw_rate_rad_s
        i[8] = int(m.sensor_ok)
        o[0] = o[1] = o[2] = o[3] = o[4] = 0.0
        status = fn(k, i, o, self.t, STEP_S, self._call_no, self._ended)
        if status > 1:
            self._failed(_CALLS[self._call_no[0]], status)
        if self._ended[0]:
            raise FmuError(f"{self.path.name}: the FMU ended the simulation at t = {self.t:.2f} s")
        self.t += STEP_S
        return self._command(o[0], o[1], o[2], o[3], o[4])

    def _step_fmpy(self, m: Measurements) -> Command:
        """Without the host library: each variable through fmpy's wrappers (slower)."""
        for b, v in self._inputs:
            self._set(v, b.scale * (gear_code(m.gear) if b.ours == "gear" else getattr(m, b.ours)))
        result = self._call("doStep", self._fmu.doStep, self.t, STEP_S)
        if self.version == 3 and result[1]:  # terminateSimulation
            raise FmuError(f"{self.path.name}: the FMU ended the simulation at t = {self.t:.2f} s")
        self.t += STEP_S
        out = dict.fromkeys(FLAT_OUT, 0.0)
        out.update({b.ours: b.scale * self._get(v) for b, v in self._outputs})
        return self._command(*(out[name] for name in FLAT_OUT))

    def _get(self, v: Any) -> float:
        kind, fmu, vr = _TYPES[v.type], self._fmu, [v.valueReference]
        if self.version == 2:
            getter = {"real": fmu.getReal, "int": fmu.getInteger, "bool": fmu.getBoolean}[kind]
        else:
            getter = {"real": fmu.getFloat64, "int": fmu.getInt32, "bool": fmu.getBoolean}[kind]
        return float(self._call(f"get {v.name}", getter, vr)[0])

    def _command(
        self, pump_h: float, brake: float, mode: float, fault: float, k_req: float
    ) -> Command:
        code = round(mode)
        if code not in _MODES:
            raise FmuError(f"{self.path.name}: mode = {code} at t = {self.t:.2f} s: not a mode")
        return Command(
            pump_h=pump_h,
            gearbox_brake=bool(brake),
            mode=_MODES[code],
            fault=Fault.from_code(round(fault)) or Fault.NONE,
            curvature_req_1_m=k_req,
        )

    def close_instance(self) -> None:
        if self._fmu is not None:
            fmu, self._fmu = self._fmu, None
            with contextlib.suppress(Exception):  # one that failed may refuse: freed anyway
                fmu.terminate()
            fmu.freeInstance()

    def close(self) -> None:
        self.close_instance()
        self._cleanup()
