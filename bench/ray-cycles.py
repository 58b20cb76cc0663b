#!/usr/bin/env python3
"""Splits the kernel's time into costs per ray, per range and per sample.

Reads the file engine_bench writes with RAY_CYCLES=FILE (a build with
`--features volcast/ray-cycles`): one line per kernel call with its evaluated samples,
block-skipped samples, ranges and TSC cycles. Fits cycles = a + b*samples +
c*blockskipped + d*ranges by least squares and prints the fit, what share of the cycles
each term explains, and the mean cycles per evaluated sample by ray length.

usage: bench/ray-cycles.py FILE [FILE ...]
"""
import sys

import numpy as np

for path in sys.argv[1:]:
    rows = np.loadtxt(path, ndmin=2)
    s, b, r, t = rows.T
    x = np.column_stack([np.ones_like(s), s, b, r])
    coef, *_ = np.linalg.lstsq(x, t, rcond=None)
    total = t.sum()
    shares = [coef[0] * len(s), coef[1] * s.sum(), coef[2] * b.sum(), coef[3] * r.sum()]
    print(f"{path}: {len(s)} kernel calls; per call {s.mean():.1f} samples, "
          f"{b.mean():.1f} block-skipped, {r.mean():.2f} ranges, {t.mean():.0f} cycles")
    print("  fit, cycles: per call {:.0f}, per sample {:.1f}, per block-skipped sample {:.1f}, "
          "per range {:.0f}".format(*coef))
    print("  share of the cycles: calls {:.2f}, samples {:.2f}, block-skipped {:.2f}, "
          "ranges {:.2f}".format(*(v / total for v in shares)))
    for lo, hi in [(1, 16), (16, 64), (64, 128), (128, 1 << 30)]:
        m = (s >= lo) & (s < hi)
        if m.any():
            print(f"  calls with {lo}-{hi if hi < 1 << 30 else '…'} samples: {m.sum()}, "
                  f"{t[m].sum() / s[m].sum():.1f} cycles per sample")
