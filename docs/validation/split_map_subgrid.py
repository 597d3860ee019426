"""How much a coarser two-sensor map would miss (issue 37, item 3).

For every cached two-sensor map (`split-map-*.json` in the tests' cache,
`target/tmp/twin-cache`, left by the validation tier), drop grid nodes along
one axis, interpolate the dropped nodes linearly in log from the kept ones
(as `SplitMap::features` interpolates), and compare with the computed value.
The error is in log units (0.05 is the model floor the fit adds to every
feature; 0.69 is a factor of 2).

    python3 -m pip install numpy
    python3 docs/validation/split_map_subgrid.py [CACHE_DIR]
"""

import glob
import json
import sys

import numpy as np

CACHE = sys.argv[1] if len(sys.argv) > 1 else "target/tmp/twin-cache"


def load(path):
    m = json.load(open(path))
    s = m["spec"]
    ns, nc, ne = len(s["speed_rpm"]), len(s["clearance_um"]), len(s["eccentricity_m"])
    v = np.array([[p[k]["values"] for k in range(2)] for p in m["points"]])
    return s, np.log(np.maximum(v, 1e-12)).reshape(ns, nc, nc, ne, 2, 8)


def interpolate(v, axis, grid, keep):
    g, kept = np.asarray(grid), np.asarray(keep)
    vk = np.take(v, kept, axis=axis)
    out = np.empty_like(v)
    for i, x in enumerate(g):
        j = min(max(np.searchsorted(g[kept], x, side="right") - 1, 0), len(kept) - 2)
        t = (x - g[kept][j]) / (g[kept][j + 1] - g[kept][j])
        sl = [slice(None)] * v.ndim
        sl[axis] = i
        out[tuple(sl)] = np.take(vk, j, axis=axis) * (1 - t) + np.take(vk, j + 1, axis=axis) * t
    return out


def candidates(s):
    c = s["clearance_um"]
    return {
        "eccentricity: 3 of 5": (3, s["eccentricity_m"], [0, 2, 4], 5 / 3),
        "eccentricity: 2 of 5 (ends)": (3, s["eccentricity_m"], [0, 4], 5 / 2),
        "speed: 3 of 5": (0, s["speed_rpm"], [0, 2, 4], 5 / 3),
        "bearing 1's clearance: every 20 um above 40": (
            1, c, [i for i, x in enumerate(c) if x <= 40 or x in (60, 80, 100, 120)], 14 / 11),
    }


def main():
    files = sorted(glob.glob(f"{CACHE}/split-map-*.json"))
    if not files:
        sys.exit(f"no split-map-*.json in {CACHE}: run the validation tier first")
    rows = {}
    for f in files:
        s, v = load(f)
        for name, (axis, grid, keep, gain) in candidates(s).items():
            drop = [i for i in range(len(grid)) if i not in keep]
            err = np.take(np.abs(interpolate(v, axis, grid, keep) - v), drop, axis=axis)
            rows.setdefault(name, [gain, []])[1].append(err.ravel())
    print(f"{len(files)} maps\n")
    print("| dropped | fewer runs | median | p90 | p99 | share above the 0.05 floor |")
    print("|---|---|---|---|---|---|")
    for name, (gain, errs) in rows.items():
        e = np.concatenate(errs)
        print(f"| {name} | {gain:.2f} x | {np.median(e):.3f} | {np.percentile(e, 90):.2f} "
              f"| {np.percentile(e, 99):.2f} | {np.mean(e > 0.05):.0%} |")


if __name__ == "__main__":
    main()
