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
        cs = self.md.coSimulation
        if self.version == 2:
            from fmpy.fmi2 import FMU2Slave

            fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self._dir,
                            modelIdentifier=cs.modelIdentifier, instanceName="hstv")  # fmt: skip
            self._call("instantiate", fmu.instantiate)
            self._fmu = fmu
            self._set_params()
            self._call("setupExperiment", fmu.setupExperiment, startTime=0.0)
            self._call("enterInitializationMode", fmu.enterInitializationMode)
            self._call("exitInitializationMode", fmu.exitInitializationMode)
        else:
            from fmpy.fmi3 import FMU3Slave

            fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self._dir,
                            modelIdentifier=cs.modelIdentifier, instanceName="hstv")  # fmt: skip
            self._call("instantiate", fmu.instantiate)
            self._fmu = fmu
            self._set_params()
            self._call("enterInitializationMode", fmu.enterInitializationMode, startTime=0.0)
            self._call("exitInitializationMode", fmu.exitInitializationMode)
        self._prepare()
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
        cast = {"real": float, "int": round, "bool": bool}[kind]
        self._call(f"set {v.name}", setter, vr, [cast(value)])

    def _prepare(self) -> None:
        """The tick's calls: per type, one set of the inputs and one get of the outputs,
        straight into the FMU's library on ctypes buffers made once (fmpy's wrappers check
        and convert every argument of every call: 30 x the C step; these: docs/fmu.md)."""
        import ctypes

        names = {
            2: {"real": ("Real", ctypes.c_double), "int": ("Integer", ctypes.c_int),
                "bool": ("Boolean", ctypes.c_int)},
            3: {"real": ("Float64", ctypes.c_double), "int": ("Int32", ctypes.c_int32),
                "bool": ("Boolean", ctypes.c_bool)},
        }[self.version]  # fmt: skip
        prefix = "fmi2" if self.version == 2 else "fmi3"
        dll = self._fmu.dll

        def raw(name: str) -> Any:
            fn = dll[name]  # a function object of its own: no argument conversion
            fn.restype = ctypes.c_int
            return fn

        self._c = ctypes.c_void_p(self._fmu.component)
        self._sets: list[tuple[Any, tuple[Any, ...], Any, list[tuple[str, float, bool]]]] = []
        self._gets: list[tuple[Any, tuple[Any, ...], Any, list[tuple[str, float]]]] = []
        for direction, pairs in (("Set", self._inputs), ("Get", self._outputs)):
            for kind, (suffix, ctype) in names.items():
                group = [(b, v) for b, v in pairs if _TYPES[v.type] == kind]
                if not group:
                    continue
                n = ctypes.c_size_t(len(group))
                vrs = (ctypes.c_uint32 * len(group))(*(v.valueReference for _, v in group))
                values = (ctype * len(group))()
                args = (
                    (self._c, vrs, n, values, n) if self.version == 3 else (self._c, vrs, n, values)
                )
                fn = raw(f"{prefix}{direction}{suffix}")
                if direction == "Set":
                    rows = [(b.ours, b.scale, kind == "real") for b, _ in group]
                    self._sets.append((fn, args, values, rows))
                else:
                    self._gets.append((fn, args, values, [(b.ours, b.scale) for b, _ in group]))
        self._do_step = raw(f"{prefix}DoStep")
        self._h = ctypes.c_double(STEP_S)
        if self.version == 3:
            self._flags = [ctypes.c_bool() for _ in range(3)]
            last = ctypes.c_double()
            self._step_tail = (ctypes.c_bool(True), *(ctypes.byref(f) for f in self._flags),
                               ctypes.byref(last))  # fmt: skip
        else:
            self._step_tail = (ctypes.c_int(1),)

    def _failed(self, what: str, status: int) -> None:
        """A call that returned Discard, Error or Fatal (never Pending: never asked for)."""
        name = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        raise FmuError(f"{self.path.name}: {what} at t = {self.t:.2f} s returned {name}")

    def step(self, m: Measurements, t: float) -> Command:
        import ctypes

        if self._fmu is None:
            self.reset()
        for fn, args, values, rows in self._sets:
            raw = [gear_code(m.gear) if ours == "gear" else getattr(m, ours) for ours, _, _ in rows]
            scaled = [v * scale for v, (_, scale, _) in zip(raw, rows, strict=True)]
            values[:] = scaled if rows[0][2] else [round(v) for v in scaled]
            if (status := fn(*args)) > 1:
                self._failed(fn.__name__, status)
        status = self._do_step(self._c, ctypes.c_double(self.t), self._h, *self._step_tail)
        if status > 1:
            self._failed("doStep", status)
        if self.version == 3 and self._flags[1].value:  # terminateSimulation
            raise FmuError(f"{self.path.name}: the FMU ended the simulation at t = {self.t:.2f} s")
        self.t += STEP_S
        out: dict[str, float] = {}
        for fn, args, values, outs in self._gets:
            if (status := fn(*args)) > 1:
                self._failed(fn.__name__, status)
            for (ours, scale), v in zip(outs, values[:], strict=True):
                out[ours] = scale * v
        mode = round(out.get("mode", 0))
        if mode not in _MODES:
            raise FmuError(f"{self.path.name}: mode = {mode} at t = {self.t:.2f} s: not a mode")
        return Command(
            pump_h=out["pump_h"],
            gearbox_brake=bool(out.get("gearbox_brake", 0.0)),
            mode=_MODES[mode],
            fault=Fault.from_code(round(out.get("fault", 0))) or Fault.NONE,
            curvature_req_1_m=out.get("curvature_req_1_m", 0.0),
        )

    def close_instance(self) -> None:
        if self._fmu is not None:
            fmu, self._fmu = self._fmu, None
            with contextlib.suppress(Exception):  # one that failed may refuse: freed anyway
                fmu.terminate()
            fmu.freeInstance()

    def close(self) -> None:
        self.close_instance()
        shutil.rmtree(self._dir, ignore_errors=True)
