#!/usr/bin/python3
"""Independent check of marangoni archives with h5py and NumPy.

For each archive: the schema (attributes, shapes, units), the provenance, and
the physics: the temperature rise and gradient at the droplet are recomputed
here from the archived laser positions and powers with a NumPy pulse sum
(Eqs 2.44-2.46 with the corrected Lemma 2) and the scenario's parameters read
with tomllib, and must match the engine's to 1e-9 relative. Exits 1 on failure.
"""
import sys
import tomllib

import h5py
import numpy as np

UNITS = {"t": "s", "laser_position": "m", "laser_target": "m", "laser_power": "W",
         "gantry_velocity": "m/s", "gantry_current": "A", "droplet_position": "m",
         "droplet_velocity": "m/s", "temperature": "K", "gradient": "K/m"}


def text(v):
    return v.decode() if isinstance(v, bytes) else str(v)


def check(path):
    with h5py.File(path, "r") as f:
        assert text(f.attrs["format"]) == "marangoni-archive", "format"
        assert int(f.attrs["format_version"]) == 1
        for a in ("engine_version", "git_commit", "created_utc", "host", "command_line"):
            assert text(f.attrs[a]), f"empty attribute {a}"
        scenario = tomllib.loads(text(f["scenario/text"][()]))
        ts = {}
        for name, unit in UNITS.items():
            ds = f["timeseries"][name]
            assert text(ds.attrs["units"]) == unit, f"{name} units"
            ts[name] = ds[()]
        n = ts["t"].shape[0]
        for name in UNITS:
            assert ts[name].shape[0] == n, f"{name} length"
            if name in ("t", "laser_power", "temperature"):
                assert ts[name].ndim == 1
            else:
                assert ts[name].shape == (n, 2), f"{name} shape"
        snaps = f["snapshots"]
        if snaps["t"].shape[0]:
            w = snaps["temperature"]
            assert w.shape == (snaps["t"].shape[0], snaps["y"].shape[0], snaps["x"].shape[0])
            assert w.chunks is not None and w.compression == "gzip"
            assert np.all(w[()] >= 0.0)
        summary = dict(f["summary"].attrs)
    # Time grid: uniform with the scenario's step.
    dt = scenario["time"]["step"]
    assert np.allclose(np.diff(ts["t"]), dt, rtol=1e-9, atol=1e-12)
    assert abs(summary["final_time"] - ts["t"][-1]) < 1e-12

    # NumPy pulse sum (left quadrature, 2.46): pulse j at laser_position[j],
    # energy laser_power[j] * dt, emitted at t[j]; needs every step recorded.
    liq, laser = scenario["liquid"], scenario["laser"]
    assert scenario.get("thermal", {}).get("quadrature", "left") == "left"
    assert scenario.get("output", {}).get("record_every", 1) == 1
    rho_cp = liq["density"] * liq["specific_heat"]
    alpha = liq["conductivity"] / rho_cp
    beta = liq["absorption"]
    rl2 = laser.get("radius", 0.0) ** 2 if laser.get("profile", "gaussian") == "gaussian" else 0.0
    xl, p, t = ts["laser_position"], ts["laser_power"], ts["t"]
    worst = 0.0
    for k in np.linspace(1, n - 1, 25).astype(int):
        age = t[k] - t[:k]
        s = 8 * alpha * age + rl2
        d = ts["droplet_position"][k] - xl[:k]
        e = np.exp(-2 * np.sum(d * d, axis=1) / s)
        amp = (2 / np.pi) * beta * p[:k] * dt / rho_cp
        w = np.sum(amp / s * e)
        g = -4 * np.sum((amp / s ** 2 * e)[:, None] * d, axis=0)
        scale_w = max(abs(w), 1e-300)
        scale_g = max(np.linalg.norm(g), 1e-300)
        worst = max(worst, abs(ts["temperature"][k] - w) / scale_w,
                    np.linalg.norm(ts["gradient"][k] - g) / scale_g)
    assert worst < 1e-9, f"engine and NumPy pulse sums differ by {worst:.3e}"
    print(f"{path}: {n} rows, schema ok, NumPy pulse sum agrees to {worst:.2e}")


def main():
    failed = 0
    for path in sys.argv[1:]:
        try:
            check(path)
        except (AssertionError, KeyError) as e:
            print(f"{path}: FAILED: {e}")
            failed += 1
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
