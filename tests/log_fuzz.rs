//! The log readers never panic, abort or run away on a damaged file: every mutation of a small valid seed
//! (tests/corpus/, made by scripts/make-log-corpus.py: a ROS 1 bag uncompressed and with bz2 chunks, a ROS 2
//! bag's MCAP and sqlite3 files, a PX4 ULog) gives a record or an error naming the file. Mutations, seeded:
//! flipped bytes, truncations, huge length fields (u32 and u64 values up to 2^64 - 1 written over the bytes
//! at a random place, where a record's length or a chunk's size may sit), copied and dropped slices. The
//! file's first 16 bytes (the magic) are kept in most cases, so the log reader, not the CSV one, meets
//! them. 10,000 cases per format here; `--ignored` runs 100,000 per format.
//!
//! A panic fails the case (it is caught and reported with the seed and case); an abort (an allocation
//! beyond memory) ends the test binary, which fails too.
mod support;
use mmae::io::{read_recording, ReadOptions};
use rand::Rng;
use std::path::{Path, PathBuf};

fn corpus(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus").join(name)
}

/// Lengths a reader might trust: the largest u32 and u64 values and values around them.
const HUGE: [u64; 8] = [u32::MAX as u64, 0x7FFF_FFFF, 0x8000_0000, 1 << 40, 1 << 60, u64::MAX, u64::MAX - 15, 65_535];

/// One mutation of `seed` drawn from `rng`.
fn mutate(seed: &[u8], rng: &mut impl Rng) -> Vec<u8> {
    let mut b = seed.to_vec();
    let keep = if rng.gen_bool(0.9) { 16.min(b.len()) } else { 0 };
    for _ in 0..rng.gen_range(1..4) {
        let n = b.len();
        if n <= keep {
            break;
        }
        let at = rng.gen_range(keep..n);
        match rng.gen_range(0..6) {
            0 => b[at] ^= 1 << rng.gen_range(0..8),
            1 => b[at] = rng.gen(),
            2 => b.truncate(at),
            3 => {
                let v = HUGE[rng.gen_range(0..HUGE.len())].to_le_bytes();
                let w = if rng.gen_bool(0.5) { 4 } else { 8 };
                for (j, x) in v[..w].iter().enumerate() {
                    if at + j < b.len() {
                        b[at + j] = *x;
                    }
                }
            }
            4 => {
                let end = (at + rng.gen_range(1..64)).min(n);
                let slice = b[at..end].to_vec();
                let to = rng.gen_range(keep..=b.len());
                b.splice(to..to, slice);
            }
            _ => {
                let end = (at + rng.gen_range(1..64)).min(n);
                b.drain(at..end);
            }
        }
    }
    b
}

/// `cases` mutations of each seed file read back; returns how many read as a record and how many failed with
/// an error (each error must name the file), panicking with the case that panicked.
fn fuzz(seeds: &[&str], ext: &str, cases: usize, stream: u64) -> (usize, usize) {
    let d = support::tmpdir(&format!("log-fuzz-{ext}"));
    let path = d.join(format!("case.{ext}"));
    let name = path.to_str().unwrap().to_string();
    let mut rng = mmae_core::model::simulate::rng(20_261_223, stream);
    let (mut ok, mut err) = (0, 0);
    let opt = ReadOptions { max_gap_factor: 1e9, ..ReadOptions::default() };
    for s in seeds {
        let seed = std::fs::read(corpus(s)).unwrap_or_else(|e| panic!("{s}: {e} (run scripts/make-log-corpus.py)"));
        assert!(read_recording(corpus(s).to_str().unwrap(), &opt).is_ok(), "the seed {s} reads");
        for case in 0..cases / seeds.len() {
            let bytes = mutate(&seed, &mut rng);
            std::fs::write(&path, &bytes).unwrap();
            let r = std::panic::catch_unwind(|| read_recording(&name, &opt).map(|r| r.len()).map_err(|e| e.to_string()));
            match r {
                Ok(Ok(_)) => ok += 1,
                Ok(Err(e)) => {
                    assert!(e.starts_with(&name), "{s} case {case}: the error does not name the file: {e}");
                    err += 1;
                }
                Err(_) => {
                    let keep = d.join(format!("panicked-{s}-{case}"));
                    std::fs::write(&keep, &bytes).unwrap();
                    panic!("{s} case {case}: the reader panicked (the file: {})", keep.display());
                }
            }
        }
    }
    println!("{ext}: {cases} mutations of {seeds:?}: {ok} read, {err} refused, none panicked");
    (ok, err)
}

fn each_format(cases: usize) {
    let runs: [(&[&str], &str); 4] =
        [(&["imu.bag", "imu_bz2.bag"], "bag"), (&["imu.mcap"], "mcap"), (&["imu.db3"], "db3"), (&["imu.ulg"], "ulg")];
    for (k, (seeds, ext)) in runs.iter().enumerate() {
        let (ok, err) = fuzz(seeds, ext, cases, k as u64);
        // the mutations reach the reader's checks: most are refused, and some (a flipped bit in a reading) still read
        assert!(err > cases / 10 && ok + err == cases / seeds.len() * seeds.len(), "{ext}: {ok} read, {err} refused");
    }
}

#[test]
fn mutated_logs_never_panic() {
    each_format(10_000);
}

#[test]
#[ignore = "100,000 mutations per format, a few minutes: cargo test --release --test log_fuzz -- --ignored"]
fn mutated_logs_never_panic_long() {
    each_format(100_000);
}
