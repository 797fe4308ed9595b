#!/usr/bin/env bash
# Read throughput of the bag and ULog readers against the Python readers a user would otherwise use
# (rosbags for the bags, pyulog for the ULog), on the same files: messages per second, best of 3 runs each.
# mmae's time is `mmae convert` from start to the written CSV (decoding, the CSV checks, writing); the
# peers' is reading every gyro message's stamp and rate into Python floats.
# usage: scripts/log-read-speed.sh [DATA_DIR]   (default ../shared/data; needs target/release/mmae)
#        scripts/log-read-speed.sh --large       a 2 h record at 400 Hz (2.88e6 messages, made once into
#        target/large-logs with mmae simulate and ../shared/tools/make_ros_bags.py): one read each, its
#        time and the largest resident memory of mmae convert, against the gyro readings' own size
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/venv.sh
use_venv rosbags pyulog numpy
MMAE=${MMAE:-target/release/mmae}
if [ "${1:-}" = --large ]; then
    L=target/large-logs
    mkdir -p "$L"
    if [ ! -d "$L/large_ros2_mcap" ]; then
        echo "making a 2 h record at 400 Hz and its bags in $L (a few minutes)" >&2
        "$MMAE" simulate --out "$L/large.csv" --duration 7200 --dt 0.0025 --profile static --gyro-only --force >/dev/null
        # make_ros_bags.py counts SECONDS in rows at 100 Hz: 28800 "seconds" are the 2,880,001 rows
        "$PY" ../shared/tools/make_ros_bags.py "$L/large.csv" "$L" 28800 large >&2
    fi
    printf '%-20s %9s %8s %12s %10s %12s %10s\n' file messages "mmae [s]" "mmae [msg/s]" "RSS [MB]" "B/reading" "rosbags [s]"
    for f in large_ros1.bag large_ros2_mcap large_ros2_sqlite3; do
        /usr/bin/time -f "%e %M" -o "$L/t" "$MMAE" convert "$L/$f" --out "$L/x.csv" --force >/dev/null 2>&1
        read -r tm kb < <(tail -1 "$L/t")
        n=$(($(wc -l < "$L/x.csv") - 1))
        /usr/bin/time -f "%e" -o "$L/tp" "$PY" -c "import sys; from rosbags.highlevel import AnyReader; from pathlib import Path
with AnyReader([Path(sys.argv[1])]) as r:
    n = sum(1 for c, t, raw in r.messages() for m in [r.deserialize(raw, c.msgtype)] if m.angular_velocity.x == m.angular_velocity.x)" "$L/$f"
        tp=$(tail -1 "$L/tp")
        python3 -c "print('%-20s %9d %8.1f %12.3g %10.0f %12.0f %10.1f' % ('$f', $n, $tm, $n / $tm, $kb / 1024, $kb * 1024 / $n, $tp))"
    done
    rm -f "$L/x.csv"
    exit 0
fi
DATA=${1:-../shared/data}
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
