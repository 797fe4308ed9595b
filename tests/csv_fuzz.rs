//! The CSV reader never panics: random bytes and random mutations of a valid file give a record or an
//! error that names the file (proptest, 2 x 5000 cases); any order of the header reads the same, and a
//! column given twice or in two units is refused naming it (500 cases).
use mmae::io::csv_in::read_from;
use mmae::io::ReadOptions;
use proptest::prelude::*;

fn read(bytes: Vec<u8>) -> Result<usize, String> {
    let r = read_from(Box::new(std::io::Cursor::new(bytes)), "fuzz.csv", &ReadOptions::default());
    r.map(|rec| rec.len()).map_err(|e| e.to_string())
}

fn valid() -> Vec<u8> {
    let mut s = String::from("# comment\nt_s,gx_rad_s,gy_rad_s,gz_rad_s,qw,qx,qy,qz,truth_ok,moving\n");
    for k in 0..30 {
        s += &format!("{},{:e},{:e},{:e},1,0,0,0,{},{}\n", k as f64 * 0.01, 1e-3 * k as f64, -2e-3, 5e-4, k % 5 != 0, u8::from(k % 3 == 0));
    }
    s.replace("true", "1").replace("false", "0").into_bytes()
}

#[test]
fn the_valid_file_reads() {
    assert_eq!(read(valid()), Ok(30));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(5000))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        if let Err(e) = read(bytes) {
            prop_assert!(e.starts_with("fuzz.csv"), "{}", e);
        }
    }

    #[test]
    fn mutations_of_a_valid_file_never_panic(edits in proptest::collection::vec((any::<prop::sample::Index>(), 0u8..4, any::<u8>()), 1..8)) {
        let mut b = valid();
        for (at, op, byte) in edits {
            let n = b.len();
            let i = at.index(n.max(1));
            match op {
                0 if n > 0 => b[i.min(n - 1)] = byte,
                1 => b.insert(i.min(n), byte),
                2 if n > 0 => { b.remove(i.min(n - 1)); }
                _ => b.insert(i.min(n), [b',', b'"', b'#', b'\n', b';', b'e', b'-', b'.'][byte as usize % 8]),
            }
        }
        if let Err(e) = read(b) {
            prop_assert!(e.starts_with("fuzz.csv"), "{}", e);
        }
    }
}

/// Columns of a header and each row's value of them, for the permutation test.
fn column_value(name: &str, k: usize) -> String {
    match name {
        "t_s" => format!("{}", k as f64 * 0.01),
        "gx_rad_s" => format!("{:e}", 0.1 + 1e-3 * k as f64),
        "gy_rad_s" => "-0.2".into(),
        "gz_rad_s" => format!("{:e}", 0.3 + 1e-4 * k as f64),
        "gx_deg_s" => "5.7".into(),
        _ => "7".into(),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    /// Any order of the columns reads the same readings; a column given twice, or an axis given in two
    /// units, is refused naming the column, whatever the order.
    #[test]
    fn header_permutations_read_the_same_or_name_the_conflict(
        order in Just(vec!["t_s", "gx_rad_s", "gy_rad_s", "gz_rad_s", "extra", "temp"]).prop_shuffle(),
        twice in proptest::option::of(0usize..4),
        conflict in any::<bool>(),
        at in any::<prop::sample::Index>(),
    ) {
        let mut cols: Vec<&str> = order.clone();
        if let Some(i) = twice {
            let c = ["t_s", "gx_rad_s", "gy_rad_s", "gz_rad_s"][i];
            cols.insert(at.index(cols.len() + 1), c);
        }
        if conflict {
            cols.insert(at.index(cols.len() + 1), "gx_deg_s");
        }
        let mut s = cols.join(",") + "\n";
        for k in 0..20 {
            s += &(cols.iter().map(|c| column_value(c, k)).collect::<Vec<_>>().join(",") + "\n");
        }
        let r = read_from(Box::new(std::io::Cursor::new(s.into_bytes())), "perm.csv", &ReadOptions::default());
        match (twice, conflict) {
            (None, false) => {
                let rec = r.map_err(|e| TestCaseError::fail(e.to_string()))?;
                prop_assert_eq!(rec.len(), 20);
                for k in 0..20 {
                    prop_assert_eq!(rec.gyro[k], [0.1 + 1e-3 * k as f64, -0.2, 0.3 + 1e-4 * k as f64]);
                }
            }
            (Some(i), _) => {
                let e = r.err().map(|e| e.to_string()).unwrap_or_default();
                let c = ["t_s", "gx_rad_s", "gy_rad_s", "gz_rad_s"][i];
                prop_assert!(e.contains(c) && (e.contains("twice") || e.contains("keep one")), "{}", e);
            }
            (None, true) => {
                let e = r.err().map(|e| e.to_string()).unwrap_or_default();
                prop_assert!(e.contains("gx_deg_s") && e.contains("gx_rad_s"), "{}", e);
            }
        }
    }
}
