"""dt convergence of the housing's 600 Hz (tooth mesh) acceleration line (issue 12).

Run after:
  for k in 1 2 4 8 16; do
    rotortwin simulate --machine configs/szlh420.toml --duration-s 2.6 \
      --dt-s $(python3 -c "print(1e-4/$k)") --output-every $k --node 19 \
      --pedestal 1 --out /tmp/dt_$k --json; done
Needs numpy. Prints the line's amplitude (Hann, 2 s from t = 0.6 s, sampled
at 10 kHz) at each dt against dt = 6.25e-6 s and a Richardson (dt^2) estimate.
"""
import numpy as np, sys
res = {}
for k in [1, 2, 4, 8, 16]:
    d = np.genfromtxt(f'/tmp/dt_{k}/timeseries.csv', delimiter=',', names=True)
    t = d['t_s']; m = t >= 0.6 - 1e-9
    out = []
    for col in ['p1_ax_m_per_s2', 'p1_ay_m_per_s2']:
        x = d[col][m][:20000]
        x = x - x.mean()
        n = len(x); w = 0.5 - 0.5*np.cos(2*np.pi*np.arange(n)/n)
        X = np.fft.rfft(x*w) * 2 / w.sum()
        f = np.fft.rfftfreq(n, 1e-4)
        i = np.argmin(abs(f - 600.0))
        j = i - 3 + np.argmax(abs(X[i-3:i+4]))
        out.append((f[j], abs(X[j])))
    res[k] = out
ref = res[16]
for k in [1, 2, 4, 8, 16]:
    dt = 1e-4 / k
    print(f"dt = {dt:.3e} s: x {res[k][0][1]:.5e} ({100*(res[k][0][1]/ref[0][1]-1):+.2f} %) at {res[k][0][0]:.1f} Hz, y {res[k][1][1]:.5e} ({100*(res[k][1][1]/ref[1][1]-1):+.2f} %)")
# Richardson (dt^2) estimate of the converged value from the two finest
for ax in range(2):
    a8, a16 = res[8][ax][1], res[16][ax][1]
    conv = a16 + (a16 - a8) / 3
    print("axis", "xy"[ax], "Richardson converged", f"{conv:.5e}", "; errors:", ", ".join(f"{1e-4/k:.2e}: {100*(res[k][ax][1]/conv-1):+.2f} %" for k in [1,2,4,8,16]))
