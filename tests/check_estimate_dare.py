#!/usr/bin/python3
"""A peer judges the droplet filter: SciPy's discrete algebraic Riccati solver
(LAPACK, Schur method) against the covariance `marangoni estimate` reports.

usage: check_estimate_dare.py MARANGONI SCENARIO WORKDIR

The scenario (exp3_classical: linear drag) is simulated and filmed at 8 fps
without dropped frames; with linear drag and even frames the random-walk
filter is time-invariant, so after 60 s its covariance must be the DARE's
steady state. The model is written out here from the seed's (2.84) with the
semi-implicit step (README "State estimation"), not taken from the engine:
  v' = (1 - dt c/m) v + dt (b/m) d,  x' = x + dt v',  d' = d + eta,
  Q = q_a dt N N^T (N = [dt I; I; 0]) + q_d dt [0; 0; I],  y = x + mu.
"""
import subprocess
import sys
import tomllib

import h5py
import numpy as np
import scipy.linalg


def main():
    marangoni, scenario, work = sys.argv[1:4]
    sim, est = f"{work}/dare_sim.h5", f"{work}/dare_est.h5"
    subprocess.run([marangoni, "simulate", scenario, "-o", sim, "--no-progress", "--quiet"], check=True)
    sigma, q_a, q_d = 0.1875e-3, 1e-9, 1.0  # the CLI's defaults (README)
    subprocess.run([marangoni, "estimate", sim, "-o", est, "--force", "-q", "--drop", "0",
                    "--camera-noise", str(sigma), "--acceleration-noise", str(q_a),
                    "--input-noise", str(q_d)], check=True)
    with open(scenario, "rb") as f:
        d = tomllib.load(f)["droplet"]
    assert d["drag_law"] == "linear"
    kappa, gain, dt = d["drag"] / d["mass"], d["thermal_gain"] / d["mass"], 0.125
    I, Z = np.eye(2), np.zeros((2, 2))
    A = np.block([[I, dt * (1 - dt * kappa) * I, dt * dt * gain * I],
                  [Z, (1 - dt * kappa) * I, dt * gain * I],
                  [Z, Z, I]])
    N = np.vstack([dt * I, I, Z])
    Q = q_a * dt * N @ N.T + q_d * dt * np.block([[Z, Z, Z], [Z, Z, Z], [Z, Z, I]])
    C = np.hstack([I, Z, Z])
    R = sigma**2 * I
    prior = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
    K = prior @ C.T @ np.linalg.inv(C @ prior @ C.T + R)
    posterior = (np.eye(6) - K @ C) @ prior
    with h5py.File(est, "r") as f:
        e = f["estimation"]
        t = e["t"][()]
        dts = np.diff(t)
        if not np.allclose(dts, dt, rtol=0, atol=1e-12):
            sys.exit(f"frames are not evenly spaced at {dt} s")
        blocks = {"position_covariance": posterior[0:2, 0:2], "velocity_covariance": posterior[2:4, 2:4],
                  "gradient_covariance": posterior[4:6, 4:6]}
        worst = 0.0
        for key, want in blocks.items():
            got = e[key][-1]
            rel = np.abs(got - want).max() / np.abs(want).max()
            worst = max(worst, rel)
            print(f"{key}: engine {np.diag(got)} vs SciPy DARE {np.diag(want)} (rel. diff {rel:.2e})")
        if worst > 1e-6:
            sys.exit(f"FAIL: the filter's steady covariance differs from the DARE by {worst:.2e}")
    print(f"OK: {len(t)} frames, steady covariance equal to SciPy's DARE to {worst:.1e}")


if __name__ == "__main__":
    main()
