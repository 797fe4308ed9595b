#!/usr/bin/env bash
# Read throughput of the bag and ULog readers against the Python readers a user would otherwise use
# (rosbags for the bags, pyulog for the ULog), on the same files: messages per second, best of 3 runs each.
# mmae's time is `mmae convert` from start to the written CSV (decoding, the CSV checks, writing); the
# peers' is reading every gyro message's stamp and rate into Python floats.
# usage: scripts/log-read-speed.sh [DATA_DIR]   (default ../shared/data; needs target/release/mmae)
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/venv.sh
use_venv rosbags pyulog
DATA=${1:-../shared/data}
MMAE=target/release/mmae
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
best() { # best of 3 wall times [s] of a command
    local b=1e9 t
    for _ in 1 2 3; do
        /usr/bin/time -f %e -o "$tmp/t" "$@" >/dev/null 2>&1
        t=$(tail -1 "$tmp/t")
        b=$(python3 -c "print(min($b, $t))")
    done
    echo "$b"
}
printf '%-34s %9s %12s %12s %10s\n' file messages "mmae [msg/s]" "peer [msg/s]" "peer"
for f in ros/adis16405_imu1_ros1.bag ros/adis16405_imu1_ros2_mcap ros/adis16405_imu1_ros2_sqlite3 px4/px4_sample_flight.ulg; do
    p="$DATA/$f"
    n=$($MMAE convert "$p" --out "$tmp/n.csv" --force --max-gap 100 >/dev/null && tail -n +2 "$tmp/n.csv" | wc -l)
    tm=$(best "$MMAE" convert "$p" --out "$tmp/x.csv" --force --max-gap 100)
    case "$f" in
        *.ulg) peer=pyulog; code="import pyulog,sys; u=pyulog.ULog(sys.argv[1], ['sensor_combined']); d=u.data_list[0].data; [ (int(a), float(x), float(y), float(z)) for a,x,y,z in zip(d['timestamp'], d['gyro_rad[0]'], d['gyro_rad[1]'], d['gyro_rad[2]']) ]" ;;
        *.bag) peer=rosbags; code="import sys; from rosbags.highlevel import AnyReader; from pathlib import Path
with AnyReader([Path(sys.argv[1])]) as r:
    out = [(m.header.stamp.sec, m.header.stamp.nanosec, m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z) for c, t, raw in r.messages() for m in [r.deserialize(raw, c.msgtype)]]" ;;
        *) peer=rosbags; code="import sys; from rosbags.highlevel import AnyReader; from pathlib import Path
with AnyReader([Path(sys.argv[1])]) as r:
    out = [(m.header.stamp.sec, m.header.stamp.nanosec, m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z) for c, t, raw in r.messages() for m in [r.deserialize(raw, c.msgtype)]]" ;;
    esac
    tp=$(best "$PY" -c "$code" "$p")
    python3 -c "print('%-34s %9d %12.3g %12.3g %10s' % ('$f', $n, $n / $tm, $n / $tp, '$peer'))"
done
