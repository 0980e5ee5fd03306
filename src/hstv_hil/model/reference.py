"""Reference integration of the same equations with scipy's Radau (tight tolerances).

Inputs are held constant over each control tick, exactly as the fixed-step plant sees them, so
the integration restarts at every tick where the inputs change.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from scipy.integrate import solve_ivp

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
    """
    pv = pack(to_kernel(params))
    atol = rtol * _kernels.STATE_SCALE
    n = tick_inputs.shape[0]
    out = np.empty((n + 1, x0.shape[0]))
    out[0] = x0
    k = 0
    while k < n:
        u = np.ascontiguousarray(tick_inputs[k])
        end = k + 1
        while end < n and np.array_equal(tick_inputs[end], u):
            end += 1
        t_eval = np.arange(1, end - k + 1) * tick_s
        sol = solve_ivp(
            lambda _t, y, u=u: _kernels.rhs_alloc(y, u, pv),
            (0.0, t_eval[-1]),
            out[k],
            method="Radau",
            rtol=rtol,
            atol=atol,
            t_eval=t_eval,
            jac=lambda _t, y, u=u: _integrator.jacobian_alloc(y, u, pv),
        )
        if not sol.success:
            raise RuntimeError(f"reference integration failed at tick {k}: {sol.message}")
        out[k + 1 : end + 1] = sol.y.T
        k = end
        if progress is not None:
            progress(k, n)
    return out
