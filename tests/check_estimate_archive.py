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
gantry-dual (/estimation/gantry) and liquid-dual (/estimation/liquid):
  - the true parameters stored (truth/parameters) against the scenario's own
    TOML (/scenario/text, read here with tomllib): c_L/m_L, b_L/m_L from
    [gantry]; alpha = k/(rho c_p), beta/(rho c_p) from [liquid];
  - the NIS from the stored innovation and its covariance, and the summary's
    mean NIS; the final parameters, their sigma and the "within 2 sigma"
    flags of /summary from the last row; covariances symmetric PSD;
  - gantry: every report within half a quantum of the true position (noise
    0) and on the 0.001 mm grid, the RMS position error from the datasets;
  - liquid: its measurement is the droplet filter's gradient (rows at
    /estimation/input_time), the RMS gradient error from the datasets.
--same-as OTHER: /estimation/position and velocity equal OTHER's bit for bit
(the same frames through a tracked CSV and from the archive).
--truth-within-2sigma: the duals' final parameters lie within 2 sigma of the truth;
--learned GROUP_NAME=F (repeatable, e.g. liquid_heating_gain=0.5): that
parameter's final sigma is at most F times its prior's (row 0).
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


def check_spd(path, key, c):
    scale = np.abs(c).max(axis=(1, 2), keepdims=True)
    if np.any(np.abs(c - np.transpose(c, (0, 2, 1))) > 1e-9 * scale):
        fail(path, f"/estimation/{key} is not symmetric (to 1e-9 of its largest entry)")
    lam = np.linalg.eigvalsh(c)
    if np.any(lam < -1e-12 * np.maximum(1.0, np.abs(lam).max(axis=1, keepdims=True))):
        fail(path, f"/estimation/{key} has a negative eigenvalue")


def check_dual(path, args, e, s, scenario, group, names, truth):
    """The parameter group /estimation/GROUP of gantry-dual or liquid-dual."""
    g = {k[len(group) + 1:]: v for k, v in e.items() if k.startswith(group + "/")}
    n = g["t"].shape[0]
    for k, v in g.items():
        if k != "truth/parameters" and v.shape[0] != n:
            fail(path, f"/estimation/{group}/{k} has {v.shape[0]} rows, /estimation/{group}/t {n}")
    if not np.all(np.diff(g["t"]) >= 0):
        fail(path, f"/estimation/{group}/t decreases")
    if not np.allclose(g["truth/parameters"], truth, rtol=1e-12, atol=0):
        fail(path, f"/estimation/{group}/truth/parameters {g['truth/parameters']} but the scenario gives {truth}")
    # NIS from the innovations.
    used = np.isfinite(g["nis"])
    for k in range(n):
        if used[k]:
            sk, Sk = g["innovation"][k], g["innovation_covariance"][k]
            nis = sk @ np.linalg.solve(Sk, sk)
            if not close(nis, g["nis"][k], rel=1e-8):
                fail(path, f"/estimation/{group} row {k}: NIS {g['nis'][k]} stored, {nis} recomputed")
        elif np.any(np.isfinite(g["innovation"][k])):
            fail(path, f"/estimation/{group} row {k}: an innovation without a NIS")
    mean = float(np.mean(g["nis"][used])) if used.any() else float("nan")
    if used.any() and not close(mean, s[f"{group}_mean_nis"]):
        fail(path, f"/summary {group}_mean_nis {s[f'{group}_mean_nis']} but the rows give {mean}")
    for key in ("parameter_covariance",) + (("state_covariance",) if group == "gantry" else ("gradient_covariance",)):
        check_spd(path, f"{group}/{key}", g[key])
    # The final parameters and the summary's flags.
    p, cov = g["parameters"][-1], g["parameter_covariance"][-1]
    inside = []
    for i, name in enumerate(names):
        sigma = float(np.sqrt(cov[i, i]))
        if not close(p[i], s[f"{group}_final_{name}"]) or not close(sigma, s[f"{group}_{name}_sigma"]):
            fail(path, f"/summary {group}_final_{name} / _sigma disagree with the last row")
        within = abs(p[i] - truth[i]) <= 2.0 * sigma
        if within != bool(s[f"{group}_{name}_within_2sigma"]):
            fail(path, f"/summary {group}_{name}_within_2sigma {s[f'{group}_{name}_within_2sigma']} but "
                       f"|{p[i]:.6g} - {truth[i]:.6g}| vs 2 sigma {2 * sigma:.3g} says {within}")
        factor = dict(args.learned).get(f"{group}_{name}")
        if factor is not None and not sigma <= factor * np.sqrt(g["parameter_covariance"][0][i, i]):
            fail(path, f"{group} {name}: the final sigma {sigma:.3g} is not below {factor} x the prior's")
        if args.truth_within_2sigma and not within:
            fail(path, f"{group} {name}: {p[i]:.6g} is not within 2 sigma ({2 * sigma:.3g}) of the truth {truth[i]:.6g}")
        inside.append(f"{name} {p[i]:.5g} +- {sigma:.2g} (truth {truth[i]:.5g}, prior {g['parameters'][0][i]:.5g})")
    if group == "gantry":
        err = g["measured"][1:] - g["truth/position"][1:]
        q = s["gantry_report_quantum"]
        if s["gantry_report_noise"] == 0.0 and q > 0.0:
            if np.abs(err).max() > 0.5 * q * (1 + 1e-6):
                fail(path, f"a report is {np.abs(err).max():.3g} m from the truth, more than half a quantum")
            if np.abs(g["measured"] / q - np.round(g["measured"] / q)).max() > 1e-6:
                fail(path, "a report is not on the quantum's grid")
        rms = float(np.sqrt(np.mean(np.sum((g["position"][1:] - g["truth/position"][1:]) ** 2, axis=1))))
        if not close(rms, s["gantry_rms_position_error"]):
            fail(path, f"/summary gantry_rms_position_error {s['gantry_rms_position_error']} but the datasets give {rms}")
        print(f"{path}: gantry {n - 1} reports; {'; '.join(inside)}; mean NIS {mean:.3f}; RMS position "
              f"{1e6 * rms:.3f} um")
    else:
        if not np.array_equal(g["t"], e["input_time"]):
            fail(path, "/estimation/liquid/t is not the droplet filter's input_time")
        meas = np.isfinite(g["measured"][:, 0])
        if not np.array_equal(g["measured"][meas], e["gradient"][meas]):
            fail(path, "/estimation/liquid/measured is not the droplet filter's gradient")
        if not np.all(meas[1:] == np.isin(e["status"][1:], (0, 3))):
            fail(path, "the liquid filter's measurements are not the droplet filter's measured rows")
        if "truth/gradient_at_droplet" in g:
            err = g["gradient_at_droplet"][1:] - g["truth/gradient_at_droplet"][1:]
            rms = float(np.sqrt(np.mean(np.sum(err ** 2, axis=1))))
            if not close(rms, s["liquid_rms_gradient_error"]):
                fail(path, f"/summary liquid_rms_gradient_error {s['liquid_rms_gradient_error']} but the "
                           f"datasets give {rms}")
        print(f"{path}: liquid {int(meas.sum())} updates; {'; '.join(inside)}; mean NIS {mean:.3f}")


def scenario_truth(path, text):
    import tomllib
    sc = tomllib.loads(text)
    gantry = sc.get("gantry", {})
    liquid = sc.get("liquid", {})
    out = {}
    if gantry:
        m = gantry.get("mass", 1.0)
        out["gantry"] = np.array([gantry.get("friction", 2.0) / m, gantry.get("gain", 10.0) / m])
    if liquid:
        rc = liquid["density"] * liquid["specific_heat"]
        out["liquid"] = np.array([liquid["conductivity"] / rc, liquid["absorption"] / rc])
    return out


def check(path, args):
    with h5py.File(path, "r") as f:
        if "estimation" in f and "gantry" in f["estimation"] and "t" not in f["estimation"]:
            e = {}
            f["estimation"].visititems(lambda k, v: e.__setitem__(k, v[()]) if isinstance(v, h5py.Dataset) else None)
            s = {k: float(v) for k, v in f["summary"].attrs.items()}
            text = f["scenario/text"][()]
            text = text.decode() if isinstance(text, bytes) else str(text)
            check_dual(path, args, e, s, text, "gantry", ("drag_ratio", "gain_ratio"),
                       scenario_truth(path, text)["gantry"])
            return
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
        text = f["scenario/text"][()] if "scenario/text" in f else b""
        text = text.decode() if isinstance(text, bytes) else str(text)
    for k, u in units.items():
        if u is None:
            fail(path, f"/estimation/{k} has no units attribute")
    n = e["t"].shape[0]
    if n < 3:
        fail(path, f"only {n} rows")
    for k, v in e.items():
        if not k.startswith("liquid/") and v.shape[0] != n:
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
        check_spd(path, key, e[key])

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
    if "liquid/t" in e:
        check_dual(path, args, e, s, text, "liquid", ("diffusivity", "heating_gain"),
                   scenario_truth(path, text)["liquid"])


def main():
    p = argparse.ArgumentParser()
    p.add_argument("archives", nargs="+")
    p.add_argument("--better-than-camera", action="store_true")
    p.add_argument("--nis-consistent", action="store_true")
    p.add_argument("--truth-within-2sigma", action="store_true")
    p.add_argument("--learned", action="append", default=[],
                   type=lambda v: (v.split("=")[0], float(v.split("=")[1])),
                   help="GROUP_NAME=F (e.g. gantry_drag_ratio=0.01): that parameter's final sigma is at most F "
                        "times the prior's")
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
