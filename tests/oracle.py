"""Reference implementations the fast paths are tested against.

Float64 oracle: a straightforward per-sample evaluation of the paper's model, in plain Python.

Written from the paper's equations (1)–(13) sample by sample with ``math``, sharing no code
with ``ankle_jax`` beyond the gait samples it is given. Every fast path is tested against it.
Pareto fronts: an O(N²) brute force.
"""

from __future__ import annotations

import math

import numpy as np


def oracle(design: dict, motor: dict, angle, torque, dt: float, *, u_max=48.0, smoothing=0.01,
           parallel="unidirectional", switch_width=0.0) -> dict:
    n, c, kp, th_eq = design["n"], design["compliance"], design["k_p"], design["theta_eq"]
    kt, nu, R, L = motor["k_t"], motor["nu"], motor["R"], motor["L"]
    J = motor["J_m"] + motor["J_tr"]
    eta = motor["eta_tr"]
    N = len(angle[0])
    acc = dict(Em_abs=0.0, Ee=0.0, Ee_pos=0.0, I2=0.0, Erotor=0.0)
    peak = dict(Pm=0.0, Pe=0.0, w=0.0, I=0.0, U=0.0)
    for i in range(N):
        th, th1, th2, th3 = (float(angle[k][i]) for k in range(4))
        T, T1, T2, T3 = (float(torque[k][i]) for k in range(4))
        x = th - th_eq
        if parallel == "unidirectional":  # T_s = kp/2 (x + sqrt(x^2 + s^2))
            r = math.sqrt(x * x + smoothing * smoothing)
            g0 = 0.5 * kp * (x + r)
            g1 = 0.5 * kp * (1.0 + x / r)
            g2 = 0.5 * kp * smoothing ** 2 / r ** 3
            g3 = -1.5 * kp * smoothing ** 2 * x / r ** 5
        else:
            g0, g1, g2, g3 = kp * x, kp, 0.0, 0.0
        Ts = g0
        Ts1 = g1 * th1
        Ts2 = g2 * th1 ** 2 + g1 * th2
        Ts3 = g3 * th1 ** 3 + 3.0 * g2 * th1 * th2 + g1 * th3
        Tl, Tl1, Tl2, Tl3 = T + Ts, T1 + Ts1, T2 + Ts2, T3 + Ts3  # eq. (1)
        w = n * (th1 + c * Tl1)  # eq. (6)
        a = n * (th2 + c * Tl2)  # eq. (14)
        jerk = n * (th3 + c * Tl3)
        P = Tl * w / n  # gearbox output power
        if switch_width == 0.0:  # eq. (5)
            C = 1.0 / eta if P > 0 else eta
        else:
            C = 0.5 * (1 / eta + eta) + 0.5 * (1 / eta - eta) * math.tanh(P / switch_width)
        Tm = C * Tl / n  # eq. (4)
        I = (J * a + Tm + nu * w) / kt  # eq. (7)
        Idot = (J * jerk + C * Tl1 / n + nu * a) / kt
        U = L * Idot + R * I + kt * w
        Pe = U * I
        Pout = (kt * I - nu * w) * w
        acc["Em_abs"] += abs(P) * dt
        acc["Ee"] += (R * I + kt * w) * I * dt
        acc["Ee_pos"] += max(Pe, 0.0) * dt
        acc["I2"] += (kt * I) ** 2
        acc["Erotor"] += Pout * dt
        peak["Pm"] = max(peak["Pm"], abs(P))
        peak["Pe"] = max(peak["Pe"], abs(Pe))
        peak["w"] = max(peak["w"], abs(w))
        peak["I"] = max(peak["I"], abs(I))
        peak["U"] = max(peak["U"], abs(U))
    ratios = dict(
        speed_ratio=peak["w"] / motor["speed_max"],
        rms_torque_ratio=math.sqrt(acc["I2"] / N) / motor["torque_cont"],
        peak_current_ratio=peak["I"] / motor["current_max"],
        voltage_ratio=peak["U"] / u_max,
    )
    return dict(
        P_mech_peak_W=peak["Pm"],
        E_mech_abs_J=acc["Em_abs"],
        P_elec_peak_W=peak["Pe"],
        E_elec_J=acc["Ee"],
        E_elec_noregen_J=acc["Ee_pos"],
        **ratios,
        feasible=all(v <= 1.0 for v in ratios.values()),
        reflected_inertia_kgm2=J * n * n,
        mean_motor_efficiency=acc["Erotor"] / acc["Ee"],
    )


def brute_force(values, senses):
    """Plain definition: i is on the front iff no j is ≤ in every objective and < in one."""
    g = np.array(values, dtype=np.float64)
    for j, s in enumerate(senses):
        if s == "max":
            g[:, j] = -g[:, j]
    keep = np.zeros(len(g), dtype=bool)
    for i in range(len(g)):
        if np.isnan(g[i]).any():
            continue
        others = g[~np.isnan(g).any(axis=1)]
        keep[i] = not np.any(np.all(others <= g[i], axis=1) & np.any(others < g[i], axis=1))
    return keep


def first_per_vector(values, mask):
    """Of each group of identical front rows keep the lowest index."""
    seen, out = set(), np.zeros_like(mask)
    for i in np.flatnonzero(mask):
        key = tuple(values[i])
        if key not in seen:
            seen.add(key)
            out[i] = True
    return out
