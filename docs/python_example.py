"""mmae from Python, top to bottom: read a ROS bag, identify the gyro's noise, plot its Allan deviation with
matplotlib next to allantools' on the same readings, and export the noise for Kalibr.

    python docs/python_example.py [BAG_OR_CSV] [OUT_DIR]

Without arguments it reads the shared ADIS16405 ROS 1 bag (../shared/data/ros/) when it is there, else a
simulated record. Needs: mmae (`pip install .` at the repository root), numpy, matplotlib, allantools.
scripts/python-tests.sh runs it (python/tests/test_example.py)."""
import json
import os
import pathlib
import sys

import allantools
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import mmae  # noqa: E402

here = pathlib.Path(__file__).resolve().parent
out = pathlib.Path(sys.argv[2] if len(sys.argv) > 2 else "mmae-python-example")
out.mkdir(exist_ok=True)
bag = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 and sys.argv[1] else here.parent.parent / "shared" / "data" / "ros" / "adis16405_imu1_ros1.bag"

# 1. read: a bag's sensor_msgs/Imu topic as arrays, times [s] and rates [rad/s]
if bag.exists():
    t, gyro = mmae.read(bag)
    name = str(bag)
else:
    print(f"{bag} not found: a simulated static record instead")
    t, gyro = mmae.simulate(duration=600, profile="static", gyro_only=True, q=1e-12, r=1e-6, seed=1)
    name = "simulated"
print(f"{len(t)} readings over {t[-1]:.1f} s")

# 2. identify: the banks, the Allan deviation's coefficients, the Kalibr file (written into out/)
r = mmae.identify(gyro, t=t, name=name, backend="cpu", export=["kalibr"], out=str(out / "identify"), force=True)
for axis, c in r.per_axis.items():
    n = c["N"]
    print(f"{axis}: N = {n['value']:.4e} rad/s/sqrt(Hz) [{n['lo']:.4e}, {n['hi']:.4e}], bank R = {c['R']:.4e} (rad/s)^2")
print((out / "identify" / "kalibr.yaml").read_text().splitlines()[-2])

# 3. the Allan deviation: mmae's (summary.json) against allantools' overlapping deviation
dt = float(np.median(np.diff(t)))
s = r.to_dict()
fig, ax = plt.subplots(figsize=(8, 5))
for a, color in zip(s["allan"]["axes"], ["C3", "C2", "C0"]):
    k = "xyz".index(a["axis"])
    tau = np.array(a["tau_s"])
    taus, adev, _, _ = allantools.oadev(gyro[:, k], rate=1.0 / dt, data_type="freq", taus=tau)
    ax.loglog(tau, np.degrees(a["adev"]) * 3600, "o", color=color, mfc="none", label=f"{a['axis']}: mmae")
    ax.loglog(taus, np.degrees(adev) * 3600, "-", color=color, label=f"{a['axis']}: allantools oadev")
    worst = np.max(np.abs(np.interp(taus, tau, a["adev"]) / adev - 1))
    print(f"{a['axis']}: mmae's Allan deviation against allantools' at {len(taus)} taus: largest difference {worst:.1e} (relative)")
ax.set_xlabel("averaging time tau [s]")
ax.set_ylabel("Allan deviation [deg/h]")
ax.set_title(f"Allan deviation: {pathlib.Path(name).name}")
ax.grid(True, which="both", alpha=0.3)
ax.legend(fontsize=8)
fig.savefig(out / "allan_vs_allantools.png", dpi=110)
print(f"wrote {out / 'allan_vs_allantools.png'}, {out / 'identify'}/ (summary.json, report.html, kalibr.yaml, figures)")
