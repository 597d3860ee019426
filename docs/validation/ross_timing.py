#!/usr/bin/env python3
"""Side-by-side timing of ROSS and rotortwin on the linear-support rotor
(issue 12, item 4). Not part of CI.

The rotor is ross_compare.py's (imported): the SZLH420 shaft of
configs/szlh420.toml with linear supports k_i, c_i at nodes 2 and 9, no
Rayleigh damping, no process load, the gear as a rigid disk (Ip = M r^2 / 2,
r = 0.2524 m, Id = Ip / 2), Cowper's shear coefficient, no gravity.

The load is the gear's unbalance at node 6, M e omega^2 = 113 kg x 2 mm x
omega^2 (223.1 N at 300 r/min), turning with the shaft. It is applied as
`rotortwin simulate` applies it (crates/model/src/model/gear.rs, ccw):
    F_x = M e omega^2 sin(omega t),  F_y = -M e omega^2 cos(omega t)
(the mass at the bottom at t = 0). The rotortwin run sets
`gear.model = "unbalance"`: the gear as a rigid disk with its unbalance and
no mesh, the unbalance a force of time on the gear node's two "nonlinear"
DOFs (the fast integrator's condensed Newton on them has no tangent and
stops after one iteration). Until the third session this script kept
`gear.model = "mesh"` with the mesh switched off (zero stiffness variation,
transmission error, damping and friction, a 1 m backlash): the same forces
to the last bit (checked on the node-19 CSV), at twice the cost, since the
mesh's backlash and phase were still evaluated at every step. benches/newmark.rs
(`linear_unbalance`) applies the same magnitude at the same node through the
library with the phase a quarter turn earlier (F_x = cos, F_y = sin) and the
default Rayleigh damping; neither changes the cost of a step.

Both start from rest (u = v = 0) at t = 0 with the force already on: ROSS's
lsim from a zero state with F(0) as the first sample, rotortwin with
`--start rest` (its initial acceleration is M^-1 F(0)).

Timed: ROSS `rotor.run_time_response(speed, F, t)` with its default method
(scipy.signal.lsim of the state-space model, first-order hold), wall and CPU
time of the call (the force array is built before); rotortwin: the wall time
of the `rotortwin simulate` process (parse, assemble, integrate, write the
CSV and the figures) and its own `wall_s` (the integration call only). Each
is run --repeats times, alternating; medians are printed.

Agreement, node 19 (the die), x and y:
- the check (exit status): the 1X (5 Hz) amplitude and phase from a
  least-squares fit (cos, sin, constant) over the last --fit-revs
  revolutions, amplitude within --tolerance (relative) and phase within
  --phase-tolerance-deg;
- printed, not checked: the largest difference over the whole record divided
  by the largest |displacement|. The force switching on at t = 0 starts free
  vibration of every mode, and with no Rayleigh damping it does not die out
  in 1 s; lsim integrates it exactly (the input is linear between samples),
  Newmark's average acceleration lengthens a mode's period by about
  (omega dt)^2 / 12, which for the 1231/1238 Hz whirl pair is 5e-4 at
  dt = 1e-5 s and turns into a phase error of radians over 1 s. --dt-study
  reruns rotortwin (untimed) at dt / 2 and dt / 4 to show that difference
  fall as dt^2.

To run it (ROSS 3.x needs Python 3.13):
    $(pyenv root)/versions/3.13.0/bin/python3.13 -m venv /tmp/rossenv313
    /tmp/rossenv313/bin/pip install ross-rotordynamics==3.1.0
    cargo build --release
    /tmp/rossenv313/bin/python docs/validation/ross_timing.py [--binary target/release/rotortwin]
Exit status 1 if the 1X amplitude or phase differ by more than the tolerances.
"""
import argparse
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ross_compare import MACHINE, ROOT, build_ross, rs  # noqa: E402

PROBE = 19  # the die node, the paper's numbering
UNBALANCE_MASS_KG = 113.0  # configs/szlh420.toml gear.mass_kg
UNBALANCE_ECC_M = 2e-3  # gear.eccentricity_mm


def rotortwin_cmd(binary, ip, rpm, duration, dt, out):
    sets = ["bearings.support=linear", "damping.alpha0=0", "damping.beta0=0",
            "die.process_load=none", "gravity.acceleration_m_per_s2=0",
            "shaft.shear_coefficient=cowper",
            f"gear.polar_inertia_kg_m2={ip!r}", f"gear.diametral_inertia_kg_m2={ip / 2.0!r}",
            # the rigid disk with its unbalance, no mesh (see the module doc)
            "gear.model=unbalance",
            f"gear.mass_kg={UNBALANCE_MASS_KG!r}", f"gear.eccentricity_mm={UNBALANCE_ECC_M * 1e3!r}"]
    cmd = [str(binary), "simulate", "--machine", str(MACHINE), "--speed-rpm", repr(rpm),
           "--duration-s", repr(duration), "--dt-s", repr(dt), "--start", "rest",
           "--node", str(PROBE), "--out", str(out), "--json"]
    for s in sets:
        cmd += ["--set", s]
    return cmd


def run_rotortwin(cmd):
    """Wall and CPU time of the process, and its JSON summary."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    out, err = p.stdout.read(), p.stderr.read()
    if p.returncode != 0:
        sys.exit(f"rotortwin failed ({p.returncode}):\n{err}")
    return wall, ru.ru_utime + ru.ru_stime, json.loads(out)


def read_rotortwin_csv(path):
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return data[:, 0], data[:, 1], data[:, 2]


def ross_force(rotor, t, w, gear_index):
    fe = UNBALANCE_MASS_KG * UNBALANCE_ECC_M * w * w
    F = np.zeros((t.size, rotor.ndof))
    F[:, rotor.number_dof * gear_index + 0] = fe * np.sin(w * t)
    F[:, rotor.number_dof * gear_index + 1] = -fe * np.cos(w * t)
    return F, fe


def run_ross(rotor, w, F, t):
    c0, t0 = time.process_time(), time.perf_counter()
    res = rotor.run_time_response(w, F, t)
    return time.perf_counter() - t0, time.process_time() - c0, res


def fit_1x(t, x, w, t_from):
    """Amplitude and phase (of cos(w t + phi)) of the 1X part over t >= t_from,
    with a constant, by least squares."""
    m = t >= t_from - 1e-12
    a = np.column_stack([np.cos(w * t[m]), np.sin(w * t[m]), np.ones(m.sum())])
    (c, s, _), *_ = np.linalg.lstsq(a, x[m], rcond=None)
    return math.hypot(c, s), math.atan2(-s, c)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binary", default=str(ROOT / "target" / "release" / "rotortwin"))
    ap.add_argument("--speed-rpm", type=float, default=300.0)
    ap.add_argument("--duration-s", type=float, default=1.0)
    ap.add_argument("--dt-s", type=float, default=1e-5)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--fit-revs", type=int, default=4,
                    help="revolutions at the end of the run for the 1X fit")
    ap.add_argument("--tolerance", type=float, default=1e-3,
                    help="relative limit on the 1X amplitude")
    ap.add_argument("--phase-tolerance-deg", type=float, default=0.1)
    ap.add_argument("--keep", action="store_true",
                    help="keep rotortwin's output directory (CSV, figures) and print its path")
    ap.add_argument("--dt-study", action="store_true",
                    help="also run rotortwin (untimed) at dt/2 and dt/4 against the same ROSS record")
    args = ap.parse_args()

    machine = tomllib.loads(MACHINE.read_text())
    rotor, ip = build_ross(machine, "cowper")
    gear_index = machine["gear"]["node"] - 1
    w = args.speed_rpm * math.pi / 30.0
    steps = round(args.duration_s / args.dt_s)
    t = np.arange(steps + 1) * args.dt_s
    F, fe = ross_force(rotor, t, w, gear_index)
    tmp = Path(tempfile.mkdtemp(prefix="ross_timing_"))
    cmd = rotortwin_cmd(args.binary, ip, args.speed_rpm, args.duration_s, args.dt_s, tmp)

    import scipy
    import scipy.linalg
    print(f"ROSS {rs.__version__}, scipy {scipy.__version__}, numpy {np.__version__}, "
          f"Python {sys.version.split()[0]}; rotortwin {args.binary}")
    print(f"{args.speed_rpm:g} r/min, {args.duration_s:g} s at dt = {args.dt_s:g} s ({steps} steps), "
          f"unbalance {fe:.2f} N at node {gear_index + 1}, probe node {PROBE}, from rest")
    print("rotortwin command:\n  " + " ".join(cmd))

    # Where ROSS's time goes (once, outside the medians): the state-space
    # model and the matrix exponential lsim takes of it; the rest of a run is
    # lsim's Python loop of three vector-matrix products a step.
    c = time.perf_counter()
    lti = rotor._lti(w)
    t_lti = time.perf_counter() - c
    ns, ni = lti.A.shape[0], lti.B.shape[1]
    blk = np.zeros((ns + 2 * ni, ns + 2 * ni))
    blk[:ns, :ns], blk[:ns, ns:ns + ni] = lti.A * args.dt_s, lti.B * args.dt_s
    blk[ns:ns + ni, ns + ni:] = np.eye(ni)
    c = time.perf_counter()
    scipy.linalg.expm(blk.T)
    t_expm = time.perf_counter() - c
    print(f"ROSS state space: {ns} states, {ni} inputs ({rotor.number_dof} DOF a node); building it "
          f"{t_lti:.3f} s, lsim's {blk.shape[0]} x {blk.shape[0]} expm {t_expm:.3f} s")

    ross_wall, ross_cpu, rt_wall, rt_cpu, rt_own = [], [], [], [], []
    res = summary = None
    for i in range(args.repeats):
        wa, cpu, res = run_ross(rotor, w, F, t)
        ross_wall.append(wa)
        ross_cpu.append(cpu)
        wb, cpub, summary = run_rotortwin(cmd)
        rt_wall.append(wb)
        rt_cpu.append(cpub)
        rt_own.append(summary["wall_s"])
        print(f"  run {i + 1}: ROSS {wa:.3f} s wall ({cpu:.3f} s CPU); rotortwin process {wb:.3f} s "
              f"wall ({cpub:.3f} s CPU), its wall_s {summary['wall_s']:.3f} s")

    # Agreement on the last runs' node-19 histories.
    k = rotor.number_dof * (PROBE - 1)
    yout = np.asarray(res.yout)
    rx, ry = yout[:, k], yout[:, k + 1]
    tt, ox, oy = read_rotortwin_csv(tmp / "timeseries.csv")
    if tt.size != t.size or np.max(np.abs(tt - t)) > 1e-7:
        sys.exit(f"time grids differ: {tt.size} rotortwin samples, {t.size} ROSS samples")
    peak = max(np.max(np.abs(rx)), np.max(np.abs(ry)))
    dev = max(np.max(np.abs(ox - rx)), np.max(np.abs(oy - ry))) / peak
    t_from = args.duration_s - args.fit_revs * 2 * math.pi / w
    worst_a = worst_p = 0.0
    print(f"\nnode {PROBE}, whole record: largest |x|, |y| ROSS {np.max(np.abs(rx)) * 1e6:.4f}, "
          f"{np.max(np.abs(ry)) * 1e6:.4f} um; rotortwin {np.max(np.abs(ox)) * 1e6:.4f}, "
          f"{np.max(np.abs(oy)) * 1e6:.4f} um")
    print(f"  largest difference over the record / largest |displacement|: {dev:.2e} (not checked)")
    print(f"  1X fit over t >= {t_from:.3f} s ({args.fit_revs} revolutions):")
    for name, r, o in (("x", rx, ox), ("y", ry, oy)):
        (ar, pr), (ao, po) = fit_1x(t, r, w, t_from), fit_1x(t, o, w, t_from)
        da = (ao - ar) / ar
        dp = math.degrees(math.remainder(po - pr, 2 * math.pi))
        worst_a, worst_p = max(worst_a, abs(da)), max(worst_p, abs(dp))
        print(f"    {name}: ROSS {ar * 1e6:.5f} um at {math.degrees(pr):+.3f} deg, rotortwin "
              f"{ao * 1e6:.5f} um at {math.degrees(po):+.3f} deg: {100 * da:+.5f} %, {dp:+.5f} deg")
    if args.dt_study:
        print("  whole-record difference against the same ROSS record, rotortwin at finer dt (untimed):")
        print(f"    dt = {args.dt_s:g} s: {dev:.2e}")
        for div in (2, 4):
            sub = tmp / f"dt_{div}"
            run_rotortwin(rotortwin_cmd(args.binary, ip, args.speed_rpm, args.duration_s,
                                        args.dt_s / div, sub))
            _, fx, fy = read_rotortwin_csv(sub / "timeseries.csv")
            fx, fy = fx[::div], fy[::div]
            d = max(np.max(np.abs(fx - rx)), np.max(np.abs(fy - ry))) / peak
            print(f"    dt = {args.dt_s / div:g} s: {d:.2e}")

    med = statistics.median
    print(f"\nmedian of {args.repeats}:")
    print(f"  ROSS run_time_response (lsim):  {med(ross_wall):.3f} s wall, {med(ross_cpu):.3f} s CPU")
    print(f"  rotortwin simulate, process:    {med(rt_wall):.3f} s wall, {med(rt_cpu):.3f} s CPU")
    print(f"  rotortwin simulate, its wall_s: {med(rt_own):.3f} s "
          f"({summary['newton_iterations_per_step']:.2f} Newton iterations a step)")
    print(f"  ratio ROSS / rotortwin: {med(ross_wall) / med(rt_wall):.1f} x (process wall), "
          f"{med(ross_wall) / med(rt_own):.1f} x (against wall_s), "
          f"{med(ross_cpu) / med(rt_cpu):.1f} x (CPU)")
    ok = worst_a <= args.tolerance and worst_p <= args.phase_tolerance_deg
    print(f"agreement of the 1X response: amplitude {100 * worst_a:.1e} % (tolerance "
          f"{100 * args.tolerance:g} %), phase {worst_p:.1e} deg (tolerance "
          f"{args.phase_tolerance_deg:g} deg): {'ok' if ok else 'FAILED'}")
    if args.keep:
        print(f"rotortwin output kept in {tmp}")
    else:
        shutil.rmtree(tmp, ignore_errors=True)
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
