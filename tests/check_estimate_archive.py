#!/usr/bin/python3
"""Independent check of `marangoni estimate` archives with NumPy/h5py.

Recomputes from the stored datasets, not from the engine's numbers:
  - every /estimation dataset has a units attribute and N rows;
  - the NIS s^T S^-1 s from /estimation/innovation and innovation_covariance
    (relative 1e-9), and /summary mean_nis from them;
  - the covariances are symmetric and positive semidefinite;
  - dropped frames (NaN in measured) are exactly the rows of status 1
    (kMissing) after the prior, and /summary missing counts them;
  - with truth: /summary rms_position_error, rms_velocity_error,
    rms_measurement_error and rms_gradient_error from the datasets;
  - /timeseries/droplet_position is /estimation/position.
--same-as OTHER: /estimation/position and velocity equal OTHER's bit for bit
(the same frames through a tracked CSV and from the archive).
Options: --better-than-camera (the filter's RMS position error is below the
camera's), --nis-consistent (the mean NIS lies in the 95 % band of the mean).
"""
import argparse
import sys

import h5py
import numpy as np


def fail(path, msg):
    sys.exit(f"{path}: {msg}")


def close(a, b, rel=1e-9, abs_=0.0):
    return abs(a - b) <= rel * max(abs(a), abs(b)) + abs_


def check(path, args):
    with h5py.File(path, "r") as f:
        if "estimation" not in f:
            fail(path, "no /estimation group")
        e = {}
        units = {}

        def visit(k, v):
            if isinstance(v, h5py.Dataset):
                e[k] = v[()]
                units[k] = v.attrs.get("units")
        f["estimation"].visititems(visit)
        s = {k: float(v) for k, v in f["summary"].attrs.items()}
        ts_pos = f["timeseries/droplet_position"][()]
    for k, u in units.items():
        if u is None:
            fail(path, f"/estimation/{k} has no units attribute")
    n = e["t"].shape[0]
    if n < 3:
        fail(path, f"only {n} rows")
    for k, v in e.items():
        if v.shape[0] != n:
            fail(path, f"/estimation/{k} has {v.shape[0]} rows, /estimation/t {n}")
    if not np.all(np.diff(e["t"]) > 0):
        fail(path, "/estimation/t does not increase")
    if not np.array_equal(ts_pos, e["position"]):
        fail(path, "/timeseries/droplet_position is not /estimation/position")

    # NIS recomputed.
    used = e["dof"] > 0
    nis = np.full(n, np.nan)
    for k in np.nonzero(used)[0]:
        sk, Sk = e["innovation"][k], e["innovation_covariance"][k]
        nis[k] = sk @ np.linalg.solve(Sk, sk)
        if not close(nis[k], e["nis"][k]):
            fail(path, f"row {k}: NIS {e['nis'][k]} stored, {nis[k]} recomputed")
    if np.any(np.isfinite(e["nis"][~used])):
        fail(path, "a NIS is stored where dof = 0")
    if used.any():
        mean = float(np.mean(nis[used]))
        if not close(mean, s["mean_nis"]):
            fail(path, f"/summary mean_nis {s['mean_nis']} but the rows give {mean}")
        if args.nis_consistent and not (s["mean_nis_band_low"] <= mean <= s["mean_nis_band_high"]):
            fail(path, f"mean NIS {mean:.3f} outside its 95% band [{s['mean_nis_band_low']:.3f}, "
                       f"{s['mean_nis_band_high']:.3f}]")

    # Covariances symmetric positive semidefinite.
    for key in ("position_covariance", "velocity_covariance", "gradient_covariance"):
        c = e[key]
        scale = np.abs(c).max(axis=(1, 2), keepdims=True)
        if np.any(np.abs(c - np.transpose(c, (0, 2, 1))) > 1e-9 * scale):
            fail(path, f"/estimation/{key} is not symmetric (to 1e-9 of its largest entry)")
        lam = np.linalg.eigvalsh(c)
        if np.any(lam < -1e-12 * np.maximum(1.0, np.abs(lam).max(axis=1, keepdims=True))):
            fail(path, f"/estimation/{key} has a negative eigenvalue")

    # Dropped frames: NaN measurement <-> status kMissing (1), after the prior row.
    dropped = np.isnan(e["measured"][:, 0])
    if not np.array_equal(dropped, np.isnan(e["measured"][:, 1])):
        fail(path, "a measurement with one NaN coordinate")
    missing = e["status"] == 1
    if not np.array_equal(dropped[1:], missing[1:]):
        fail(path, "dropped frames are not exactly the rows of status kMissing")
    if int(s["missing"]) != int(missing.sum()):
        fail(path, f"/summary missing {s['missing']} but {missing.sum()} rows are kMissing")

    # RMS errors against the truth, recomputed.
    if "truth/position" in e:
        def rms(err, rows):
            return float(np.sqrt(np.mean(np.sum(err[rows] ** 2, axis=1)))) if rows.any() else float("nan")
        after = np.arange(n) >= 1
        pairs = [("rms_position_error", e["position"] - e["truth/position"], after),
                 ("rms_velocity_error", e["velocity"] - e["truth/velocity"], after),
                 ("rms_measurement_error", e["measured"] - e["truth/position"], after & ~dropped),
                 ("rms_gradient_error", e["gradient"] - e["truth/gradient_at_input_time"],
                  after & ((e["status"] == 0) | (e["status"] == 3)))]
        for key, err, rows in pairs:
            got = rms(err, rows)
            if not close(got, s[key], rel=1e-9):
                fail(path, f"/summary {key} {s[key]} but the datasets give {got}")
        if args.better_than_camera and not s["rms_position_error"] < s["rms_measurement_error"]:
            fail(path, f"the filter's RMS position error {s['rms_position_error']:.3e} m is not below the "
                       f"camera's {s['rms_measurement_error']:.3e} m")
        print(f"{path}: {n} rows; RMS position {1e3 * s['rms_position_error']:.4f} mm (camera "
              f"{1e3 * s['rms_measurement_error']:.4f} mm), velocity {1e3 * s['rms_velocity_error']:.4f} mm/s, "
              f"gradient {s['rms_gradient_error']:.3f} K/m (double-differenced "
              f"{s.get('rms_gradient_error_double_differenced', float('nan')):.3f} K/m); "
              f"mean NIS {s.get('mean_nis', float('nan')):.3f}")
    else:
        print(f"{path}: {n} rows (no truth); mean NIS {s.get('mean_nis', float('nan')):.3f}")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("archives", nargs="+")
    p.add_argument("--better-than-camera", action="store_true")
    p.add_argument("--nis-consistent", action="store_true")
    p.add_argument("--same-as", help="an archive whose estimates must be identical to the first one's")
    args = p.parse_args()
    for a in args.archives:
        check(a, args)
    if args.same_as:
        with h5py.File(args.archives[0], "r") as f, h5py.File(args.same_as, "r") as g:
            for key in ("t", "measured", "position", "velocity", "nis"):
                a, b = f["estimation"][key][()], g["estimation"][key][()]
                if not np.array_equal(a, b, equal_nan=True):
                    sys.exit(f"{args.archives[0]} and {args.same_as}: /estimation/{key} differ")
        print(f"{args.archives[0]} and {args.same_as}: the same estimates")
    print("estimate archives ok")


if __name__ == "__main__":
    main()
