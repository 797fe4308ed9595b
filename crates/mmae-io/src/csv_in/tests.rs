//! The CSV reader's unit tests.
use super::*;

fn read(text: &str) -> Result<Recording, InputError> {
    read_from(Box::new(std::io::Cursor::new(text.to_string())), "x.csv", &ReadOptions::default())
}

/// A EuRoC MAV imu0/data.csv (its header a comment line; ns and rad/s), two rows as the dataset has them.
#[test]
#[allow(clippy::excessive_precision)] // the dataset's digits, as it writes them
fn reads_a_euroc_header() {
    let text = "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n\
        1403636579758555392,-0.099134701513277898,0.14032447186034408,0.029321531433504733,8.1476917083333333,-0.37592158333333331,-2.4026292499999999\n\
        1403636579763555584,-0.099134701513277898,0.13264502315566119,0.026527379443078447,8.033280791666666,-0.40861041666666664,-2.4026292499999999\n\
        1403636579768555520,-0.098436574439167391,0.12426711876335524,0.02513103599703326,7.8855751250000002,-0.42495483333333334,-2.2037040833333332\n";
    let r = read(text).unwrap();
    assert_eq!(r.gyro[1], [-0.099134701513277898, 0.13264502315566119, 0.026527379443078447]);
    // ns stamps near 1.4e18 are read as f64 (256 ns steps there): the interval to within 1 us
    assert!((r.t[1] - r.t[0] - 5.000192e-3).abs() < 1e-6, "{}", r.t[1] - r.t[0]);
    let bad = ReadOptions { time_unit: TimeUnit::Ms, ..Default::default() };
    let e = read_from(Box::new(std::io::Cursor::new(text.to_string())), "x.csv", &bad).unwrap_err();
    assert!(e.to_string().contains("EuRoC"), "{e}");
}

/// `--columns` names the time and gyro columns of another header, in --time-unit and --units.
#[test]
fn columns_name_an_unknown_header() {
    let text = "time,wx,wy,wz,temp\n0,1,2,3,25\n10,4,5,6,25\n20,7,8,9,25\n";
    let opt = ReadOptions {
        columns: Some((Some("time".into()), ["wx".into(), "wy".into(), "wz".into()])),
        time_unit: TimeUnit::Ms,
        units: RateUnits::DegPerS,
        ..Default::default()
    };
    let r = read_from(Box::new(std::io::Cursor::new(text.to_string())), "x.csv", &opt).unwrap();
    assert!((r.dt() - 0.01).abs() < 1e-15);
    assert!((r.gyro[2][2] - 9f64.to_radians()).abs() < 1e-15);
    let missing = ReadOptions { columns: Some((Some("time".into()), ["wx".into(), "wy".into(), "w_z".into()])), ..opt.clone() };
    let e = read_from(Box::new(std::io::Cursor::new(text.to_string())), "x.csv", &missing).unwrap_err();
    assert!(e.to_string().contains("'w_z'") && e.to_string().contains("header fields: time, wx"), "{e}");
    let no_time = ReadOptions { columns: Some((None, ["wx".into(), "wy".into(), "wz".into()])), dt: Some(0.005), ..opt.clone() };
    let r = read_from(Box::new(std::io::Cursor::new(text.to_string())), "x.csv", &no_time).unwrap();
    assert!((r.dt() - 0.005).abs() < 1e-15);
    // 1-based field numbers: 1,4,3,2 is time, then wz, wy, wx as x, y, z
    let numbered = ReadOptions { columns: Some((Some("1".into()), ["4".into(), "3".into(), "2".into()])), ..opt.clone() };
    let r = read_from(Box::new(std::io::Cursor::new(text.to_string())), "x.csv", &numbered).unwrap();
    assert!((r.gyro[1][0] - 6f64.to_radians()).abs() < 1e-15 && (r.gyro[1][2] - 4f64.to_radians()).abs() < 1e-15);
    let beyond = ReadOptions { columns: Some((Some("1".into()), ["4".into(), "3".into(), "9".into()])), ..opt };
    let e = read_from(Box::new(std::io::Cursor::new(text.to_string())), "x.csv", &beyond).unwrap_err();
    assert!(e.to_string().contains("'9'"), "{e}");
}

#[test]
fn reads_deg_and_rad() {
    let r = read("t_s,gx_deg_s,gy_deg_s,gz_deg_s\n0,180,0,0\n0.01,0,90,0\n").unwrap();
    assert!((r.gyro[0][0] - std::f64::consts::PI).abs() < 1e-15);
    assert!((r.dt() - 0.01).abs() < 1e-15);
}

#[test]
fn reads_measured_attitude_where_present() {
    let r = read("t_s,gx,gy,gz,mq_w,mq_x,mq_y,mq_z\n0,0,0,0,1,0,0,0\n0.01,0,0,0,NaN,NaN,NaN,NaN\n0.02,0,0,0,0,1,0,0\n").unwrap();
    let m = r.meas.unwrap();
    assert_eq!(m.iter().map(|s| (s.index, s.frac)).collect::<Vec<_>>(), vec![(0, 0.0), (2, 0.0)]);
    assert!((m[1].q.i - 1.0).abs() < 1e-15);
    let e = read("t_s,gx,gy,gz,mq_w,mq_x,mq_y,mq_z\n0,0,0,0,1,0,0,0\n0.01,0,0,0,0.5,0,0,0\n").unwrap_err();
    assert_eq!((e.line, e.field.as_deref()), (3, Some("mq_w,mq_x,mq_y,mq_z")));
}

/// A bag's attitude readings land at their stamps on the gyro's clock: on a sample, a quarter of the
/// way to the next, or outside the record (counted, left out); a norm off 1 or a stamp that repeats is
/// an error naming the message.
#[test]
fn attitude_readings_are_placed_at_their_stamps() {
    let t = [0.0, 0.01, 0.02, 0.03];
    let (t0, q) = (5_000_000_000i128, [1.0, 0.0, 0.0, 0.0]);
    let a = |ns: &[i128], q: [f64; 4]| crate::logs::AttitudeReadings {
        source: "x".into(),
        stamp: "header.stamp",
        readings: ns.iter().map(|&n| (t0 + n, q)).collect(),
    };
    let (m, outside) = place_attitude(&t, t0, &a(&[-1_000_000, 10_000_000, 22_500_000, 30_000_000, 31_000_000], q)).unwrap();
    assert_eq!(outside, 2);
    let got: Vec<(usize, f64)> = m.iter().map(|s| (s.index, s.frac)).collect();
    assert_eq!(got.len(), 3);
    assert_eq!((got[0], got[2]), ((1, 0.0), (3, 0.0)));
    assert_eq!(got[1].0, 2);
    assert!((got[1].1 - 0.25).abs() < 1e-9, "{got:?}");
    assert!((m[1].time(&t) - 0.0225).abs() < 1e-12);
    assert_eq!(place_attitude(&t, t0, &a(&[0, 10_000_000], [0.9, 0.0, 0.0, 0.0])).unwrap_err().0, 1);
    let e = place_attitude(&t, t0, &a(&[0, 10_000_000, 10_000_000], q)).unwrap_err();
    assert!(e.0 == 3 && e.1.contains("does not increase"), "{e:?}");
}

#[test]
fn offset_slerps_the_truth() {
    // truth rotating about z at 1 rad/s: shifting by 0.25 s gives angle t - 0.25
    let mut text = String::from("t_s,gx,gy,gz,qw,qx,qy,qz\n");
    for k in 0..5 {
        let a = k as f64 * 0.5;
        text += &format!("{},0,0,1,{},0,0,{}\n", k as f64, (a / 2.0).cos() * 0.0 + (k as f64 * 0.5).cos(), (k as f64 * 0.5).sin());
    }
    let mut r = read(&text).unwrap();
    r.shift_truth(0.25);
    let tq = r.truth_q.unwrap();
    assert!(tq[0].is_none());
    for k in 1..5 {
        let ang = 2.0 * tq[k].unwrap().k.atan2(tq[k].unwrap().w);
        assert!((ang - (k as f64 - 0.25)).abs() < 1e-12, "k {k}: {ang}");
    }
    assert_eq!(r.gyro[2], [0.0, 0.0, 1.0]);
}

/// Units per column: gx in rad/s, gy in rad/s, gz in deg/s reads each axis in its own unit.
#[test]
fn mixed_unit_columns_read_each_in_its_own_unit() {
    let r = read("t_s,gx_rad_s,gy_rad_s,gz_deg_s\n0,1,2,180\n0.01,1,2,90\n").unwrap();
    assert_eq!(r.gyro[0][0], 1.0);
    assert_eq!(r.gyro[0][1], 2.0);
    assert!((r.gyro[0][2] - std::f64::consts::PI).abs() < 1e-15 && (r.gyro[1][2] - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
}

/// A column given twice, or one gyro axis given by two columns, is refused naming both; so is every
/// ordering of those headers (a permutation of a duplicated and a conflicting set).
#[test]
fn ambiguous_headers_are_refused_naming_both() {
    let e = read("t_s,gx_rad_s,gy_rad_s,gz_rad_s,gx_rad_s\n0,1,2,3,4\n").unwrap_err().to_string();
    assert!(e.contains("'gx_rad_s' twice (fields 2 and 5)"), "{e}");
    let e = read("t_s,gx_rad_s,gy_rad_s,gz_rad_s,gx_deg_s\n0,1,2,3,4\n").unwrap_err().to_string();
    assert!(e.contains("'gx_rad_s' (field 2) and 'gx_deg_s' (field 5)"), "{e}");
    let e = read("t_s,t_s,gx,gy,gz\n0,0,1,2,3\n").unwrap_err().to_string();
    assert!(e.contains("'t_s' twice"), "{e}");
    // an unknown column may repeat (the reader ignores it)
    assert!(read("t_s,gx_rad_s,gy_rad_s,gz_rad_s,note,note\n0,1,2,3,a,b\n0.01,1,2,3,a,b\n").is_ok());
    let names = ["t_s", "gx_rad_s", "gy_rad_s", "gz_rad_s", "gy_deg_s"];
    for rot in 0..names.len() {
        let head: Vec<&str> = names.iter().cycle().skip(rot).take(names.len()).copied().collect();
        let text = format!("{}\n{}\n", head.join(","), vec!["1"; head.len()].join(","));
        let e = read(&text).unwrap_err().to_string();
        assert!(e.contains("gy_rad_s") && e.contains("gy_deg_s"), "{head:?}: {e}");
    }
}

/// CR-only line endings are named, and no message quotes more than 80 characters of a field.
#[test]
fn cr_only_files_and_long_fields_give_short_messages() {
    let mut text = String::from("t_s,gx_rad_s,gy_rad_s,gz_rad_s\r");
    for k in 0..20_000 {
        text += &format!("{},0.1,0.2,0.3\r", k as f64 * 0.01);
    }
    let e = read(&text).unwrap_err().to_string();
    assert!(e.contains("CR alone") && e.len() < 300, "{} characters: {}", e.len(), cap(&e, 300));
    let long = "x".repeat(5000);
    let e = read(&format!("t_s,gx_rad_s,gy_rad_s,gz_rad_s\n0,{long},0,0\n")).unwrap_err().to_string();
    assert!(e.contains("is not a number") && e.len() < 300, "{} characters", e.len());
    let e = read(&format!("{long},gx\n0,1\n")).unwrap_err().to_string();
    assert!(e.contains("missing time column") && e.len() < 600, "{} characters", e.len());
}

/// Binary data is named as such (not "a header separated by a tab").
#[test]
fn binary_files_are_not_called_csv() {
    let bytes: Vec<u8> = (0..400u32).map(|i| ((i * 37 + 11) % 256) as u8).collect();
    let text = String::from_utf8_lossy(&bytes).replace('\n', " ") + "\n1,2\n";
    let e = read(&text).unwrap_err().to_string();
    assert!(e.contains("not text"), "{}", cap(&e, 200));
    let utf16: String = "t_s,gx_rad_s,gy_rad_s,gz_rad_s".chars().flat_map(|c| [c, '\0']).collect();
    let e = read(&format!("{utf16}\n")).unwrap_err().to_string();
    assert!(e.contains("not text"), "{}", cap(&e, 200));
}
