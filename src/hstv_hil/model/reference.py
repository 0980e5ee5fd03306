"""Reference integration of the same equations with scipy's Radau (tight tolerances).

Inputs are held constant over each control tick, exactly as the plant sees them, so the
integration restarts wherever the inputs change (a discontinuity of the right-hand side);
each restart begins with the step size the last one ended with. States between steps come
from Radau's own dense output.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from scipy.integrate import Radau
from threadpoolctl import threadpool_limits

from hstv_hil.model import _integrator, _kernels
from hstv_hil.model.params import VehicleParams, pack, to_kernel

FloatArray = npt.NDArray[np.float64]


def reference_states(
    params: VehicleParams,
    x0: FloatArray,
    tick_inputs: FloatArray,
    tick_s: float,
    rtol: float = 1e-8,
    progress: Callable[[int, int], None] | None = None,
) -> FloatArray:
    """States at every tick boundary (len(tick_inputs) + 1 rows).

    ``atol`` is scaled per state by the kernel's typical magnitudes (m/s, rad/s, Pa, ...).
    BLAS runs on one thread here: its LU results change in the last bits with the thread
    count, and a sweep worker (one thread) must give the serial run's reference exactly."""
    with threadpool_limits(limits=1, user_api="blas"):
        pv = pack(to_kernel(params))
        atol = rtol * _kernels.STATE_SCALE
        n = tick_inputs.shape[0]
        out = np.empty((n + 1, x0.shape[0]))
        out[0] = x0
        u = np.array(tick_inputs[0], dtype=np.float64)  # the held inputs the closures read
        step: float | None = None
        k = 0
        while k < n:
            u[:] = tick_inputs[k]
            end = k + 1
            while end < n and np.array_equal(tick_inputs[end], tick_inputs[k]):
                end += 1
            t_end = (end - k) * tick_s
            solver = Radau(
                lambda _t, y: _kernels.rhs_alloc(y, u, pv),
                0.0,
                out[k],
                t_end,
                rtol=rtol,
                atol=atol,
                jac=lambda _t, y: _integrator.jacobian_alloc(y, u, pv),
                first_step=None if step is None else min(step, t_end),
            )
            marks = np.arange(1, end - k + 1) * tick_s
            j = 0
            while solver.status == "running":
                message = solver.step()
                if solver.status == "failed":
                    raise RuntimeError(f"reference integration failed at tick {k}: {message}")
                while j < marks.shape[0] and marks[j] <= solver.t + 1e-12 * tick_s:
                    inside = marks[j] < solver.t  # else the step ended on the tick itself
                    out[k + 1 + j] = solver.dense_output()(marks[j]) if inside else solver.y
                    j += 1
            step = solver.step_size
            k = end
            if progress is not None:
                progress(k, n)
        return out
