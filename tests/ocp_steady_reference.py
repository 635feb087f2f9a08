#!/usr/bin/python3
"""Reference for ocp_test OcpSteadyPushing.OptimumMatchesScipy (paper Eq. 30-31).

Independent of the C++ code: SciPy's quad for the quasi-steady gradient of a
continuous Gaussian source moving at u, brentq for the speed of Eq. 31 at each
offset xi, and a bounded scalar minimisation for the fastest offset. Paper
Tab. I parameters (scenarios/paper_tab1_line.toml). Run once; the test holds
the printed numbers.
"""
import numpy as np
from scipy import integrate, optimize

rho, cp, k, beta = 997.0, 4186.0, 0.609, 0.06
alpha = k / (rho * cp)
r_l, power = 0.5e-3, 0.5
b_d, c_d = -1.44e-9, 7.976e-4
K = (8 / np.pi) * beta * power / (rho * cp)


def gradient(xi, u):
    def f(a):
        s = 8 * alpha * a + r_l**2
        d = xi + u * a
        return -K * d / s**2 * np.exp(-2 * d * d / s)
    parts = [0, 1e-3, 1e-2, 0.1, 1, 10, 100, np.inf]
    return sum(integrate.quad(f, a, b, limit=500, epsabs=0, epsrel=1e-13)[0]
               for a, b in zip(parts[:-1], parts[1:]))


def speed(xi):
    h = lambda u: b_d * gradient(xi, u) - c_d * u * abs(u)
    if h(1e-12) <= 0:
        return 0.0
    return optimize.brentq(h, 1e-12, 0.1, xtol=1e-16, rtol=1e-14)


best = optimize.minimize_scalar(lambda x: -speed(x), bounds=(1e-6, 1e-3), method="bounded",
                                options={"xatol": 1e-10})
print(f"xi* = {best.x:.6e} m, u* = {-best.fun:.10e} m/s")
print(f"u(0.5 mm) = {speed(0.5e-3):.10e} m/s")
