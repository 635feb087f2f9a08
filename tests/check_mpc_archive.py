#!/usr/bin/python3
"""Independent check of MPC archives (marangoni mpc) with h5py and NumPy.

For each archive: the /mpc schema and units; the curvilinear coordinates
(s, n) of every recorded droplet position recomputed here from the scenario's
[path] (lines and fillet arcs built from the waypoints with NumPy, then an
exact closest-point projection) to 1e-9 m; every solve's x_L* inside its
bounds and the bounds inside the domain; the evaluation budget; the solve
times on the T_MPC grid; and the /summary reproduced from the datasets.
With --max-n M the run must also keep max |n| below M metres. Exits 1 on failure.
"""
import argparse
import math
import sys
import tomllib

import h5py
import numpy as np


def text(v):
    return v.decode() if isinstance(v, bytes) else str(v)


def build_path(points, r):
    """[(kind, data, s0, length)]: lines ('L', (a, t)) and arcs ('A', (c, radius, th0, dth))."""
    p = [np.asarray(x, float) for x in points]
    cut = [0.0] * len(p)
    turn = [0.0] * len(p)
    for i in range(1, len(p) - 1):
        a = (p[i] - p[i - 1]) / np.linalg.norm(p[i] - p[i - 1])
        b = (p[i + 1] - p[i]) / np.linalg.norm(p[i + 1] - p[i])
        turn[i] = math.atan2(a[0] * b[1] - a[1] * b[0], a @ b)
        cut[i] = r * math.tan(abs(turn[i]) / 2)
    segs, s = [], 0.0
    for i in range(len(p) - 1):
        d = p[i + 1] - p[i]
        t = d / np.linalg.norm(d)
        length = np.linalg.norm(d) - cut[i] - cut[i + 1]
        if length > 0:
            segs.append(("L", (p[i] + cut[i] * t, t), s, length))
            s += length
        if i + 2 < len(p) and cut[i + 1] > 0:
            left = np.array([-t[1], t[0]])
            sign = 1.0 if turn[i + 1] > 0 else -1.0
            start = p[i + 1] - cut[i + 1] * t
            centre = start + sign * r * left
            th0 = math.atan2(*(start - centre)[::-1])
            segs.append(("A", (centre, r, th0, turn[i + 1]), s, r * abs(turn[i + 1])))
            s += r * abs(turn[i + 1])
    return segs, s


def project(segs, x):
    """(s, n): the closest point over all pieces (the first and last lines extended)."""
    best = (math.inf, 0.0, 0.0)
    for k, (kind, data, s0, length) in enumerate(segs):
        if kind == "L":
            a, t = data
            u = (x - a) @ t
            lo = -math.inf if k == 0 else 0.0
            hi = math.inf if k == len(segs) - 1 else length
            u = min(max(u, lo), hi)
            q = a + u * t
            side = t[0] * (x - q)[1] - t[1] * (x - q)[0]
            d = np.linalg.norm(x - q)
            n = math.copysign(d, side) if d > 0 else 0.0
            cand = (d, s0 + u, n)
        else:
            c, r, th0, dth = data
            phi = math.atan2(*(x - c)[::-1])
            # the angle along the arc from its start, in the branch around its middle
            rel = phi - th0
            mid = dth / 2
            rel -= 2 * math.pi * round((rel - mid) / (2 * math.pi))
            rel = min(max(rel, min(0.0, dth)), max(0.0, dth))
            q = c + r * np.array([math.cos(th0 + rel), math.sin(th0 + rel)])
            d = np.linalg.norm(x - q)
            inside = np.linalg.norm(x - c) < r
            left_turn = dth > 0
            n = d if inside == left_turn else -d
            cand = (d, s0 + r * abs(rel), n)
        if cand[0] < best[0]:
            best = cand
    return best[1], best[2]


def check(path, max_n):
    with h5py.File(path, "r") as f:
        sc = tomllib.loads(text(f["scenario/text"][()]))
        m = f["mpc"]
        for name, unit in (("path", "m"), ("waypoints", "m"), ("s", "m"), ("n", "m")):
            assert text(m[name].attrs["units"]) == unit, f"mpc/{name} units"
        solves = {k: m["solves"][k][()] for k in m["solves"]}
        units = {"t": "s", "laser": "m", "power": "W", "lower": "m", "upper": "m", "cost": "m",
                 "wall_time": "s", "evaluations": "1", "dt_int": "s"}
        for k, u in units.items():
            assert text(m["solves"][k].attrs["units"]) == u, f"mpc/solves/{k} units"
        pos = f["timeseries/droplet_position"][()]
        s_arch, n_arch = m["s"][()], m["n"][()]
        summary = dict(f["summary"].attrs)
    mp = sc["mpc"]
    segs, length = build_path(sc["path"]["points"], sc["path"].get("fillet_radius", 0.0))
    assert abs(length - summary["mpc_path_length"]) < 1e-12, "path length"
    sn = np.array([project(segs, x) for x in pos])
    err_s = np.abs(sn[:, 0] - s_arch).max()
    err_n = np.abs(sn[:, 1] - n_arch).max()
    assert err_s < 1e-9 and err_n < 1e-9, f"(s, n) differ from the NumPy projection: {err_s:.3g}, {err_n:.3g} m"

    dom = sc["domain"]
    lo, hi = np.array([dom["x"][0], dom["y"][0]]), np.array([dom["x"][1], dom["y"][1]])
    eps = 1e-12
    assert (solves["lower"] >= lo - eps).all() and (solves["upper"] <= hi + eps).all(), "bounds leave the domain"
    assert (solves["laser"] >= solves["lower"] - eps).all() and (solves["laser"] <= solves["upper"] + eps).all(), \
        "a solution leaves its bounds"
    budget = mp.get("search", {}).get("max_function_evaluations", 200)
    assert solves["evaluations"].max() <= budget, "evaluations above max_function_evaluations"
    p_l = mp.get("power", sc["laser"]["max_power"])
    assert (solves["power"] <= p_l + 1e-15).all() and (solves["power"] >= 0).all(), "power outside [0, p_L]"
    period = mp.get("period", mp["step"])
    gaps = np.diff(solves["t"])
    assert np.allclose(gaps, period, atol=1e-9 + sc["time"]["step"]), f"solves not every T_MPC: {gaps.min()}..{gaps.max()}"
    assert ((solves["wall_time"] <= period) == (solves["fitted"] > 0.5)).all(), "fitted flag"

    assert summary["mpc_solves"] == solves["t"].size
    assert summary["mpc_final_s"] == s_arch[-1]
    assert summary["mpc_max_abs_n"] == np.abs(n_arch).max()
    assert summary["mpc_median_evaluations"] == np.median(solves["evaluations"])
    assert summary["mpc_max_solve_time"] == solves["wall_time"].max()
    assert abs(summary["mpc_fitted_fraction"] - solves["fitted"].mean()) < 1e-12
    if summary["reached_path_end"] > 0.5:
        assert s_arch[-1] >= length, "reached_path_end but s < L"
    if max_n is not None:
        assert np.abs(n_arch).max() < max_n, f"max |n| = {np.abs(n_arch).max():.3g} m >= {max_n} m"
    print(f"{path}: ok ({solves['t'].size} solves, max |n| = {1e3 * np.abs(n_arch).max():.3f} mm, "
          f"s = {1e3 * s_arch[-1]:.3f} of {1e3 * length:.3f} mm, projection error {max(err_s, err_n):.1e} m)")


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("archives", nargs="+")
    ap.add_argument("--max-n", type=float, default=None)
    a = ap.parse_args()
    failed = False
    for p in a.archives:
        try:
            check(p, a.max_n)
        except (AssertionError, KeyError) as e:
            print(f"{p}: FAILED: {e}")
            failed = True
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
