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
    let venv = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/peers-venv");
    if let Err(e) = mmae::pipeline::peers::ensure_venv(&venv) {
        return support::skipped("the_shared_ulog_gives_what_pyulog_reads", &format!("no peers' venv: {e}"));
    }
    let py = mmae::pipeline::peers::venv_python(&venv);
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
    let u = std::fs::read(&ulg).unwrap();
    let ucut = d.join("cut.ulg");
    std::fs::write(&ucut, &u[..12]).unwrap();
    for (input, extra, needle) in [
        (cut.as_path(), vec![], "ROS 1 bag"),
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
}
