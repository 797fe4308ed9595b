//! The recordings of a fleet: the paths given (files, folders, globs) expanded into a sorted list, each with
//! the stable name its results are stored under.
use crate::pipeline::error::usage;
use crate::Result;
use std::path::{Path, PathBuf};

/// One recording of the fleet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Unit {
    /// The path as found (a file, or a ROS 2 bag's folder).
    pub path: PathBuf,
    /// The name its results are stored under, `units/<id>/`: the file name (characters outside
    /// `[A-Za-z0-9._-]` as `_`) and 8 hex digits of the FNV-1a hash of its absolute path, so that two
    /// `gyro.csv` in two folders stay apart and a rerun from another folder finds the same name.
    pub id: String,
}

/// The file names a folder is searched for (what `identify` reads: CSV, gzipped CSV, ROS 1 bags, a ROS 2
/// bag's MCAP or SQLite file, PX4 ULogs).
pub const READ: &[&str] = &[".csv", ".csv.gz", ".bag", ".mcap", ".db3", ".ulg"];

/// A ROS 2 bag's folder holds this file; the folder is then one recording.
const ROS2_METADATA: &str = "metadata.yaml";

/// The recordings named by `args`, sorted by path, each once. A file is taken as given (whatever its name),
/// a folder is searched recursively for the names in [`READ`] (a ROS 2 bag's folder is one recording;
/// hidden entries and `skip`, the fleet's own output folder, are passed over), an argument that names no
/// file but holds `*`, `?` or `[` is a glob. A path that does not exist is kept: its row says so. A folder or
/// glob that finds nothing is an error, as is a fleet of no recordings.
pub fn expand(args: &[PathBuf], skip: &Path) -> Result<Vec<Unit>> {
    let skip = absolute(skip);
    let mut found: Vec<PathBuf> = Vec::new();
    for a in args {
        let text = a.to_string_lossy();
        if a.is_dir() {
            let before = found.len();
            walk(a, &skip, &mut found).map_err(|e| usage("PATH", format!("{}: cannot read the folder: {e}", a.display())))?;
            if found.len() == before {
                return Err(usage("PATH", format!("{}: no recording in the folder (searched for {})", a.display(), READ.join(", "))).into());
            }
        } else if !a.exists() && text.contains(['*', '?', '[']) {
            // as a shell expands it: a leading dot matched only by a dot
            let shell = glob::MatchOptions { require_literal_leading_dot: true, ..Default::default() };
            let paths = glob::glob_with(&text, shell).map_err(|e| usage("PATH", format!("{text}: not a glob: {e}")))?;
            let before = found.len();
            for p in paths.flatten() {
                if p.is_dir() && !is_ros2_bag(&p) {
                    walk(&p, &skip, &mut found).map_err(|e| usage("PATH", format!("{}: cannot read the folder: {e}", p.display())))?;
                } else if absolute(&p) != skip {
                    found.push(p);
                }
            }
            if found.len() == before {
                return Err(usage("PATH", format!("{text}: the glob matches no file")).into());
            }
        } else {
            found.push(a.clone());
        }
    }
    let mut units: Vec<Unit> = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for p in found {
        let abs = absolute(&p);
        if seen.insert(abs.clone()) {
            units.push(Unit { id: id_of(&p, &abs), path: p });
        }
    }
    units.sort_by(|a, b| a.path.cmp(&b.path));
    if units.is_empty() {
        return Err(usage("PATH", "no recording given").into());
    }
    Ok(units)
}

fn is_ros2_bag(dir: &Path) -> bool {
    dir.join(ROS2_METADATA).is_file()
}

fn walk(dir: &Path, skip: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    if is_ros2_bag(dir) {
        out.push(dir.to_path_buf());
        return Ok(());
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)?.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if name.starts_with('.') || absolute(&p) == skip {
            continue;
        }
        if p.is_dir() {
            walk(&p, skip, out)?;
        } else if READ.iter().any(|ext| name.to_ascii_lowercase().ends_with(ext)) {
            out.push(p);
        }
    }
    Ok(())
}

/// `p` made absolute (canonical where it exists, else joined to the working folder).
fn absolute(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| std::env::current_dir().map(|d| d.join(p)).unwrap_or_else(|_| p.to_path_buf()))
}

/// FNV-1a, 64 bits (Fowler, Noll & Vo), folded to 32: a short stable hash of a path.
fn fnv1a(bytes: &[u8]) -> u32 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    (h ^ (h >> 32)) as u32
}

fn id_of(p: &Path, abs: &Path) -> String {
    let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "recording".into());
    let clean: String = name.chars().map(|c| if c.is_ascii_alphanumeric() || "._-".contains(c) { c } else { '_' }).collect();
    format!("{clean}-{:08x}", fnv1a(abs.to_string_lossy().as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The published FNV-1a 64-bit test vectors ("" and "a"), folded to 32 bits as [`fnv1a`] folds them.
    #[test]
    fn the_hash_is_fnv1a() {
        let fold = |h: u64| (h ^ (h >> 32)) as u32;
        assert_eq!(fnv1a(b""), fold(0xcbf2_9ce4_8422_2325));
        assert_eq!(fnv1a(b"a"), fold(0xaf63_dc4c_8601_ec8c));
    }

    #[test]
    fn folders_globs_and_files_expand_sorted_and_once() {
        let d = std::env::temp_dir().join(format!("mmae-fleet-paths-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("a/sub")).unwrap();
        std::fs::create_dir_all(d.join("bag2")).unwrap();
        std::fs::create_dir_all(d.join("out")).unwrap();
        for f in
            ["a/u2.csv", "a/sub/u1.CSV.gz", "a/notes.txt", "a/.hidden.csv", "bag2/metadata.yaml", "bag2/x.mcap", "out/fleet.csv", "z.ulg"]
        {
            std::fs::write(d.join(f), "x").unwrap();
        }
        let units = expand(&[d.join("a"), d.clone(), d.join("a/u2.csv")], &d.join("out")).unwrap();
        let names: Vec<String> = units.iter().map(|u| u.path.strip_prefix(&d).unwrap().display().to_string()).collect();
        assert_eq!(names, ["a/sub/u1.CSV.gz", "a/u2.csv", "bag2", "z.ulg"]);
        assert!(units[1].id.starts_with("u2.csv-") && units[1].id.len() == "u2.csv-".len() + 8, "{}", units[1].id);
        let globbed = expand(&[PathBuf::from(format!("{}/a/*.csv", d.display()))], &d.join("out")).unwrap();
        assert_eq!(globbed.len(), 1);
        assert_eq!(globbed[0].id, units[1].id, "the same file has the same id however it was named");
        let e = expand(&[PathBuf::from(format!("{}/none/*.csv", d.display()))], &d.join("out")).unwrap_err().to_string();
        assert!(e.contains("matches no file"), "{e}");
        let e = expand(&[d.join("out")], &d.join("elsewhere")).unwrap();
        assert_eq!(e.len(), 1, "fleet.csv is a CSV like any other when the folder is not the output");
        let missing = expand(&[d.join("gone.csv")], &d.join("out")).unwrap();
        assert_eq!(missing.len(), 1, "a missing file is kept: its row says so");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
