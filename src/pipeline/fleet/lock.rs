//! One fleet run at a time in a folder: `OUT/fleet.lock`, held with the operating system's advisory
//! lock ([`std::fs::File::try_lock`]: `flock` on Linux and macOS, `LockFileEx` on Windows) from the plan
//! to the folder's assembly.
//!
//! Why a lock and not a marker file: the system releases it when the process ends however it ends
//! (Ctrl-C, a crash, SIGKILL), so a killed run never leaves a folder that refuses its resume, and no
//! process ids are guessed at. Why it matters: a run clears the temporary files a killed one left, and
//! both would rewrite fleet.csv; a second run in the same folder could delete the first one's file
//! mid-write. The file stays after the run (removing it would let a third run lock a new file while a
//! second still holds the old one); it holds the last holder's process id, host and start time, for
//! the message a refused run prints. A folder on a network file system the system cannot lock is
//! refused with that reason, not run unlocked.
use crate::pipeline::error::usage;
use crate::Result;
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::Path;

/// The lock's file in a fleet's folder.
pub const FLEET_LOCK: &str = "fleet.lock";

/// A held fleet lock: released when dropped (or when the process ends).
#[derive(Debug)]
pub struct FleetLock {
    _file: File,
}

/// Takes `out`'s lock (creating the folder and the file where needed), or refuses: another run holds it.
pub fn take(out: &Path) -> Result<FleetLock> {
    std::fs::create_dir_all(out).map_err(|source| crate::io::out::OutputError::Create { path: out.to_path_buf(), source })?;
    let path = out.join(FLEET_LOCK);
    let cannot = |e: std::io::Error| usage("--out", format!("{}: cannot lock: {e}", path.display()));
    let mut file = OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&path).map_err(cannot)?;
    match file.try_lock() {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => {
            let mut holder = String::new();
            let _ = file.read_to_string(&mut holder);
            let holder = holder.trim();
            let who = if holder.is_empty() { String::new() } else { format!(" ({holder})") };
            return Err(usage(
                "--out",
                format!(
                    "{} is in use by another fleet run{who}: wait for it to end (a resumed run then skips what it did), or choose another folder",
                    out.display()
                ),
            )
            .into());
        }
        Err(TryLockError::Error(e)) => return Err(cannot(e).into()),
    }
    // who holds it, for a refused run's message (the lock is what counts, not these words)
    let host = std::fs::read_to_string("/etc/hostname").map(|h| h.trim().to_string()).unwrap_or_default();
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let host = if host.is_empty() { "this host" } else { &host };
    let words = format!("process {} on {host}, started {}\n", std::process::id(), utc_text(now));
    file.set_len(0).and_then(|_| file.rewind()).and_then(|_| file.write_all(words.as_bytes())).map_err(cannot)?;
    Ok(FleetLock { _file: file })
}

/// `secs` after the Unix epoch as `YYYY-MM-DD hh:mm:ss UTC` (the proleptic Gregorian calendar; days to
/// a civil date by H. Hinnant's `civil_from_days`, "chrono-Compatible Low-Level Date Algorithms").
fn utc_text(secs: u64) -> String {
    let (days, s) = ((secs / 86_400) as i64, secs % 86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097; // [0, 146096]
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365; // [0, 399]
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100); // [0, 365], from March 1st
    let mp = (5 * doy + 2) / 153; // [0, 11], March first
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02} UTC", s / 3_600, s / 60 % 60, s % 60)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against Python's `datetime.fromtimestamp(s, UTC)`: the epoch, a leap day of a year divisible by
    /// 400, a date of this century, the day before a year 2100's non-leap February ends.
    #[test]
    fn utc_text_is_the_civil_date() {
        assert_eq!(utc_text(0), "1970-01-01 00:00:00 UTC");
        assert_eq!(utc_text(951_782_400), "2000-02-29 00:00:00 UTC");
        assert_eq!(utc_text(1_798_133_261), "2026-12-24 17:27:41 UTC");
        assert_eq!(utc_text(4_107_542_399), "2100-02-28 23:59:59 UTC");
    }

    /// A second take of a held lock is refused, naming the folder and the holder's process; after the
    /// first is dropped it is taken again (what a process's end does, however it ends).
    #[test]
    fn a_held_lock_refuses_a_second_run_until_released() {
        let dir = std::env::temp_dir().join(format!("mmae_fleet_lock_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let first = take(&dir).expect("a free folder is locked");
        let e = take(&dir).expect_err("a held lock refuses").to_string();
        assert!(e.contains("in use by another fleet run") && e.contains(&dir.display().to_string()), "{e}");
        assert!(e.contains(&format!("process {}", std::process::id())), "{e}");
        drop(first);
        let again = take(&dir).expect("a released lock is taken again");
        assert!(dir.join(FLEET_LOCK).is_file());
        drop(again);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
