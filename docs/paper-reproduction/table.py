#!/usr/bin/env python3
"""Prints the tables of docs/paper-reproduction.md from out/paper/*.json."""
import json
from pathlib import Path

O = Path("out/paper")
CASES = [  # name, label, paper max |x| / |y| [mm]
    ("baseline", "baseline (l7 = 60 mm, e = 0.100 m, 10 um)", (2.09, 2.12)),
    ("l7_90", "l7 = 90 mm", None),
    ("l7_120", "l7 = 120 mm", (1.88, 1.92)),
    ("e_0099", "e = 0.099 m", (1.91, 1.92)),
    ("e_0101", "e = 0.101 m", (2.18, 2.21)),
    ("c_40", "clearance 40 um", (2.19, 2.22)),
    ("c_80", "clearance 80 um", (2.32, 2.34)),
]


def main():
    rows = {}
    for name, label, paper in CASES:
        d = json.loads((O / f"{name}.json").read_text())
        rows[name] = d
    for node_i, node in ((0, 19), (1, 2)):
        print(f"\n### Node {node}\n")
        print("| case | max abs x / y [mm] | paper [mm] | mean x / y [mm] (static offset) | p-p x / y [um] (vibration) | dominant x peaks [Hz (um)] | motion x / y |")
        print("|---|---|---|---|---|---|---|")
        for name, label, paper in CASES:
            n = rows[name]["nodes"][node_i]
            assert n["node"] == node
            pk = ", ".join(f"{p['frequency_hz']:.1f} ({p['amplitude_m'] * 1e6:.3f})" for p in n["peaks_x"][:4])
            pp = f"{paper[0]:.2f} / {paper[1]:.2f}" if (paper and node == 19) else "-"
            print(f"| {label} | {n['max_abs_x_m'] * 1e3:.4f} / {n['max_abs_y_m'] * 1e3:.4f} | {pp} | "
                  f"{n['mean_x_m'] * 1e3:.4f} / {n['mean_y_m'] * 1e3:.4f} | {n['pp_x_m'] * 1e6:.3f} / {n['pp_y_m'] * 1e6:.3f} | "
                  f"{pk} | {n['motion']} / {n['motion_y']} |")
    b = rows["baseline"]
    print(f"\nwall time of the baseline run: {b['wall_s']:.2f} s for {b['steps']} steps; "
          f"{b['newton_iterations_per_step']:.2f} Newton iterations a step")
    print("\n### Trends at node 19 (max |x|, mm)\n")
    base = rows["baseline"]["nodes"][0]["max_abs_x_m"] * 1e3
    for name, label, paper in CASES[1:]:
        v = rows[name]["nodes"][0]["max_abs_x_m"] * 1e3
        vy = rows[name]["nodes"][0]["max_abs_y_m"] * 1e3
        print(f"- {label}: {v:.4f} ({v - base:+.4f} against the baseline); |y| {vy:.4f}")


CAL = [  # name, label, paper max |x| / |y| [mm]
    ("cal_baseline", "baseline (fitted)", (2.09, 2.12)),
    ("cal_l7_120", "l7 = 120 mm", (1.88, 1.92)),
    ("cal_e_0099", "e = 0.099 m", (1.91, 1.92)),
    ("cal_e_0101", "e = 0.101 m", (2.18, 2.21)),
    ("cal_c_40", "clearance 40 um", (2.19, 2.22)),
    ("cal_c_80", "clearance 80 um", (2.32, 2.34)),
]


def calibrated():
    """The six-case table with the calibrated machine file."""
    cal = json.loads((O / "calibration.json").read_text())
    print("\n### Calibrated to the baseline: fitted values\n")
    print("| parameter | machine file | fitted | standard error | note |")
    print("|---|---|---|---|---|")
    for p in cal["parameters"]:
        se = p["standard_error"]
        note = f"at the {p['at_bound']} bound" if p["at_bound"] else ""
        print(f"| `{p['key']}` | {p['machine_value']:.6g} | {p['value']:.6g} | "
              f"{'-' if se is None else f'{se:.3g}'} | {note} |")
    print(f"\nchi^2 {cal['chi2_before']:.2f} -> {cal['chi2_after']:.2e}, {cal['iterations']} iterations, "
          f"{cal['evaluations']} model runs, {cal['wall_s']:.2f} s wall\n")
    print("| case | max abs x / y [mm] | paper [mm] | error x / y | within 10 % |")
    print("|---|---|---|---|---|")
    for name, label, paper in CAL:
        n = json.loads((O / f"{name}.json").read_text())["nodes"][0]
        assert n["node"] == 19
        x, y = n["max_abs_x_m"] * 1e3, n["max_abs_y_m"] * 1e3
        ex, ey = x / paper[0] - 1, y / paper[1] - 1
        ok = "yes" if max(abs(ex), abs(ey)) <= 0.10 else "no"
        print(f"| {label} | {x:.4f} / {y:.4f} | {paper[0]:.2f} / {paper[1]:.2f} | "
              f"{ex * 100:+.1f} % / {ey * 100:+.1f} % | {ok} |")


if __name__ == "__main__":
    main()
    calibrated()
