//! Output files: nothing that exists is overwritten unless the caller passes `force` (`--force`), and a
//! file is either whole or not there.
//!
//! * **Checked before the work.** [`OutDir::plan`] is given every file name a command will write and
//!   refuses an existing one (without `force`) before anything is computed.
//! * **Created only when needed.** The folder is made when the first file is written, and removed again if
//!   it is still empty when the [`OutDir`] is dropped (a failed run leaves no empty folder behind).
//! * **Atomic.** Every file is written to a temporary file in the same folder (`.mmae-tmp-PID-NAME`, the
//!   extension kept last so encoders that go by it still work) and renamed into place only when complete.
//!   A write error removes the temporary file; so does Ctrl-C ([`install_interrupt_cleanup`]), which
//!   then exits with status 130.
use mmae_core::model::Recording;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Writing results failed, or would overwrite something.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A file the run would write exists (and no `--force`).
    #[error("{} exists; pass --force to overwrite it", .0.display())]
    Exists(PathBuf),
    /// The output folder holds another run's summary.json (and no `--force`).
    #[error("{} already holds a run (summary.json); pass --force to overwrite it, or choose another output folder", .0.display())]
    HoldsRun(PathBuf),
    /// The output folder's path is a file.
    #[error("{} exists and is not a folder", .0.display())]
    NotAFolder(PathBuf),
    /// A folder stands where the run writes a file.
    #[error("{} is a folder where the run writes a file; move it away (--force replaces files, never folders)", .0.display())]
    FolderInTheWay(PathBuf),
    /// Creating a file or folder failed.
    #[error("cannot create {}: {source}", path.display())]
    Create {
        /// What was being created.
        path: PathBuf,
        /// Why it failed.
        source: std::io::Error,
    },
    /// Writing a file failed (a full disk, permissions).
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// What was being written.
        path: PathBuf,
        /// Why it failed.
        source: std::io::Error,
    },
    /// The caller asked the work to stop ([`crate::run::Run::stop_token`]) before this file was written.
    #[error("stopped on request before writing {}", .0.display())]
    Stopped(PathBuf),
}

impl OutputError {
    /// An output that exists (or a folder that is a file) is the user's choice to fix: exit 2. A failed
    /// write (full disk, permissions) is not: exit 1.
    pub fn is_input(&self) -> bool {
        matches!(self, OutputError::Exists(_) | OutputError::HoldsRun(_) | OutputError::NotAFolder(_) | OutputError::FolderInTheWay(_))
    }
}

/// Temporary files being written, removed by the Ctrl-C handler.
static PENDING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn pending() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    PENDING.lock().unwrap_or_else(|p| p.into_inner())
}

/// Installs a Ctrl-C (SIGINT/SIGTERM) handler that removes every temporary output file being written and
/// exits with `status` (`crate::error::EXIT_INTERRUPTED`, 130). Call once, from `main`.
pub fn install_interrupt_cleanup(status: u8) {
    let _ = ctrlc::set_handler(move || {
        for p in pending().drain(..) {
            let _ = std::fs::remove_file(p);
        }
        eprintln!("interrupted: partial outputs removed");
        std::process::exit(i32::from(status));
    });
}

/// The name of every temporary file starts so.
pub const TMP_PREFIX: &str = ".mmae-tmp-";

/// The file a temporary output path will become (the path itself when it is not a temporary one), for
/// error messages that should name what the user asked for.
pub fn target_of(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    match name.strip_prefix(TMP_PREFIX).and_then(|r| r.split_once('-')) {
        Some((_pid, target)) => path.with_file_name(target),
        None => path.to_path_buf(),
    }
}

/// A temporary file beside `target`, renamed onto it by [`TempFile::commit`] and removed if dropped first.
struct TempFile {
    tmp: PathBuf,
    target: PathBuf,
    done: bool,
}

impl TempFile {
    fn new(target: &Path) -> TempFile {
        let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let tmp = target.with_file_name(format!("{TMP_PREFIX}{}-{name}", std::process::id()));
        pending().push(tmp.clone());
        TempFile { tmp, target: target.to_path_buf(), done: false }
    }
    fn commit(mut self) -> Result<(), OutputError> {
        std::fs::rename(&self.tmp, &self.target).map_err(|source| OutputError::Write { path: self.target.clone(), source })?;
        self.done = true;
        pending().retain(|p| p != &self.tmp);
        Ok(())
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_file(&self.tmp);
            pending().retain(|p| p != &self.tmp);
        }
    }
}

/// Writes `target` atomically: `f` writes the whole file at the temporary path it is given; only if it
/// succeeds is the file renamed onto `target`.
pub fn write_atomic<E: From<OutputError>>(target: &Path, f: impl FnOnce(&Path) -> Result<(), E>) -> Result<(), E> {
    let t = TempFile::new(target);
    f(&t.tmp)?;
    t.commit()?;
    Ok(())
}

/// Writes `target` atomically through a buffered writer.
pub fn write_stream(target: &Path, f: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<(), OutputError> {
    write_atomic(target, |tmp: &Path| {
        let file = std::fs::File::create(tmp).map_err(|source| OutputError::Create { path: target.to_path_buf(), source })?;
        let mut w = std::io::BufWriter::new(file);
        let werr = |source| OutputError::Write { path: target.to_path_buf(), source };
        f(&mut w).map_err(werr)?;
        let file = w.into_inner().map_err(|e| werr(e.into_error()))?;
        file.sync_all().map_err(werr)
    })
}

/// Refuses to replace an existing file unless `force`.
pub fn check_new_file(path: &Path, force: bool) -> Result<(), OutputError> {
    if path.exists() && (!force || path.is_dir()) {
        return Err(OutputError::Exists(path.to_path_buf()));
    }
    Ok(())
}

/// An output folder for one run's files (module docs).
pub struct OutDir {
    /// The folder.
    pub path: PathBuf,
    force: bool,
    created: std::cell::Cell<bool>,
    /// The run's stop token, taken when the folder is planned (the run's start).
    stop: mmae_core::Stop,
}

/// Checks, before any work, that `path` can be made and written: the nearest folder on it that exists
/// takes a probe file, created and removed at once (a path under a regular file, a read-only file system,
/// /proc fail here, not after the computation). The folder itself is still made only when a file is
/// written.
fn probe(path: &Path) -> Result<(), OutputError> {
    let mut at = path;
    while !at.exists() {
        at = match at.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
    }
    if !at.is_dir() {
        return Err(OutputError::NotAFolder(at.to_path_buf()));
    }
    let p = at.join(format!(".mmae-probe-{}", std::process::id()));
    std::fs::File::create(&p).map_err(|source| OutputError::Create { path: path.to_path_buf(), source })?;
    let _ = std::fs::remove_file(&p);
    Ok(())
}

impl OutDir {
    /// Checks that `path` can take the files named in `files` (module docs) without creating anything. A
    /// folder holding an earlier run (a `summary.json`) or any of `files` is refused unless `force`.
    pub fn plan(path: &Path, force: bool, files: &[&str]) -> Result<OutDir, OutputError> {
        if path.exists() && !path.is_dir() {
            return Err(OutputError::NotAFolder(path.to_path_buf()));
        }
        // a folder where a file goes: --force replaces files, never folders, so say so before the work
        if let Some(d) = std::iter::once("summary.json").chain(files.iter().copied()).map(|f| path.join(f)).find(|p| p.is_dir()) {
            return Err(OutputError::FolderInTheWay(d));
        }
        if !force {
            if path.join("summary.json").exists() {
                return Err(OutputError::HoldsRun(path.to_path_buf()));
            }
            if let Some(f) = files.iter().map(|f| path.join(f)).find(|p| p.exists()) {
                return Err(OutputError::Exists(f));
            }
        }
        probe(path)?;
        Ok(OutDir { path: path.to_path_buf(), force, created: std::cell::Cell::new(false), stop: crate::run::stop() })
    }

    fn ensure(&self) -> Result<(), OutputError> {
        if !self.path.is_dir() {
            std::fs::create_dir_all(&self.path).map_err(|source| OutputError::Create { path: self.path.clone(), source })?;
            self.created.set(true);
        }
        Ok(())
    }

    /// Path of a new file in the folder (checked against overwriting; the folder is created if needed).
    pub fn file(&self, name: &str) -> Result<PathBuf, OutputError> {
        if self.stop.is_requested() {
            return Err(OutputError::Stopped(self.path.join(name)));
        }
        self.ensure()?;
        let p = self.path.join(name);
        check_new_file(&p, self.force)?;
        Ok(p)
    }

    /// Writes file `name` atomically with `f` (given the temporary path); returns `name`.
    pub fn write<E: From<OutputError>>(&self, name: &str, f: impl FnOnce(&Path) -> Result<(), E>) -> Result<String, E> {
        let p = self.file(name)?;
        write_atomic(&p, f)?;
        Ok(name.to_string())
    }

    /// Writes a CSV of numbers (see [`write_csv`]); returns `name`.
    pub fn csv(&self, name: &str, header: &[&str], rows: impl Iterator<Item = Vec<f64>>) -> Result<String, OutputError> {
        let p = self.file(name)?;
        write_csv(&p, header, rows)?;
        Ok(name.to_string())
    }

    /// Writes a text file; returns `name`.
    pub fn text(&self, name: &str, text: &str) -> Result<String, OutputError> {
        let p = self.file(name)?;
        write_stream(&p, |w| w.write_all(text.as_bytes()))?;
        Ok(name.to_string())
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        if self.created.get() && std::fs::read_dir(&self.path).is_ok_and(|mut d| d.next().is_none()) {
            let _ = std::fs::remove_dir(&self.path);
        }
    }
}

/// One CSV field: a finite number in `{:.10e}`; a non-finite value (a sample where the quantity is
/// undefined, such as an attitude error before the first star reading) as an empty field, CSV's "missing".
fn field(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.10e}")
    } else {
        String::new()
    }
}

/// Writes a CSV with a header and rows of numbers, atomically.
pub fn write_csv(path: &Path, header: &[&str], rows: impl Iterator<Item = Vec<f64>>) -> Result<(), OutputError> {
    write_stream(path, |w| {
        writeln!(w, "{}", header.join(","))?;
        for row in rows {
            let f: Vec<String> = row.iter().map(|&v| field(v)).collect();
            writeln!(w, "{}", f.join(","))?;
        }
        Ok(())
    })
}

/// Writes a CSV with a header and rows of already formatted fields, atomically.
pub fn write_text_csv(path: &Path, header: &[&str], rows: impl IntoIterator<Item = Vec<String>>) -> Result<(), OutputError> {
    write_stream(path, |w| {
        writeln!(w, "{}", header.join(","))?;
        for row in rows {
            writeln!(w, "{}", row.join(","))?;
        }
        Ok(())
    })
}

/// Writes a record in the format [`crate::read_recording`] reads, with the simulator's truth columns
/// (`wx_rad_s..` true rate, `bx_rad_s..` true bias) where known, atomically; `progress`: a bar (or plain
/// lines) while a long record is written ([`crate::progress::ROWS_PROGRESS_MIN`]).
pub fn write_recording(path: &Path, rec: &Recording, progress: bool) -> Result<(), OutputError> {
    let bar = crate::progress::Progress::new(
        rec.len() as u64,
        &format!("writing {}", crate::progress::file_name(path)),
        progress && rec.len() >= crate::progress::ROWS_PROGRESS_MIN,
    );
    // every number in the shortest form that reads back to the same f64: the file is the record exactly
    write_stream(path, |w| {
        let mut header = vec!["t_s", "gx_rad_s", "gy_rad_s", "gz_rad_s"];
        if rec.truth_q.is_some() {
            header.extend(["qw", "qx", "qy", "qz", "truth_ok"]);
        }
        if rec.truth_rate.is_some() {
            header.extend(["wx_rad_s", "wy_rad_s", "wz_rad_s"]);
        }
        if rec.truth_bias.is_some() {
            header.extend(["bx_rad_s", "by_rad_s", "bz_rad_s"]);
        }
        if rec.moving.is_some() {
            header.push("moving");
        }
        // the measured attitude on its rows; a reading between two samples (a bag's attitude topic) has no
        // row of its own: a record with one is refused (the commands that write records never read one)
        let meas_rows: Option<Vec<Option<mmae_core::attitude::quat::Quat>>> = match &rec.meas {
            Some(m) if m.iter().any(|s| s.frac != 0.0) => {
                return Err(std::io::Error::other("measured attitude between the gyro's samples has no CSV row"));
            }
            Some(m) => {
                let mut rows = vec![None; rec.len()];
                m.iter().for_each(|s| rows[s.index] = Some(s.q));
                Some(rows)
            }
            None => None,
        };
        if meas_rows.is_some() {
            header.extend(["mq_w", "mq_x", "mq_y", "mq_z"]);
        }
        writeln!(w, "{}", header.join(","))?;
        for k in 0..rec.len() {
            bar.row(k);
            let g = rec.gyro[k];
            write!(w, "{:e},{:e},{:e},{:e}", rec.t[k], g[0], g[1], g[2])?;
            if let Some(tq) = &rec.truth_q {
                match tq[k] {
                    Some(q) => write!(w, ",{:e},{:e},{:e},{:e},1", q.w, q.i, q.j, q.k)?,
                    None => write!(w, ",NaN,NaN,NaN,NaN,0")?,
                }
            }
            for v in [&rec.truth_rate, &rec.truth_bias].into_iter().flatten() {
                write!(w, ",{:e},{:e},{:e}", v[k][0], v[k][1], v[k][2])?;
            }
            if let Some(m) = &rec.moving {
                write!(w, ",{}", u8::from(m[k]))?;
            }
            if let Some(mq) = &meas_rows {
                match mq[k] {
                    Some(q) => write!(w, ",{:e},{:e},{:e},{:e}", q.w, q.i, q.j, q.k)?,
                    None => write!(w, ",NaN,NaN,NaN,NaN")?,
                }
            }
            writeln!(w)?;
        }
        bar.finish_at(rec.len() as u64);
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("mmae-out-unit-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn plan_creates_nothing_and_refuses_existing_files_up_front() {
        let d = tmp("plan");
        {
            let o = OutDir::plan(&d, false, &["a.csv"]).unwrap();
            assert!(!d.exists(), "planning must not create the folder");
            drop(o);
        }
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("a.csv"), "mine").unwrap();
        assert!(matches!(OutDir::plan(&d, false, &["b.png", "a.csv"]), Err(OutputError::Exists(p)) if p.ends_with("a.csv")));
        assert!(OutDir::plan(&d, true, &["a.csv"]).is_ok());
        assert_eq!(std::fs::read_to_string(d.join("a.csv")).unwrap(), "mine");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn failed_write_leaves_neither_file_nor_temp_nor_empty_folder() {
        let d = tmp("fail");
        {
            let o = OutDir::plan(&d, false, &["x.csv"]).unwrap();
            let r: Result<String, OutputError> = o.write("x.csv", |p| {
                std::fs::write(p, "half").unwrap();
                Err(OutputError::Write { path: p.to_path_buf(), source: std::io::Error::other("disk full") })
            });
            assert!(r.is_err());
            assert!(std::fs::read_dir(&d).unwrap().next().is_none(), "temp file left behind");
        }
        assert!(!d.exists(), "empty folder left behind");
        assert!(pending().is_empty());
    }

    #[test]
    fn whole_file_is_renamed_into_place() {
        let d = tmp("ok");
        let o = OutDir::plan(&d, false, &["x.csv"]).unwrap();
        o.csv("x.csv", &["a", "b"], [vec![1.0, f64::NAN]].into_iter()).unwrap();
        assert_eq!(std::fs::read_to_string(d.join("x.csv")).unwrap(), "a,b\n1.0000000000e0,\n");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
        drop(o);
        let _ = std::fs::remove_dir_all(&d);
    }
}
