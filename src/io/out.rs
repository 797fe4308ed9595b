//! Output files. Nothing that exists is overwritten unless the caller passes `force` (`--force`).
use crate::model::Recording;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Refuses to replace an existing file unless `force`.
pub fn check_new_file(path: &Path, force: bool) -> Result<(), String> {
    if path.exists() && !force {
        return Err(format!("{} exists; pass --force to overwrite it", path.display()));
    }
    Ok(())
}

/// An output folder for one run's files. A folder holding an earlier run (a `summary.json`) is only reused
/// with `force`; any other existing file we would write is refused the same way.
pub struct OutDir {
    pub path: PathBuf,
    force: bool,
}

impl OutDir {
    pub fn create(path: &Path, force: bool) -> Result<OutDir, String> {
        if path.join("summary.json").exists() && !force {
            return Err(format!(
                "{} already holds a run (summary.json); pass --force to overwrite it, or choose another --out",
                path.display()
            ));
        }
        std::fs::create_dir_all(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        Ok(OutDir { path: path.to_path_buf(), force })
    }
    /// Path of a new file in the folder (checked against overwriting).
    pub fn file(&self, name: &str) -> Result<PathBuf, String> {
        let p = self.path.join(name);
        check_new_file(&p, self.force)?;
        Ok(p)
    }
}

/// Writes a CSV with a header and rows of numbers.
pub fn write_csv(path: &Path, header: &[&str], rows: impl Iterator<Item = Vec<f64>>) -> Result<(), String> {
    write_text_csv(path, header, rows.map(|row| row.iter().map(|v| format!("{v:.10e}")).collect()))
}

/// Writes a CSV with a header and rows of already formatted fields.
pub fn write_text_csv(path: &Path, header: &[&str], rows: impl IntoIterator<Item = Vec<String>>) -> Result<(), String> {
    let f = std::fs::File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    let err = |e: std::io::Error| format!("cannot write {}: {e}", path.display());
    writeln!(w, "{}", header.join(",")).map_err(err)?;
    for row in rows {
        writeln!(w, "{}", row.join(",")).map_err(err)?;
    }
    w.flush().map_err(err)
}

/// Writes a record in the format [`crate::io::read_recording`] reads, with the simulator's truth columns
/// (`wx_rad_s..` true rate, `bx_rad_s..` true bias) where known.
pub fn write_recording(path: &Path, rec: &Recording) -> Result<(), String> {
    let f = std::fs::File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    let err = |e: std::io::Error| format!("cannot write {}: {e}", path.display());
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
    writeln!(w, "{}", header.join(",")).map_err(err)?;
    for k in 0..rec.len() {
        let g = rec.gyro[k];
        write!(w, "{:.6},{:.10e},{:.10e},{:.10e}", rec.t[k], g[0], g[1], g[2]).map_err(err)?;
        if let Some(tq) = &rec.truth_q {
            match tq[k] {
                Some(q) => write!(w, ",{:.15},{:.15},{:.15},{:.15},1", q.w, q.i, q.j, q.k).map_err(err)?,
                None => write!(w, ",NaN,NaN,NaN,NaN,0").map_err(err)?,
            }
        }
        for v in [&rec.truth_rate, &rec.truth_bias].into_iter().flatten() {
            write!(w, ",{:.10e},{:.10e},{:.10e}", v[k][0], v[k][1], v[k][2]).map_err(err)?;
        }
        writeln!(w).map_err(err)?;
    }
    w.flush().map_err(err)
}
