#!/usr/bin/python3
"""E1(x) by SciPy (scipy.special.exp1, Cephes/specfun), a peer of
kernels::exponential_integral_e1: 240 log-uniform points in [1e-6, 700) from a
fixed seed, plus every quarter-octave boundary in [0.5, 512]. Writes
tests/data/e1_scipy.csv (x, E1(x), 17 significant digits). Run once; the test
(kernels_test ExponentialIntegral.MatchesScipy) reads the committed file."""
import numpy as np
from scipy.special import exp1

rng = np.random.default_rng(20261224)
x = np.exp(rng.uniform(np.log(1e-6), np.log(699.9), 240))
bounds = [m * 2.0 ** e for e in range(-1, 10) for m in (1.0, 1.25, 1.5, 1.75)]
x = np.concatenate([x, bounds])
with open("tests/data/e1_scipy.csv", "w") as f:
    f.write(f"# x, E1(x) by scipy.special.exp1 (SciPy {__import__('scipy').__version__}); tests/data/make_e1_scipy.py\n")
    for v in x:
        f.write(f"{v:.17g},{exp1(v):.17g}\n")
