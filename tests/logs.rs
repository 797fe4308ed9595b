//! Bags and flight logs against independent readings of the same data: the shared ROS bags (written by the
//! `rosbags` Python library from the first 120 s of the shared ADIS16405 CSV) give that CSV's readings
//! exactly, through `mmae convert` and through `identify` (the same printed numbers as on the CSV); the
//! shared PX4 ULog gives what its own reader, pyulog, reads (1e-6 rad/s, 1 us), checked where the peers'
//! venv can be made. Bad logs are refused with the message and what is wrong, exit 2.
mod support;
use std::path::Path;

/// (t_s, gx, gy, gz) rows of a CSV written by `mmae convert` (or the shared CSV).
fn rows(text: &str) -> Vec<[f64; 4]> {
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').take(4).map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2], v[3]]
        })
        .collect()
}

fn convert(input: &Path, out: &Path, extra: &[&str]) -> (i32, String) {
    let mut args = vec!["convert", input.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let (code, err, _) = support::mmae_env(&args, &[]);
    (code, err)
}

/// The peers' venv's Python (rosbags, pyulog, numpy), or `None` with `test`'s skip printed.
fn venv_python(test: &str) -> Option<std::path::PathBuf> {
    match support::peers_venv() {
        Ok(v) => Some(mmae::pipeline::bench::peers::venv_python(&v)),
        Err(e) => {
            support::skipped(test, &format!("no peers' venv: {e}"));
            None
        }
    }
}

/// `script` run by `py` with `args`: its stdout; a script that fails fails the test (`what` names it).
fn run_python(py: &Path, script: &str, args: &[&str], what: &str) -> String {
    let o = std::process::Command::new(py).arg("-c").arg(script).args(args).output().unwrap();
    assert!(o.status.success(), "{what}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The first 12,001 readings (120 s) of the shared ADIS16405 CSV, as the bags were made from them.
fn adis_head() -> Option<Vec<[f64; 4]>> {
    use std::io::Read;
    let f = support::shared_data("adis16405/adis16405_imu1_static_100Hz.csv.gz")?;
    let mut text = String::new();
    flate2::read::GzDecoder::new(std::fs::File::open(f).unwrap()).read_to_string(&mut text).unwrap();
    Some(rows(&text).into_iter().take(12_001).collect())
}

#[test]
fn each_shared_bag_gives_the_csv_readings_exactly() {
    let Some(want) = adis_head() else { return };
    let d = support::tmpdir("logs-bags");
    for bag in ["ros/adis16405_imu1_ros1.bag", "ros/adis16405_imu1_ros2_mcap", "ros/adis16405_imu1_ros2_sqlite3"] {
        let Some(p) = support::shared_data(bag) else { return };
        let out = d.join(format!("{}.csv", bag.replace('/', "_")));
        let (code, err) = convert(&p, &out, &[]);
        assert_eq!(code, 0, "{bag}: {err}");
        let got = rows(&std::fs::read_to_string(&out).unwrap());
        assert_eq!(got.len(), want.len(), "{bag}: readings");
        let mut dt_max = 0f64;
        for (k, (g, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(&g[1..], &w[1..], "{bag}: reading {k}");
            dt_max = dt_max.max((g[0] - (w[0] - want[0][0])).abs());
        }
        println!("{bag}: {} readings, rates identical, times within {dt_max:.1e} s", got.len());
        assert!(dt_max < 1e-9, "{bag}: times differ by {dt_max} s");
    }
    // a ROS 2 bag is also read from its storage file alone
    let Some(mcap) = support::shared_data("ros/adis16405_imu1_ros2_mcap/adis16405_imu1_ros2_mcap.mcap") else { return };
    let (code, err) = convert(&mcap, &d.join("direct.csv"), &[]);
    assert_eq!(code, 0, "{err}");
}

/// `identify` on a bag prints the numbers it prints on the same readings as CSV (the table but its file line).
#[test]
fn identify_on_a_bag_equals_identify_on_its_csv() {
    let Some(bag) = support::shared_data("ros/adis16405_imu1_ros1.bag") else { return };
    let d = support::tmpdir("logs-identify");
    let csv = d.join("bag.csv");
    assert_eq!(convert(&bag, &csv, &[]).0, 0);
    let table = |f: &Path| {
        let (code, err, out) = support::mmae_env(&["identify", f.to_str().unwrap(), "--backend", "cpu", "--quiet"], &[]);
        assert_eq!(code, 0, "{err}");
        // from the row after the file's name (which wraps for a bag's long source) on
        out.lines()
            .skip_while(|l| !l.starts_with("samples, w_ref"))
            .filter(|l| !l.contains(" time "))
            .map(str::to_string)
            .collect::<Vec<_>>()
    };
    let (a, b) = (table(&bag), table(&csv));
    assert!(a.len() > 20, "{a:?}");
    assert_eq!(a, b);
    // Kalibr's rostopic is the bag's topic (the CSV, which has none, gets the example name with a note)
    let kalibr = |f: &Path| {
        support::mmae_env(&["identify", f.to_str().unwrap(), "--backend", "cpu", "--quiet", "--pooled-only", "--export", "kalibr"], &[]).2
    };
    assert!(kalibr(&bag).contains("\nrostopic: /imu\n"), "{}", kalibr(&bag));
    assert!(kalibr(&csv).contains("\nrostopic: /imu0   # the input was no ROS bag"));
}

/// The shared PX4 flight log against pyulog (in the peers' venv; skipped with a reason where it cannot be made).
#[test]
fn the_shared_ulog_gives_what_pyulog_reads() {
    let Some(ulg) = support::shared_data("px4/px4_sample_flight.ulg") else { return };
    let d = support::tmpdir("logs-ulog");
    let out = d.join("ulog.csv");
    let (code, err) = convert(&ulg, &out, &["--max-gap", "100"]);
    assert_eq!(code, 0, "{err}");
    let got = rows(&std::fs::read_to_string(&out).unwrap());
    assert!(got.len() > 10_000, "{} readings", got.len());
    let Some(py) = venv_python("the_shared_ulog_gives_what_pyulog_reads") else { return };
    let script = "import sys, pyulog\nu = pyulog.ULog(sys.argv[1], ['sensor_combined'])\nd = [x for x in u.data_list if x.name == 'sensor_combined' and x.multi_id == 0][0].data\nt = d['timestamp']\nfor k in range(len(t)):\n    print(f\"{(int(t[k]) - int(t[0])) * 1e-6!r},{float(d['gyro_rad[0]'][k])!r},{float(d['gyro_rad[1]'][k])!r},{float(d['gyro_rad[2]'][k])!r}\")\n";
    let o = std::process::Command::new(&py).args(["-c", script, ulg.to_str().unwrap()]).output().unwrap();
    if !o.status.success() {
        return support::skipped(
            "the_shared_ulog_gives_what_pyulog_reads",
            &format!("pyulog failed: {}", String::from_utf8_lossy(&o.stderr)),
        );
    }
    let want = rows(&format!("h\n{}", String::from_utf8_lossy(&o.stdout)));
    assert_eq!(got.len(), want.len(), "readings");
    let (mut dt, mut dg) = (0f64, 0f64);
    for (g, w) in got.iter().zip(&want) {
        dt = dt.max((g[0] - w[0]).abs());
        for a in 1..4 {
            dg = dg.max((g[a] - w[a]).abs());
        }
    }
    println!("ULog: {} readings; against pyulog: times within {dt:.1e} s, rates within {dg:.1e} rad/s", got.len());
    assert!(dt < 1e-6 && dg < 1e-6, "times {dt}, rates {dg}");
}

/// Broken and wrong logs: a truncated bag, a topic that is not there or not a gyro, a ULog cut in its header.
#[test]
fn bad_logs_are_refused_naming_what_is_wrong() {
    let Some(bag) = support::shared_data("ros/adis16405_imu1_ros1.bag") else { return };
    let Some(ulg) = support::shared_data("px4/px4_sample_flight.ulg") else { return };
    let d = support::tmpdir("logs-bad");
    let bytes = std::fs::read(&bag).unwrap();
    let cut = d.join("cut.bag");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    // a chunk of an unknown compression (the shared bag's first "compression=none" made "compression=zzzz")
    let at = bytes.windows(16).position(|w| w == b"compression=none").expect("an uncompressed chunk");
    let mut odd = bytes.clone();
    odd[at + 12..at + 16].copy_from_slice(b"zzzz");
    let unknown = d.join("unknown.bag");
    std::fs::write(&unknown, &odd).unwrap();
    let u = std::fs::read(&ulg).unwrap();
    let ucut = d.join("cut.ulg");
    std::fs::write(&ucut, &u[..12]).unwrap();
    for (input, extra, needle) in [
        (cut.as_path(), vec![], "ROS 1 bag"),
        (unknown.as_path(), vec![], "chunk 1: compression 'zzzz' is not read"),
        (bag.as_path(), vec!["--topic", "/nothing"], "no such topic"),
        (ulg.as_path(), vec!["--topic", "vehicle_attitude"], "is not of type gyro"),
        (ucut.as_path(), vec![], "ULog"),
    ] {
        let out = d.join("never.csv");
        let (code, err) = convert(input, &out, &extra);
        assert_eq!(code, 2, "{input:?} {extra:?}: {err}");
        assert!(err.contains(needle), "{input:?} {extra:?}: {err}");
        assert!(!out.exists());
    }
    // --topic on a CSV is refused, not ignored
    let csv = d.join("g.csv");
    std::fs::write(&csv, "t_s,gx_rad_s,gy_rad_s,gz_rad_s\n0,0,0,0\n0.01,0,0,0\n0.02,0,0,0\n").unwrap();
    let (code, err) = convert(&csv, &d.join("o.csv"), &["--topic", "/imu"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--topic"), "{err}");
    // --format reads the input as the format named, whose reader says what does not fit
    for (input, format, needle) in [(&csv, "ros1", "ROS 1 bag"), (&bag, "csv", "not text"), (&bag, "ulog", "not a ULog")] {
        let (code, err) = convert(input, &d.join("o.csv"), &["--format", format]);
        assert_eq!(code, 2, "{format}: {err}");
        assert!(err.contains(needle), "{format}: {err}");
    }
    let (code, err) = convert(&bag, &d.join("as_ros1.csv"), &["--format", "ros1"]);
    assert_eq!(code, 0, "{err}");
    // so is --time-source receive, on a CSV and on a ULog (whose samples have one time)
    for input in [&csv, &ulg] {
        let (code, err) = convert(input, &d.join("o.csv"), &["--time-source", "receive"]);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("--time-source receive applies to bags") || err.contains("applies to bags"), "{err}");
    }
}

/// Python that writes test bags with the rosbags library: ROS 1 with bz2 and with lz4 chunks, and a ROS 2
/// MCAP bag, each with two Imu topics of different readings and a topic of another type; it prints each
/// topic's readings as `topic,t_ns,x,y,z` lines.
const MAKE_BAGS: &str = r#"
import sys, pathlib, numpy as np
from rosbags.rosbag1 import Writer as W1
from rosbags.rosbag2 import Writer as W2, StoragePlugin
from rosbags.typesys import Stores, get_typestore
out = pathlib.Path(sys.argv[1])
rng = np.random.default_rng(5)
def imu(ts, i, ns, w, ros1):
    T = ts.types
    h = T["std_msgs/msg/Header"](**({"seq": i} if ros1 else {}), stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), frame_id="imu_%d" % i)
    V, Q, z = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"], np.zeros(9)
    return T["sensor_msgs/msg/Imu"](header=h, orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=z,
        angular_velocity=V(x=w[0], y=w[1], z=w[2]), angular_velocity_covariance=z, linear_acceleration=V(x=0.0, y=0.0, z=9.81), linear_acceleration_covariance=z)
readings = {t: [(1_700_000_000_000_000_000 + k * 5_000_000 + j, rng.normal(0, 0.01, 3)) for k in range(400)] for j, t in enumerate(["/imu0", "/imu1"])}
def fill(w, ts, ros1, ser):
    cs = {t: w.add_connection(t, "sensor_msgs/msg/Imu", typestore=ts) for t in readings}
    st = w.add_connection("/status", "std_msgs/msg/String", typestore=ts)
    for k in range(400):
        for t, c in cs.items():
            ns, g = readings[t][k]
            # received 0, 1 or 2 ms after the stamp: the record time is not the header stamp
            w.write(c, ns + (k % 3) * 1_000_000, ser(imu(ts, k, ns, g, ros1), "sensor_msgs/msg/Imu"))
        w.write(st, readings["/imu0"][k][0], ser(ts.types["std_msgs/msg/String"](data="ok"), "std_msgs/msg/String"))
ts1 = get_typestore(Stores.ROS1_NOETIC)
for name, fmt in (("bz2", W1.CompressionFormat.BZ2), ("lz4", W1.CompressionFormat.LZ4)):
    w = W1(out / ("two_%s.bag" % name))
    w.set_compression(fmt)
    with w:
        fill(w, ts1, True, ts1.serialize_ros1)
ts2 = get_typestore(Stores.ROS2_HUMBLE)
with W2(out / "two_mcap", version=8, storage_plugin=StoragePlugin.MCAP) as w:
    fill(w, ts2, False, ts2.serialize_cdr)
for t, rs in readings.items():
    for ns, g in rs:
        print("%s,%d,%r,%r,%r" % (t, ns, float(g[0]), float(g[1]), float(g[2])))
"#;

/// Bags made by rosbags with compressed chunks and several topics: without --topic the choice is refused
/// naming both Imu topics; with it each topic's readings come back exactly as written, at their header
/// stamps, or with `--time-source receive` at the record times (0-2 ms after the stamps).
#[test]
fn compressed_bags_with_several_topics() {
    let Some(py) = venv_python("compressed_bags_with_several_topics") else { return };
    let d = support::tmpdir("logs-made");
    let written = run_python(&py, MAKE_BAGS, &[d.to_str().unwrap()], "rosbags");
    for bag in ["two_bz2.bag", "two_lz4.bag", "two_mcap"] {
        let p = d.join(bag);
        let (code, err) = convert(&p, &d.join("x.csv"), &[]);
        assert_eq!(code, 2, "{bag}: {err}");
        assert!(err.contains("several topics") && err.contains("/imu0") && err.contains("/imu1"), "{bag}: {err}");
        for topic in ["/imu0", "/imu1"] {
            let out = d.join(format!("{}{}.csv", bag, topic.replace('/', "_")));
            let (code, err) = convert(&p, &out, &["--topic", topic]);
            assert_eq!(code, 0, "{bag} {topic}: {err}");
            let got = rows(&std::fs::read_to_string(&out).unwrap());
            let want: Vec<[f64; 4]> = written
                .lines()
                .filter(|l| l.starts_with(&format!("{topic},")))
                .map(|l| {
                    let v: Vec<&str> = l.split(',').collect();
                    [v[1].parse::<i128>().unwrap() as f64, v[2].parse().unwrap(), v[3].parse().unwrap(), v[4].parse().unwrap()]
                })
                .collect();
            assert_eq!(got.len(), want.len(), "{bag} {topic}");
            for (k, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(&g[1..], &w[1..], "{bag} {topic}: reading {k}");
                assert!((g[0] - k as f64 * 5e-3).abs() < 1e-12, "{bag} {topic}: time {k} {}", g[0]);
            }
            let out = d.join(format!("{}{}_received.csv", bag, topic.replace('/', "_")));
            let (code, err) = convert(&p, &out, &["--topic", topic, "--time-source", "receive"]);
            assert_eq!(code, 0, "{bag} {topic}: {err}");
            for (k, g) in rows(&std::fs::read_to_string(&out).unwrap()).iter().enumerate() {
                assert!((g[0] - (k as f64 * 5e-3 + (k % 3) as f64 * 1e-3)).abs() < 1e-12, "{bag} {topic}: received time {k} {}", g[0]);
            }
        }
    }
}

/// Python (rosbags) that writes a simulated record's gyro on /imu and 5 Hz noisy attitude readings of its
/// truth (1e-3 rad per axis, body frame) as each attitude type the tool reads, into a ROS 1 bag and ROS 2
/// bags in MCAP and sqlite3; and the same readings as the tool's CSV with `mq_*` columns (`mq.csv`).
/// Argument: the simulated CSV, the output folder.
const MAKE_ATTITUDE_BAGS: &str = r#"
import sys, pathlib, numpy as np
from rosbags.rosbag1 import Writer as W1
from rosbags.rosbag2 import Writer as W2, StoragePlugin
from rosbags.typesys import Stores, get_typestore
d = np.loadtxt(sys.argv[1], delimiter=",", skiprows=1)
out = pathlib.Path(sys.argv[2])
rng = np.random.default_rng(11)
def qmul(a, b):
    w1, x1, y1, z1 = a; w2, x2, y2, z2 = b
    return np.array([w1*w2 - x1*x2 - y1*y2 - z1*z2, w1*x2 + x1*w2 + y1*z2 - z1*y2, w1*y2 - x1*z2 + y1*w2 + z1*x2, w1*z2 + x1*y2 - y1*x2 + z1*w2])
def noisy(q):
    v = rng.normal(0, 1e-3, 3); a = np.linalg.norm(v)
    e = np.concatenate([[np.cos(a / 2)], np.sin(a / 2) * v / a])
    r = qmul(q, e)
    return r / np.linalg.norm(r)
t0 = 1_700_000_000_000_000_000
ns = [t0 + int(round(t * 1e9)) for t in d[:, 0]]
stars = {k: noisy(d[k, 4:8]) for k in range(0, len(d), 20)}
with open(out / "mq.csv", "w") as f:
    f.write("t_s,gx_rad_s,gy_rad_s,gz_rad_s,mq_w,mq_x,mq_y,mq_z\n")
    for k, r in enumerate(d):
        m = stars.get(k)
        f.write("%r,%r,%r,%r,%s\n" % (float(r[0]), float(r[1]), float(r[2]), float(r[3]), ",".join(repr(float(x)) for x in m) if m is not None else "NaN,NaN,NaN,NaN"))
TYPES = {"/pose": "geometry_msgs/msg/PoseStamped", "/pose_cov": "geometry_msgs/msg/PoseWithCovarianceStamped",
         "/orientation": "geometry_msgs/msg/QuaternionStamped", "/tf_body": "geometry_msgs/msg/TransformStamped", "/odom": "nav_msgs/msg/Odometry"}
def header(T, k, n, ros1, frame):
    return T["std_msgs/msg/Header"](**({"seq": k} if ros1 else {}), stamp=T["builtin_interfaces/msg/Time"](sec=n // 10**9, nanosec=n % 10**9), frame_id=frame)
def attitude(T, ty, k, n, q, ros1):
    Q = T["geometry_msgs/msg/Quaternion"](x=q[1], y=q[2], z=q[3], w=q[0])
    P = T["geometry_msgs/msg/Point"](x=1.5, y=-2.0, z=0.25)
    V = T["geometry_msgs/msg/Vector3"]
    h = header(T, k, n, ros1, "world")
    pose = T["geometry_msgs/msg/Pose"](position=P, orientation=Q)
    pwc = T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.full(36, 0.5))
    if ty.endswith("/PoseStamped"): return T[ty](header=h, pose=pose)
    if ty.endswith("/PoseWithCovarianceStamped"): return T[ty](header=h, pose=pwc)
    if ty.endswith("/QuaternionStamped"): return T[ty](header=h, quaternion=Q)
    if ty.endswith("/TransformStamped"):
        return T[ty](header=h, child_frame_id="body_x", transform=T["geometry_msgs/msg/Transform"](translation=V(x=1.0, y=2.0, z=3.0), rotation=Q))
    tw = T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](linear=V(x=0.0, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.0)), covariance=np.zeros(36))
    return T[ty](header=h, child_frame_id="base_link_1", pose=pwc, twist=tw)
def imu(T, k, n, w, ros1):
    V, Q, z = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"], np.zeros(9)
    return T["sensor_msgs/msg/Imu"](header=header(T, k, n, ros1, "imu"), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=z,
        angular_velocity=V(x=w[0], y=w[1], z=w[2]), angular_velocity_covariance=z, linear_acceleration=V(x=0.0, y=0.0, z=9.81), linear_acceleration_covariance=z)
def fill(w, ts, ros1, ser):
    ci = w.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=ts)
    ca = {t: w.add_connection(t, ty, typestore=ts) for t, ty in TYPES.items()}
    for k, r in enumerate(d):
        w.write(ci, ns[k], ser(imu(ts.types, k, ns[k], r[1:4], ros1), "sensor_msgs/msg/Imu"))
        if k in stars:
            for t, ty in TYPES.items():
                w.write(ca[t], ns[k], ser(attitude(ts.types, ty, k, ns[k], stars[k], ros1), ty))
ts1 = get_typestore(Stores.ROS1_NOETIC)
with W1(out / "att.bag") as w:
    fill(w, ts1, True, ts1.serialize_ros1)
ts2 = get_typestore(Stores.ROS2_HUMBLE)
for name, plug in (("att_mcap", StoragePlugin.MCAP), ("att_sqlite3", StoragePlugin.SQLITE3)):
    with W2(out / name, version=8, storage_plugin=plug) as w:
        fill(w, ts2, False, ts2.serialize_cdr)
"#;

/// `attitude BAG --attitude-topic T`: every attitude type, in each bag storage, gives the measured attitude
/// the same CSV's `mq_*` columns give (bags and CSV made by rosbags and numpy from one simulated record):
/// the same printed table, digit for digit. A gyro topic, a CSV, or a ULog named there is refused.
#[test]
fn attitude_topics_are_the_measured_attitude() {
    let Some(py) = venv_python("attitude_topics_are_the_measured_attitude") else { return };
    let d = support::tmpdir("logs-attitude");
    let sim = d.join("sim.csv");
    let (code, err, _) = support::mmae_env(&["simulate", "--out", sim.to_str().unwrap(), "--duration", "60", "--seed", "4"], &[]);
    assert_eq!(code, 0, "{err}");
    run_python(&py, MAKE_ATTITUDE_BAGS, &[sim.to_str().unwrap(), d.to_str().unwrap()], "rosbags");
    let table = |f: &Path, extra: &[&str]| {
        let mut args = vec!["attitude", f.to_str().unwrap(), "--backend", "cpu", "--quiet"];
        args.extend_from_slice(extra);
        let (code, err, out) = support::mmae_env(&args, &[]);
        assert_eq!(code, 0, "{f:?} {extra:?}: {err}");
        // from the first row after the source (which names the file) on, without timings
        out.lines()
            .skip_while(|l| !l.starts_with("samples"))
            .filter(|l| !l.contains(" time "))
            .map(|l| if l.starts_with("attitude bank") { l.split(" s; ").nth(1).unwrap_or(l) } else { l }.to_string())
            .collect::<Vec<_>>()
    };
    let want = table(&d.join("mq.csv"), &[]);
    assert!(want.len() >= 8 && want.iter().any(|l| l.contains("NIS")), "{want:?}");
    for bag in ["att.bag", "att_mcap", "att_sqlite3"] {
        for topic in ["/pose", "/pose_cov", "/orientation", "/tf_body", "/odom"] {
            assert_eq!(table(&d.join(bag), &["--attitude-topic", topic]), want, "{bag} {topic}");
        }
    }
    for (input, topic, needle) in [
        (d.join("att_mcap"), "/imu", "is not of type pose or orientation"),
        (d.join("att.bag"), "/nothing", "no such topic"),
        (d.join("mq.csv"), "/pose", "applies to bags"),
    ] {
        let (code, err, _) = support::mmae_env(&["attitude", input.to_str().unwrap(), "--attitude-topic", topic, "--quiet"], &[]);
        assert_eq!(code, 2, "{input:?} {topic}: {err}");
        assert!(err.contains(needle), "{input:?} {topic}: {err}");
    }
    if let Some(ulg) = support::shared_data("px4/px4_sample_flight.ulg") {
        let (code, err, _) = support::mmae_env(&["attitude", ulg.to_str().unwrap(), "--attitude-topic", "vehicle_attitude"], &[]);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("autopilot's own estimate"), "{err}");
    }
}

/// Python that writes a ULog by the format's specification (docs.px4.io, "ULog File Format": the 16-byte
/// header, 'F' formats, 'A' subscriptions, 'D' data) with `sensor_combined` at 250 Hz and three
/// `sensor_gyro` instances (multi_id 0, 1, 2) at 400 Hz, each of different readings, and then prints what
/// pyulog (the reference reader) reads of each: `name.multi_id,t_us,x,y,z` lines. Argument: the file.
const MAKE_ULOG: &str = r#"
import struct, sys, numpy as np, pyulog
path = sys.argv[1]
rng = np.random.default_rng(3)
out = bytearray(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", 0))
def msg(ty, body):
    out.extend(struct.pack("<HB", len(body), ord(ty)) + body)
msg("B", bytes(40))
msg("F", b"sensor_combined:uint64_t timestamp;float[3] gyro_rad;uint32_t gyro_integral_dt;int32_t accelerometer_timestamp_relative;float[3] accelerometer_m_s2;")
msg("F", b"sensor_gyro:uint64_t timestamp;uint64_t timestamp_sample;uint32_t device_id;float x;float y;float z;float temperature;uint32_t error_count;uint8_t[4] _padding0;")
msg("F", b"vehicle_local_position:uint64_t timestamp;float x;float y;float z;")
msg("A", struct.pack("<BH", 0, 0) + b"sensor_combined")
for i in range(3):
    msg("A", struct.pack("<BH", i, i + 1) + b"sensor_gyro")
msg("A", struct.pack("<BH", 0, 9) + b"vehicle_local_position")
t0 = 1_000_000
items = []
for k in range(1000):
    t = t0 + k * 4000
    g = rng.normal(0, 0.01, 3).astype(np.float32)
    items.append((t, struct.pack("<H", 0) + struct.pack("<Q3fIi3f", t, *g, 4000, 0, 0.0, 0.0, -9.81)))
for i in range(3):
    for k in range(1600):
        t = t0 + k * 2500 + 7 * i
        g = (rng.normal(0, 0.01, 3) + i).astype(np.float32)
        items.append((t, struct.pack("<H", i + 1) + struct.pack("<QQI3ffI", t, t - 100, 1000 + i, *g, 35.0, 0)))  # trailing padding not logged
for k in range(100):
    items.append((t0 + k * 40000, struct.pack("<H", 9) + struct.pack("<Q3f", t0 + k * 40000, 1.0 * k, 2.0, -3.0)))  # a position, no rate
items.sort(key=lambda x: x[0])
for _, body in items:
    msg("D", body)
open(path, "wb").write(bytes(out))
u = pyulog.ULog(path)
for d in u.data_list:
    names = ("gyro_rad[0]", "gyro_rad[1]", "gyro_rad[2]") if d.name == "sensor_combined" else ("x", "y", "z")
    for k in range(len(d.data["timestamp"])):
        print("%s.%d,%d,%r,%r,%r" % (d.name, d.multi_id, int(d.data["timestamp"][k]), *(float(d.data[n][k]) for n in names)))
"#;

/// A ULog with several gyro instances (written by the specification, read back by pyulog): without a topic
/// the tool takes sensor_combined; `--topic sensor_gyro.N` and `--instance N` give instance N's readings as
/// pyulog reads them, exactly; an instance that is not there is refused naming the ones that are, and
/// `--instance` on a bag is refused.
#[test]
fn a_ulog_with_several_gyro_instances() {
    let Some(py) = venv_python("a_ulog_with_several_gyro_instances") else { return };
    let d = support::tmpdir("logs-instances");
    let ulg = d.join("multi.ulg");
    let pyulog = run_python(&py, MAKE_ULOG, &[ulg.to_str().unwrap()], "ULog writer / pyulog");
    let want = |name: &str| -> Vec<[f64; 4]> {
        let v: Vec<Vec<f64>> = pyulog
            .lines()
            .filter(|l| l.starts_with(&format!("{name},")))
            .map(|l| l.split(',').skip(1).map(|x| x.parse().unwrap()).collect())
            .collect();
        v.iter().map(|r| [(r[0] - v[0][0]) * 1e-6, r[1], r[2], r[3]]).collect()
    };
    let cases: [(&[&str], &str); 5] = [
        (&[], "sensor_combined.0"),
        (&["--topic", "sensor_gyro"], "sensor_gyro.0"),
        (&["--topic", "sensor_gyro.1"], "sensor_gyro.1"),
        (&["--instance", "2"], "sensor_gyro.2"),
        (&["--topic", "sensor_gyro", "--instance", "1"], "sensor_gyro.1"),
    ];
    for (i, (extra, name)) in cases.into_iter().enumerate() {
        let out = d.join(format!("case{i}.csv"));
        let (code, err) = convert(&ulg, &out, extra);
        assert_eq!(code, 0, "{extra:?}: {err}");
        let (got, want) = (rows(&std::fs::read_to_string(&out).unwrap()), want(name));
        assert!(want.len() >= 1000, "{name}: pyulog read {}", want.len());
        assert_eq!(got.len(), want.len(), "{extra:?}");
        for (k, (g, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(&g[1..], &w[1..], "{extra:?}: reading {k}");
            assert!((g[0] - w[0]).abs() < 1e-9, "{extra:?}: time {k}: {} against {}", g[0], w[0]);
        }
    }
    let (code, err) = convert(&ulg, &d.join("no.csv"), &["--instance", "5"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("sensor_gyro.5") && err.contains("sensor_gyro.2"), "{err}");
    // a topic of x, y, z floats that are no rates (a position) is no gyro topic
    let (code, err) = convert(&ulg, &d.join("no.csv"), &["--topic", "vehicle_local_position"]);
    assert_eq!(code, 2, "{err}");
    let gyro_list = err.split("vehicle_local_position").last().unwrap_or_default();
    assert!(err.contains("sensor_gyro.1") && !gyro_list.contains("vehicle_local_position"), "{err}");
    if let Some(bag) = support::shared_data("ros/adis16405_imu1_ros1.bag") {
        let (code, err) = convert(&bag, &d.join("no.csv"), &["--instance", "1"]);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("--instance") && err.contains("not a ULog"), "{err}");
    }
}

/// A ULog of `n` sensor_combined samples at 250 Hz (the layout of the shared PX4 log's topic; 45 bytes a
/// message), its rates from a fixed-seed generator, written by the specification (docs.px4.io, "ULog File
/// Format"): the header, a format definition, a subscription, then the data messages.
fn write_ulog(path: &Path, n: usize) {
    let mut out = b"ULog\x01\x12\x35\x01".to_vec();
    out.extend(0u64.to_le_bytes());
    let mut msg = |ty: u8, body: &[u8]| {
        out.extend((body.len() as u16).to_le_bytes());
        out.push(ty);
        out.extend(body);
    };
    msg(b'F', b"sensor_combined:uint64_t timestamp;float[3] gyro_rad;uint32_t gyro_integral_dt;int32_t accelerometer_timestamp_relative;float[3] accelerometer_m_s2;");
    msg(b'A', b"\x00\x00\x00sensor_combined");
    let mut state = 0x2545_f491_4f6c_dd1du64;
    for k in 0..n {
        let mut body = vec![0u8, 0];
        body.extend((1_000_000 + 4000 * k as u64).to_le_bytes());
        for _ in 0..3 {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            body.extend((((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.02).to_le_bytes());
        }
        body.extend(4000u32.to_le_bytes());
        body.extend([0u8; 16]);
        msg(b'D', &body);
    }
    std::fs::write(path, out).unwrap();
}

/// A long read shows where it is: a 47 MB ULog of 1.05e6 readings (above the progress thresholds) prints
/// the read, the checks and the write as plain lines (stderr is not a terminal here), each ending at its
/// whole; `--quiet` prints none of them, and a small file none either.
#[test]
fn long_reads_show_progress() {
    let d = support::tmpdir("logs-progress");
    let (ulg, n) = (d.join("long.ulg"), 1_050_000);
    write_ulog(&ulg, n);
    let mb = std::fs::metadata(&ulg).unwrap().len() / 1_000_000;
    assert!(mb as u128 * 1_000_000 >= mmae::progress::READ_PROGRESS_MIN_BYTES as u128, "{mb} MB");
    let (code, err) = convert(&ulg, &d.join("long.csv"), &[]);
    assert_eq!(code, 0, "{err}");
    for line in [
        format!("reading long.ulg: done, {mb} / {mb} MB (100 %) after "),
        format!("checking {n} readings: done, {n} / {n} (100 %) after "),
        format!("writing long.csv: done, {n} / {n} (100 %) after "),
    ] {
        assert!(err.lines().any(|l| l.starts_with(&line)), "no line '{line}...' in:\n{err}");
    }
    let (code, err) = convert(&ulg, &d.join("quiet.csv"), &["--quiet"]);
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("reading long.ulg") && !err.contains("checking") && !err.contains("writing"), "--quiet printed progress:\n{err}");
    let small = d.join("small.ulg");
    write_ulog(&small, 2000);
    let (code, err) = convert(&small, &d.join("small.csv"), &[]);
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("reading small.ulg") && !err.contains("checking"), "a small file printed progress:\n{err}");
}

/// A ROS 2 bag folder is read as its metadata.yaml says: the file it names (not the first by name), and
/// refused with the remedy where it names several (a split bag), names a file that is not there, or where
/// the folder holds no bag, or two and no metadata to choose.
#[test]
fn ros2_bag_folders_are_read_by_their_metadata() {
    let Some(src) = support::shared_data("ros/adis16405_imu1_ros2_mcap") else { return };
    let file = src.join("adis16405_imu1_ros2_mcap.mcap");
    let meta = std::fs::read_to_string(src.join("metadata.yaml")).unwrap();
    let d = support::tmpdir("logs-ros2-folders");
    let folder = |name: &str, files: &[&str], names: Option<&[&str]>| {
        let f = d.join(name);
        std::fs::create_dir_all(&f).unwrap();
        for x in files {
            std::fs::copy(&file, f.join(x)).unwrap();
        }
        if let Some(names) = names {
            let list: String = names.iter().map(|n| format!("  - {n}\n")).collect();
            let m = meta.replace("  - adis16405_imu1_ros2_mcap.mcap\n", &list);
            std::fs::write(f.join("metadata.yaml"), m).unwrap();
        }
        f
    };
    let identify =
        |f: &Path| support::mmae_env(&["identify", f.to_str().unwrap(), "--backend", "cpu", "--quiet", "--pooled-only", "--json"], &[]);
    // the file the metadata names, though another sorts first
    let (code, err, out) = identify(&folder("named", &["a.mcap", "b.mcap"], Some(&["b.mcap"])));
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["source"].as_str().unwrap().contains("b.mcap"), "{}", v["source"]);
    for (name, files, names, says) in [
        ("split", &["a_0.mcap", "a_1.mcap"][..], Some(&["a_0.mcap", "a_1.mcap"][..]), "a split bag"),
        ("missing", &["a.mcap"][..], Some(&["gone.mcap"][..]), "names gone.mcap, which is not in the folder"),
        ("two", &["a.mcap", "b.mcap"][..], None, "a folder of 2 bag files"),
        ("empty", &[][..], None, "a folder with no ROS 2 bag file"),
    ] {
        let (code, err, _) = identify(&folder(name, files, names));
        assert_eq!(code, 2, "{name}: {err}");
        assert!(err.contains(says), "{name}: {err}");
    }
    // a file named as a bag that is none
    let fake = d.join("fake.mcap");
    std::fs::write(&fake, "t_s,gx_rad_s,gy_rad_s,gz_rad_s\n").unwrap();
    let (code, err, _) = identify(&fake);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("named .mcap, a ROS 2 bag (MCAP), but its first bytes are not"), "{err}");
}
