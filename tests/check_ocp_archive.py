#!/usr/bin/python3
"""Independent check of a `marangoni ocp` archive (README "marangoni ocp").

From the raw datasets, not the summary the program computed: the /ocp node
trajectory starts at the scenario's state and ends on the target; its laser
path obeys the bounds; the re-simulated series (/timeseries, the plant's models)
ends within --miss (1 %) of the travelled distance of the target; T beats the MPC
guess (free final velocity: the guess, which does not stop, is feasible then); and the node states satisfy the trapezoidal gantry rows (4.43)
recomputed here from the scenario text.
"""
import sys
import tomllib

import h5py
import numpy as np

import argparse

parser = argparse.ArgumentParser()
parser.add_argument("archive")
parser.add_argument("--miss", type=float, default=0.01,
                    help="allowed re-simulated miss, fraction of the distance (Euler is first order)")
parser.add_argument("--max-final-speed", type=float, default=None,
                    help="m/s: the re-simulated droplet's final speed must be below (zero final velocity)")
args = parser.parse_args()
path = args.archive
with h5py.File(path, "r") as f:
    text = f["scenario/text"][()]
    scenario = tomllib.loads(text.decode() if isinstance(text, bytes) else text)
    s = dict(f["summary"].attrs)
    t = f["ocp/time"][()]
    xd, vd = f["ocp/droplet_position"][()], f["ocp/droplet_velocity"][()]
    xl, vl, i = f["ocp/laser_position"][()], f["ocp/laser_velocity"][()], f["ocp/current"][()]
    target = f["ocp/target"][()]
    guess_t = f["ocp/guess/time"][()]
    series_xd = f["timeseries/droplet_position"][()]
    series_t = f["timeseries/t"][()]
    series_vd = f["timeseries/droplet_velocity"][()]

N = len(t) - 1
T = t[-1]
assert abs(T - s["ocp_final_time"]) < 1e-12
assert N == int(s["ocp_nodes"]) and xd.shape == (N + 1, 2) and i.shape == (N + 1, 2)
start = np.array(scenario["droplet"]["position"])
assert np.allclose(xd[0], start, atol=1e-12), (xd[0], start)
assert np.allclose(xl[0], scenario["gantry"]["position"], atol=1e-12)
assert np.linalg.norm(xd[-1] - target) < 1e-9, np.linalg.norm(xd[-1] - target)
g = scenario["gantry"]
assert np.all(np.abs(i) <= g["max_current"] + 1e-9) and np.all(np.abs(vl) <= g["max_speed"] + 1e-9)
# (4.43) row by row, with the ramping current of the trapezoid.
if scenario["ocp"].get("scheme", "trapezoid") == "trapezoid":
    dt = T / N
    m, c, b = g["mass"], g["friction"], g["gain"]
    res_v = m * (vl[1:] - vl[:-1]) - dt / 2 * (b * (i[1:] + i[:-1]) - c * (vl[1:] + vl[:-1]))
    res_x = xl[1:] - xl[:-1] - dt / 2 * (vl[1:] + vl[:-1])
    assert np.max(np.abs(res_v)) < 1e-9 and np.max(np.abs(res_x)) < 1e-12, (np.abs(res_v).max(), np.abs(res_x).max())
distance = np.linalg.norm(target - start)
miss = np.linalg.norm(series_xd[-1] - target)
assert abs(series_t[-1] - T) < 1e-9
assert miss < args.miss * distance, f"re-simulated droplet {miss * 1e3:.4f} mm off the target"
if args.max_final_speed is not None:
    assert np.linalg.norm(vd[-1]) < 1e-9, vd[-1]
    assert np.linalg.norm(series_vd[-1]) < args.max_final_speed, np.linalg.norm(series_vd[-1])
if args.max_final_speed is None:  # free final velocity: the MPC guess is feasible, so T beats it
    assert T < guess_t[-1], (T, guess_t[-1])
print(f"ocp archive ok: T = {T:.3f} s (guess {guess_t[-1]:.3f} s), N = {N}, "
      f"re-simulated miss {miss * 1e3:.4f} mm")
