#!/usr/bin/python3
"""Independent NumPy implementation of the pulse sum (2.44)-(2.45) on the inputs
that `marangoni_bench --dump-inputs` wrote: checks it agrees with the engine and
times it (best of several runs, ns per pulse-term). Prints JSON."""
import json
import sys
import time

import numpy as np


def pulse_sum(x, y, e, t, now, alpha, rho_cp, beta, rl2, qx, qy):
    age = now - t
    alive = age > 0
    s = 8 * alpha * age[alive] + rl2
    amp = (2 / np.pi) * beta * e[alive] / rho_cp / s
    dx = qx[:, None] - x[alive][None, :]
    dy = qy[:, None] - y[alive][None, :]
    w = amp[None, :] * np.exp(-2 * (dx * dx + dy * dy) / s[None, :])
    g = -4 * w / s[None, :]
    return w.sum(axis=1), (g * dx).sum(axis=1), (g * dy).sum(axis=1)


def main():
    raw = np.fromfile(sys.argv[1], dtype="<f8")
    n, k = int(raw[0]), int(raw[1])
    now, alpha, rho_cp, beta, rl2 = raw[2:7]
    off = 8
    x, y, e, t = (raw[off + i * n: off + (i + 1) * n] for i in range(4))
    off += 4 * n
    qx, qy, w_ref, gx_ref, gy_ref = (raw[off + i * k: off + (i + 1) * k] for i in range(5))
    w, gx, gy = pulse_sum(x, y, e, t, now, alpha, rho_cp, beta, rl2, qx, qy)
    err = max(np.max(np.abs(w - w_ref) / np.abs(w_ref)),
              np.max(np.hypot(gx - gx_ref, gy - gy_ref) / np.hypot(gx_ref, gy_ref)))
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        pulse_sum(x, y, e, t, now, alpha, rho_cp, beta, rl2, qx, qy)
        times.append(time.perf_counter() - t0)
    best = min(times)
    median = sorted(times)[len(times) // 2]
    print(json.dumps({"pulses": n, "queries": k, "numpy_version": np.__version__,
                      "ns_per_term_best": 1e9 * best / (n * k),
                      "ns_per_term_median": 1e9 * median / (n * k),
                      "max_rel_difference_vs_engine": float(err)}))
    return 0 if err < 1e-10 else 1


if __name__ == "__main__":
    sys.exit(main())
