#!/usr/bin/env python3
"""Peer validation of `rotortwin modes` against ROSS (petrobras/ross).

Builds the SZLH420 rotor of configs/szlh420.toml in ROSS with the issue's
validation set-up (linear supports k_i, c_i at nodes 2 and 9, no Rayleigh
damping, the gear as a rigid disk with Ip = M r^2 / 2, r = 0.2524 m,
Id = Ip / 2), runs the modal analysis at 0 and 300 r/min, runs
`rotortwin modes` on the same set-up, and prints the first eight modes (four
whirl pairs) of each with the relative difference.

Not part of CI. To run it:
    python3 -m venv /tmp/rossenv
    /tmp/rossenv/bin/pip install ross-rotordynamics "plotly<6"
    cargo build --release
    /tmp/rossenv/bin/python docs/validation/ross_compare.py [--shear cowper|hutchinson]
(ROSS 2.3 imports with plotly 5; plotly 7 removed a trace type it uses.)
Exit status 1 if any of the eight frequencies differs by more than 0.5 %.
"""
import argparse
import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import ross as rs

ROOT = Path(__file__).resolve().parents[2]
MACHINE = ROOT / "configs" / "szlh420.toml"


def build_ross(machine, shear):
    mat = machine["material"]
    steel = rs.Material(name="SZLH420_steel", rho=mat["density_kg_per_m3"],
                        E=mat["youngs_modulus_gpa"] * 1e9, Poisson=mat["poisson_ratio"])
    shaft = []
    for i, e in enumerate(machine["shaft"]["elements"]):
        shaft.append(rs.ShaftElement(
            L=e["length_mm"] * 1e-3, idl=e["inner_diameter_mm"] * 1e-3,
            odl=e["outer_diameter_mm"] * 1e-3, material=steel, n=i,
            shear_effects=True, rotary_inertia=True, gyroscopic=True,
            shear_method_calc=shear))
    g = machine["gear"]
    r = 0.2524
    ip = g["mass_kg"] * r * r / 2.0
    disk = rs.DiskElement(n=g["node"] - 1, m=g["mass_kg"], Id=ip / 2.0, Ip=ip)
    bearings = []
    for key in ("1", "2"):
        b = machine["bearings"][key]
        bearings.append(rs.BearingElement(n=b["node"] - 1, kxx=b["stiffness_n_per_m"],
                                          kyy=b["stiffness_n_per_m"],
                                          cxx=b["damping_ns_per_m"], cyy=b["damping_ns_per_m"]))
    return rs.Rotor(shaft, [disk], bearings), ip


def ross_modes(rotor, rpm, count):
    modal = rotor.run_modal(speed=rpm * math.pi / 30.0, num_modes=2 * count + 8, sparse=False)
    whirl = modal.whirl_direction()
    out = []
    # ROSS has 6 DOF a node: keep the lateral (bending) modes only, as
    # rotortwin models the two bending planes (4 DOF a node).
    for i, (wd, wn, ld) in enumerate(zip(modal.wd, modal.wn, modal.log_dec)):
        if wd > 1e-3 and getattr(modal.shapes[i], "mode_type", "Lateral") == "Lateral":
            out.append((wd / (2 * math.pi), wn / (2 * math.pi), str(whirl[i]).lower()))
    out.sort()
    return out[:count]


def rotortwin_modes(binary, rpm, count, ip, shear):
    sets = ["bearings.support=linear", "damping.alpha0=0", "damping.beta0=0",
            "gear.model=rigid-disk", "die.process_load=none",
            f"gear.polar_inertia_kg_m2={ip!r}", f"gear.diametral_inertia_kg_m2={ip / 2.0!r}",
            f"shaft.shear_coefficient={shear}"]
    cmd = [str(binary), "modes", "--machine", str(MACHINE), "--speed-rpm", str(rpm),
           "--count", str(count), "--json"]
    for s in sets:
        cmd += ["--set", s]
    res = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    return [(m["frequency_hz"], m["whirl"]) for m in res["modes"]]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shear", default="cowper", choices=["cowper", "hutchinson"])
    ap.add_argument("--binary", default=str(ROOT / "target" / "release" / "rotortwin"))
    ap.add_argument("--tolerance", type=float, default=0.005)
    args = ap.parse_args()
    machine = tomllib.loads(MACHINE.read_text())
    rotor, ip = build_ross(machine, args.shear)
    worst = 0.0
    print(f"ROSS {rs.__version__}, shear coefficient: {args.shear}")
    for rpm in (0.0, 300.0):
        ross = ross_modes(rotor, rpm, 8)
        ours = rotortwin_modes(args.binary, rpm, 8, ip, args.shear)
        print(f"\n{rpm:.0f} r/min\n  mode   ROSS wd [Hz]   rotortwin [Hz]   diff [%]  whirl ROSS / rotortwin")
        for i, ((f_r, _, w_r), (f_o, whirl)) in enumerate(zip(ross, ours)):
            d = (f_o - f_r) / f_r
            worst = max(worst, abs(d))
            print(f" {i + 1:>4} {f_r:>14.4f} {f_o:>16.4f} {100 * d:>+10.4f}  {w_r} / {whirl}")
    print(f"\nlargest difference: {100 * worst:.2e} % (tolerance {100 * args.tolerance:.2f} %)")
    sys.exit(0 if worst <= args.tolerance else 1)


if __name__ == "__main__":
    main()
