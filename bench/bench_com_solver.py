"""CoM-solver time vs clip length: O(n) banded BVP (solve_com) vs the paper's recursion (Eqs. 11-12).

Run: .venv/bin/python bench/bench_com_solver.py [--rate 100]
Prints, per n: banded time, recursion time (or 'overflow'), max |difference| (m) and the Eq. 7
residual; then the largest n (padded clip incl. 2 x 3 s) where the recursion still works.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from retarget_ros.com_solver import (  # noqa: E402
    ComSolverOverflowError,
    eq7_residual,
    solve_com,
    solve_com_recursive,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import report  # noqa: E402


def clip(n, rate):
    t = np.arange(n) / rate
    p = np.column_stack([0.05 * np.sin(2 * np.pi * 0.5 * t) + 0.1 * np.sin(2 * np.pi * 0.01 * t),
                         0.08 * np.sin(2 * np.pi * 0.3 * t)])
    z = 0.65 + 0.02 * np.sin(2 * np.pi * 0.7 * t)
    return p, z


def best_of(fn, repeat):
    best = np.inf
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--no-limit-search", action="store_true")
    args = ap.parse_args()
    rate = args.rate
    print(f"rate {rate:g} Hz, padding 3 s each end, z = 0.65 +- 0.02 m")
    print(f"{'n':>9} {'banded [s]':>11} {'us/frame':>9} {'recursion [s]':>14} {'us/frame':>9} {'max|diff| [m]':>14} {'Eq.7 resid [m]':>15}")
    for n in (1_000, 10_000, 100_000, 1_000_000):
        p, z = clip(n, rate)
        tb, a = best_of(lambda p=p, z=z: solve_com(p, z, rate), 3 if n < 1_000_000 else 1)
        res = eq7_residual(a).max()
        tr = None
        try:
            tr, b = best_of(lambda p=p, z=z: solve_com_recursive(p, z, rate), 1)
            diff = np.abs(a.com_xy - b.com_xy).max()
            rec = f"{tr:14.4f} {tr / n * 1e6:9.2f} {diff:14.2e}"
        except ComSolverOverflowError:
            rec = f"{'overflow':>14} {'-':>9} {'-':>14}"
        print(f"{n:9d} {tb:11.5f} {tb / n * 1e6:9.3f} {rec} {res:15.2e}")
        report(f"com_solver_banded_n{n}", tb * 1e3, "ms", "O(n) tridiagonal")
        report(f"com_solver_recursion_n{n}", None if tr is None else tr * 1e3, "ms",
               "paper Eqs. 11-12 (null: overflows)")
    if not args.no_limit_search:
        lo, hi = 1_000, 100_000
        while hi - lo > 10:
            mid = (lo + hi) // 2
            p, z = clip(mid, rate)
            try:
                b = solve_com_recursive(p, z, rate)
                lo = mid
            except ComSolverOverflowError:
                hi = mid
        p, z = clip(lo, rate)
        a, b = solve_com(p, z, rate), solve_com_recursive(p, z, rate)
        pad = a.pad_frames
        report("com_solver_recursion_limit", lo, "frames", f"at {rate:g} Hz")
        print(f"recursion limit at {rate:g} Hz: works up to n = {lo} clip frames ({(lo + 2 * pad) / rate:.1f} s padded), "
              f"overflows at n = {hi}; max |diff| to banded just below the limit: {np.abs(a.com_xy - b.com_xy).max():.2e} m")
        for frac in (0.5, 0.9, 0.99):
            n = int(lo * frac)
            p, z = clip(n, rate)
            a, b = solve_com(p, z, rate), solve_com_recursive(p, z, rate)
            print(f"  n = {n:6d} ({frac:.0%} of the limit): max |diff| {np.abs(a.com_xy - b.com_xy).max():.2e} m")


if __name__ == "__main__":
    main()
