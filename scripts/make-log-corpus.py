"""Writes the seeds of the log readers' mutation test (tests/log_fuzz.rs) into tests/corpus/: one small valid
file per format, 24 sensor_msgs/Imu readings at 100 Hz (and a status topic beside them) as a ROS 1 bag
(uncompressed and bz2 chunks), a ROS 2 bag's MCAP and sqlite3 files, and a PX4 ULog (sensor_combined, written
by the format's specification). Seeded: the same bytes every run. Needs numpy and rosbags (the peers' venv:
`target/peers-venv/bin/python scripts/make-log-corpus.py`). The files are checked in; rerun only to change them."""
import pathlib
import shutil
import struct
import sys
import tempfile

import numpy as np
from rosbags.rosbag1 import Writer as W1
from rosbags.rosbag2 import StoragePlugin, Writer as W2
from rosbags.typesys import Stores, get_typestore

out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "tests/corpus")
out.mkdir(parents=True, exist_ok=True)
rng = np.random.default_rng(11)
readings = [(1_700_000_000_000_000_000 + k * 10_000_000, rng.normal(0, 0.01, 3)) for k in range(24)]


def imu(ts, i, ns, w, ros1):
    T = ts.types
    h = T["std_msgs/msg/Header"](**({"seq": i} if ros1 else {}), stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), frame_id="imu")
    V, Q, z = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"], np.zeros(9)
    return T["sensor_msgs/msg/Imu"](header=h, orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=z,
                                    angular_velocity=V(x=w[0], y=w[1], z=w[2]), angular_velocity_covariance=z,
                                    linear_acceleration=V(x=0.0, y=0.0, z=9.81), linear_acceleration_covariance=z)


def fill(w, ts, ros1, ser):
    c = w.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=ts)
    st = w.add_connection("/status", "std_msgs/msg/String", typestore=ts)
    for k, (ns, g) in enumerate(readings):
        w.write(c, ns, ser(imu(ts, k, ns, g, ros1), "sensor_msgs/msg/Imu"))
        if k % 8 == 0:
            w.write(st, ns, ser(ts.types["std_msgs/msg/String"](data="ok"), "std_msgs/msg/String"))


ts1 = get_typestore(Stores.ROS1_NOETIC)
for name, fmt in (("imu.bag", None), ("imu_bz2.bag", W1.CompressionFormat.BZ2)):
    (out / name).unlink(missing_ok=True)
    w = W1(out / name)
    if fmt is not None:
        w.set_compression(fmt)
    with w:
        fill(w, ts1, True, ts1.serialize_ros1)
ts2 = get_typestore(Stores.ROS2_HUMBLE)
for name, plugin, ext in (("imu.mcap", StoragePlugin.MCAP, "mcap"), ("imu.db3", StoragePlugin.SQLITE3, "db3")):
    with tempfile.TemporaryDirectory() as d:
        bag = pathlib.Path(d) / "bag"
        with W2(bag, version=8, storage_plugin=plugin) as w:
            fill(w, ts2, False, ts2.serialize_cdr)
        shutil.copy(next(bag.glob("*." + ext)), out / name)

# PX4 ULog (docs.px4.io, "ULog File Format"): header, a flag bits message, a format, a subscription, data
u = bytearray(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", 0))


def msg(ty, body):
    u.extend(struct.pack("<HB", len(body), ord(ty)) + body)


msg("B", bytes(40))
msg("F", b"sensor_combined:uint64_t timestamp;float[3] gyro_rad;uint32_t gyro_integral_dt;int32_t accelerometer_timestamp_relative;float[3] accelerometer_m_s2;")
msg("A", struct.pack("<BH", 0, 0) + b"sensor_combined")
for k, (_, g) in enumerate(readings):
    t = 1_000_000 + k * 4000
    msg("D", struct.pack("<H", 0) + struct.pack("<Q3fIi3f", t, *g.astype(np.float32), 4000, 0, 0.0, 0.0, -9.81))
(out / "imu.ulg").write_bytes(bytes(u))
for f in sorted(out.iterdir()):
    print(f"{f}: {f.stat().st_size} bytes")
