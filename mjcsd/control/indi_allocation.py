"""The compiled INDI's two control allocations on the packed `params` (`mjcsd.control.indi_kernel`):
`allocate_yaw_last_kernel` (`CascadedINDI.allocate_yaw_last`) and `allocate_least_squares_kernel`
(`CascadedINDI.allocate_least_squares`), rotor-speed squares for a thrust and torque demand.

Both read `mjcsd.control.indi_packing`'s offsets and call `mjcsd.control.indi_numerics`' kernels,
and numba keys a cached kernel on its own file only: each is a closure over the digest of those
two files (`_CALLEE_DIGEST`), so that a change there recompiles it (`mjcsd.control.indi_kernel`,
"Caching").
"""

from __future__ import annotations

import numba
import numpy as np

from mjcsd.control import indi_numerics, indi_packing
from mjcsd.control.indi_numerics import _max_of, _min_of, _py_max, _py_min
from mjcsd.control.indi_packing import (LEAST_SQUARES_ITERATIONS, P_COLLECTIVE_PER_NEWTON, P_INVERSE, P_LS_COLUMNS,
                                        P_LS_FREE_INVERSES, P_LS_NORMAL, P_LS_WEIGHTS, P_U_MAX, P_U_MIN,
                                        P_YAW_MINUS, P_YAW_PER_NEWTON_METRE, P_YAW_PLUS, P_YAW_SIGNS)
from mjcsd.maths._jit import source_digest

# The files whose kernels and constants the allocations compile in (the module docstring).
_CALLEE_MODULES = (indi_packing, indi_numerics)
_CALLEE_DIGEST = source_digest(*_CALLEE_MODULES)


def _build_allocate_yaw_last_kernel(callee_digest):
    """`allocate_yaw_last_kernel`, a closure over `callee_digest` (the module docstring)."""

    @numba.njit(cache=True)
    def allocate_yaw_last_kernel(params, demand, u):
        """`CascadedINDI.allocate_yaw_last` into `u` (4) [rad^2/s^2] for `demand` = (thrust [N],
        roll, pitch, yaw torque [N m]): roll and pitch first, then thrust, then yaw."""
        callee_digest  # part of numba's cache key (the module docstring)
        u_min, u_max = params[P_U_MIN], params[P_U_MAX]
        thrust, roll, pitch, yaw = demand[0], demand[1], demand[2], demand[3]
        inverse = params[P_INVERSE:P_INVERSE + 16]
        for i in range(4):
            u[i] = (inverse[4 * i] * thrust + inverse[4 * i + 1] * roll + inverse[4 * i + 2] * pitch
                    + inverse[4 * i + 3] * yaw)
        if _min_of(u, 4) >= u_min and _max_of(u, 4) <= u_max:
            return
        span = u_max - u_min
        rp = np.empty(4)  # the roll/pitch part of each rotor
        for i in range(4):
            rp[i] = inverse[4 * i + 1] * roll + inverse[4 * i + 2] * pitch
        plus0, plus1 = int(params[P_YAW_PLUS]), int(params[P_YAW_PLUS + 1])
        minus0, minus1 = int(params[P_YAW_MINUS]), int(params[P_YAW_MINUS + 1])
        # rp_i + rp_j over the rotor pairs of opposite yaw sense, in the Python class' order.
        sums = np.array([rp[plus0] + rp[minus0], rp[plus0] + rp[minus1],
                         rp[plus1] + rp[minus0], rp[plus1] + rp[minus1]])
        needed = _py_max(_py_max(abs(rp[plus0] - rp[plus1]) / span, abs(rp[minus0] - rp[minus1]) / span),
                         (_max_of(sums, 4) - _min_of(sums, 4)) / (2.0 * span))
        if needed > 1.0:  # roll and pitch alone do not fit: scale both down together
            for i in range(4):
                rp[i] = rp[i] / needed
                sums[i] = sums[i] / needed
        collective = _py_min(_py_max(params[P_COLLECTIVE_PER_NEWTON] * thrust,
                                     u_min - 0.5 * _min_of(sums, 4)),
                             u_max - 0.5 * _max_of(sums, 4))
        yaw_low = _py_max(_py_max(u_min - rp[plus0] - collective, u_min - rp[plus1] - collective),
                          _py_max(rp[minus0] + collective - u_max, rp[minus1] + collective - u_max))
        yaw_high = _py_min(_py_min(u_max - rp[plus0] - collective, u_max - rp[plus1] - collective),
                           _py_min(rp[minus0] + collective - u_min, rp[minus1] + collective - u_min))
        yaw_part = _py_min(_py_max(params[P_YAW_PER_NEWTON_METRE] * yaw, yaw_low), yaw_high)
        for i in range(4):
            value = rp[i] + collective + params[P_YAW_SIGNS + i] * yaw_part
            u[i] = _py_min(_py_max(value, u_min), u_max)  # clip: round-off only

    return allocate_yaw_last_kernel


allocate_yaw_last_kernel = _build_allocate_yaw_last_kernel(_CALLEE_DIGEST)


def _build_allocate_least_squares_kernel(callee_digest):
    """`allocate_least_squares_kernel`, a closure over `callee_digest` (the module docstring)."""

    @numba.njit(cache=True)
    def allocate_least_squares_kernel(params, demand, u):
        """`CascadedINDI.allocate_least_squares` into `u` (4) [rad^2/s^2]: the authority-weighted
        bounded least-squares fit of all four channels (active set, Stark and Parker 1995)."""
        callee_digest  # part of numba's cache key (the module docstring)
        # One function: split into four njit steps (_nrt=False), bench_indi.py's saturating least-squares case
        # took 0.68-0.69 -> 0.73-0.74 us per step in a compiled loop (0.78 inlined; 3 alternated runs each).
        u_min, u_max = params[P_U_MIN], params[P_U_MAX]
        inverse = params[P_INVERSE:P_INVERSE + 16]
        normal = params[P_LS_NORMAL:P_LS_NORMAL + 16]
        x = u  # the iterate lives in the output
        for i in range(4):
            total = 0.0
            for k in range(4):
                total += inverse[4 * i + k] * demand[k]
            x[i] = total
        if _min_of(x, 4) >= u_min and _max_of(x, 4) <= u_max:
            return
        c = np.empty(4)  # A^T b of the weighted problem
        for i in range(4):
            total = 0.0
            for k in range(4):
                weight = params[P_LS_WEIGHTS + k]
                total += params[P_LS_COLUMNS + 4 * i + k] * weight * weight * demand[k]
            c[i] = total
        for i in range(4):
            x[i] = _py_min(_py_max(x[i], u_min), u_max)  # feasible start, every variable free
        bound = np.zeros(4, dtype=np.bool_)
        free = np.empty(4, dtype=np.int64)
        rhs = np.empty(4)
        target = np.empty(4)
        gradient = np.empty(4)
        for _ in range(LEAST_SQUARES_ITERATIONS):
            n_free, mask = 0, 0
            for i in range(4):
                if not bound[i]:
                    free[n_free] = i
                    n_free += 1
                    mask += 1 << i
            if n_free > 0:
                # Unconstrained optimum over the free variables, the bound ones held.
                for r in range(n_free):
                    i = free[r]
                    held = 0.0
                    for j in range(4):
                        if bound[j]:
                            held += normal[4 * i + j] * x[j]
                    rhs[r] = c[i] - held
                block = P_LS_FREE_INVERSES + 16 * mask
                for r in range(n_free):
                    total = 0.0
                    for k in range(n_free):
                        total += params[block + 4 * r + k] * rhs[k]
                    target[r] = total
                if _min_of(target, n_free) < u_min or _max_of(target, n_free) > u_max:
                    # Step from x towards the target until the first variable meets a bound.
                    fraction, hit, hit_value = 1.0, -1, 0.0
                    for r in range(n_free):
                        i, goal = free[r], target[r]
                        if goal > u_max or goal < u_min:
                            edge = u_max if goal > u_max else u_min
                            limit = (edge - x[i]) / (goal - x[i])
                            if hit < 0 or limit < fraction:
                                fraction, hit, hit_value = limit, i, edge
                    if hit < 0:  # only with NaN targets (the Python class raises there)
                        break
                    for r in range(n_free):
                        i = free[r]
                        x[i] += fraction * (target[r] - x[i])
                    x[hit] = hit_value
                    bound[hit] = True
                    continue
                for r in range(n_free):
                    x[free[r]] = target[r]
            # KKT: a variable stays at its bound while the cost gradient presses it outwards;
            # release the one the gradient pulls inside most strongly.
            for i in range(4):
                total = 0.0
                for j in range(4):
                    total += normal[4 * i + j] * x[j]
                gradient[i] = total - c[i]
            largest = abs(gradient[0])
            for i in range(1, 4):
                largest = _py_max(largest, abs(gradient[i]))
            tolerance = 1e-12 * (1.0 + largest)
            release, strongest = -1, -tolerance
            for i in range(4):
                if bound[i]:
                    pressing = gradient[i] if x[i] <= u_min else -gradient[i]  # < 0: pulled inside
                    if pressing < strongest:
                        release, strongest = i, pressing
            if release < 0:
                break
            bound[release] = False
        for i in range(4):
            x[i] = _py_min(_py_max(x[i], u_min), u_max)

    return allocate_least_squares_kernel


allocate_least_squares_kernel = _build_allocate_least_squares_kernel(_CALLEE_DIGEST)
