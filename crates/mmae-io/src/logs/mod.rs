//! Robotics log formats read as gyro records: ROS 1 bags, ROS 2 bags (MCAP or sqlite3 storage) and PX4
//! ULog flight logs, found by their first bytes (no `--format`).
//!
//! Each reader turns its file into the readings of one gyro topic (time, rate [rad/s]; [`on_clock`]), and
//! those meet every check the CSV reader makes on a CSV's rows, as typed rows (finite values, full scale,
//! time order, gaps, the sample interval: `csv_in`'s checks). So a bag and the CSV of the same
//! readings give the same record to the last bit, and `mmae convert` writes exactly what the other commands
//! read. Times are the messages' own stamps (a ROS header's `stamp`, a ULog sample's `timestamp`), counted
//! from the first reading in integer nanoseconds before they become seconds, so 1.7e18 ns epoch stamps lose
//! nothing to f64.
//!
//! Crates: `mcap` (the format's authors' reader) and `rusqlite` (SQLite, bundled). ROS 1 (`ros1.rs`) and ULog
//! (`ulog.rs`) have readers of our own: each format is a short, fully specified sequence of records (ROS
//! wiki, "Bags/Format/2.0"; docs.px4.io, "ULog File Format"); the ROS 1 crate maps the whole file into
//! memory and the ULog crates are early releases.
pub mod ros;
pub mod ros1;
pub mod ulog;

use std::path::Path;

/// The formats read besides CSV.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// A ROS 1 `.bag` (format 2.0, chunks uncompressed, bz2 or lz4).
    Ros1,
    /// A ROS 2 bag's MCAP file (or a bag folder holding one).
    Mcap,
    /// A ROS 2 bag's sqlite3 `.db3` file (or a bag folder holding one).
    Sqlite,
    /// A PX4 flight log (`.ulg`).
    Ulog,
}

impl Format {
    /// The format of `path` from its first bytes; a folder is a ROS 2 bag ([`bag_file_in_folder`]).
    /// `Ok(None)`: a file that is none of these (the CSV reader takes it); `Err`: a folder that holds no bag
    /// or more than one, a file named `.bag`, `.mcap`, `.db3` or `.ulg` whose first bytes are not that format.
    pub fn of(path: &Path) -> Result<Option<(Format, std::path::PathBuf)>, String> {
        if path.is_dir() {
            return bag_file_in_folder(path, None).map(Some);
        }
        match Self::of_file(path) {
            Some(k) => Ok(Some((k, path.to_path_buf()))),
            None => match Self::by_extension(path) {
                Some(k) => Err(format!(
                    "named .{}, a {}, but its first bytes are not that format's (a truncated, corrupted or misnamed file?)",
                    path.extension().and_then(|e| e.to_str()).unwrap_or_default(),
                    k.name()
                )),
                None => Ok(None),
            },
        }
    }

    /// The file to read as `self` (`--format`): a ROS 2 bag folder's storage file ([`bag_file_in_folder`]),
    /// else `path` itself; the reader then says what is wrong where the bytes are not that format.
    pub fn file_in(self, path: &Path) -> Result<std::path::PathBuf, String> {
        if path.is_dir() {
            return bag_file_in_folder(path, Some(self)).map(|(_, f)| f);
        }
        Ok(path.to_path_buf())
    }

    /// The format a file's extension names, if any.
    fn by_extension(path: &Path) -> Option<Format> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "bag" => Some(Format::Ros1),
            "mcap" => Some(Format::Mcap),
            "db3" => Some(Format::Sqlite),
            "ulg" => Some(Format::Ulog),
            _ => None,
        }
    }

    fn of_file(path: &Path) -> Option<Format> {
        use std::io::Read;
        let mut head = [0u8; 16];
        let n = std::fs::File::open(path).ok()?.read(&mut head).ok()?;
        let head = &head[..n];
        if head.starts_with(b"#ROSBAG V2.0") {
            Some(Format::Ros1)
        } else if head.starts_with(b"\x89MCAP0\r\n") {
            Some(Format::Mcap)
        } else if head.starts_with(b"SQLite format 3\0") {
            Some(Format::Sqlite)
        } else if head.starts_with(b"ULog\x01\x12\x35") {
            Some(Format::Ulog)
        } else {
            None
        }
    }

    /// The format in words, as messages name it ("ROS 1 bag").
    pub fn name(self) -> &'static str {
        match self {
            Format::Ros1 => "ROS 1 bag",
            Format::Mcap => "ROS 2 bag (MCAP)",
            Format::Sqlite => "ROS 2 bag (sqlite3)",
            Format::Ulog => "PX4 ULog",
        }
    }
}

/// The storage file of the ROS 2 bag folder `dir` (of format `want` where given): the one its
/// `metadata.yaml` names (rosbag2's `relative_file_paths`), else the folder's only `.mcap` or `.db3` file.
/// Refused, with the remedy: a folder with no bag file; a split bag (metadata naming several files: reading
/// one would lose the others' readings); a named file that is not there; several bag files and no metadata
/// to say which.
pub fn bag_file_in_folder(dir: &Path, want: Option<Format>) -> Result<(Format, std::path::PathBuf), String> {
    let meta = dir.join("metadata.yaml");
    if meta.is_file() {
        let text = std::fs::read_to_string(&meta).map_err(|e| format!("cannot read {}: {e}", meta.display()))?;
        let named = metadata_files(&text);
        match named.as_slice() {
            [] => {}
            [one] => {
                let f = dir.join(one);
                if !f.is_file() {
                    return Err(format!("its metadata.yaml names {one}, which is not in the folder (a bag copied in part?)"));
                }
                let k = Format::of_file(&f).or(want).ok_or_else(|| format!("{one}, which its metadata.yaml names, is no MCAP or sqlite3 file"))?;
                return Ok((k, f));
            }
            many => {
                return Err(format!(
                    "a split bag: its metadata.yaml names {} files ({}); reading one would lose the others' readings: merge them (`ros2 bag convert`) or give one file by its path",
                    many.len(),
                    many.join(", ")
                ))
            }
        }
    }
    let mut files: Vec<_> =
        std::fs::read_dir(dir).map_err(|e| format!("cannot list the folder: {e}"))?.flatten().map(|e| e.path()).collect();
    files.sort();
    let bags: Vec<(Format, std::path::PathBuf)> = files
        .into_iter()
        .filter(|f| f.is_file())
        .filter_map(|f| Format::of_file(&f).map(|k| (k, f)))
        .filter(|(k, _)| matches!(k, Format::Mcap | Format::Sqlite) && want.is_none_or(|w| w == *k))
        .collect();
    let what = want.map_or("ROS 2 bag file (.mcap or .db3)".to_string(), |w| format!("{} file", w.name()));
    match bags.len() {
        0 => Err(format!(
            "a folder with no {what} in it (a ROS 2 bag folder holds metadata.yaml and its storage file); give the bag's folder or file"
        )),
        1 => Ok(bags.into_iter().next().expect("one")),
        _ => Err(format!(
            "a folder of {} bag files ({}) and no metadata.yaml naming one: give the file to read by its path",
            bags.len(),
            bags.iter().map(|(_, f)| f.file_name().unwrap_or_default().to_string_lossy().to_string()).collect::<Vec<_>>().join(", ")
        )),
    }
}

/// The files rosbag2's metadata.yaml lists under `relative_file_paths` (its own YAML: a key, then one
/// `- name` line per file, more indented). Only that list is read; the rest of the file is ignored.
fn metadata_files(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut indent = None;
    for line in text.lines() {
        let t = line.trim_start();
        let depth = line.len() - t.len();
        match indent {
            None if t.starts_with("relative_file_paths:") => {
                // the inline form: relative_file_paths: [a.mcap, b.mcap]
                let rest = t["relative_file_paths:".len()..].trim();
                if let Some(list) = rest.strip_prefix('[').and_then(|r| r.strip_suffix(']')) {
                    out.extend(list.split(',').map(unquote).filter(|s| !s.is_empty()));
                    return out;
                }
                indent = Some(depth);
            }
            Some(d) if t.starts_with("- ") && depth >= d => out.push(unquote(&t[2..])),
            Some(d) if !t.is_empty() && depth <= d => break,
            _ => {}
        }
    }
    out
}

fn unquote(s: &str) -> String {
    s.trim().trim_matches(|c| c == '"' || c == '\'').to_string()
}

/// One gyro reading of a log: its stamp [ns, any origin] and rate [rad/s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// Stamp \[ns\], any origin.
    pub t_ns: i128,
    /// Rate (x, y, z) \[rad/s\].
    pub gyro: [f64; 3],
}

/// What a reader found: the readings of the chosen topic, and where they came from (for messages).
#[derive(Debug, Clone)]
pub struct Readings {
    /// "FILE (ROS 1 bag, topic /imu, sensor_msgs/Imu)".
    pub source: String,
    /// The topic's name (`/imu`, `sensor_combined`).
    pub topic: String,
    /// The message fields of the time and of x, y, z, as an error names them.
    pub fields: [&'static str; 4],
    /// The readings, in the order the log holds them.
    pub readings: Vec<Reading>,
}

/// A reader's failure: the message and, where one is at fault, the record's number (1-based).
#[derive(Debug, Clone, PartialEq)]
pub struct LogError {
    /// The record (message) at fault, 1-based; `None` for the whole file.
    pub record: Option<usize>,
    /// What is wrong, in words.
    pub message: String,
}

impl LogError {
    /// A failure of the whole file.
    pub fn new(message: impl Into<String>) -> Self {
        LogError { record: None, message: message.into() }
    }
    /// A failure at record `record` (1-based).
    pub fn at(record: usize, message: impl Into<String>) -> Self {
        LogError { record: Some(record), message: message.into() }
    }
}

pub use ros::TimeSource;

/// Reads the gyro topic `topic` (or the only gyro topic) of the log `path` of format `format`, each
/// message at the time `time` picks (a bag's; a ULog sample has its one `timestamp`); `progress`: a bar
/// (or plain lines) while a large file is read ([`crate::progress::Counted`]).
pub fn read(format: Format, path: &Path, topic: Option<&str>, time: TimeSource, progress: bool) -> Result<Readings, LogError> {
    match format {
        Format::Ros1 => ros::read_ros1(path, topic, time, progress),
        Format::Mcap => ros::read_mcap(path, topic, time, progress),
        Format::Sqlite => ros::read_sqlite(path, topic, time, progress),
        Format::Ulog if time == TimeSource::Receive => {
            Err(LogError::new("--time-source receive applies to bags (a ULog sample has one time, its timestamp)"))
        }
        Format::Ulog => ulog::read(path, topic, progress),
    }
}

/// A log's attitude topic (`--attitude-topic`): each message's stamp [ns, the same clock as the gyro's] and
/// orientation q_ref<-body (w, x, y, z, as written).
#[derive(Debug, Clone)]
pub struct AttitudeReadings {
    /// "topic /mocap, geometry_msgs/PoseStamped".
    pub source: String,
    /// The time read ("header.stamp", or "the record time" with `--time-source receive`), as errors name it.
    pub stamp: &'static str,
    /// (stamp \[ns\], q_ref<-body (w, x, y, z)) per message.
    pub readings: Vec<(i128, [f64; 4])>,
}

/// Why a ULog has no attitude topic to read.
pub const ULOG_HAS_NO_ATTITUDE: &str = "--attitude-topic reads a ROS bag's pose or orientation topic; a PX4 ULog's \
     vehicle_attitude is the autopilot's own estimate from this gyro, not a measurement of the attitude";

/// Reads the attitude topic `topic` of the log `path` ([`ros::ATTITUDE_TYPES`]). A PX4 ULog has none to
/// offer: its `vehicle_attitude` is the autopilot's own estimate from this gyro, not a measurement.
pub fn read_attitude(format: Format, path: &Path, topic: &str, time: TimeSource, progress: bool) -> Result<AttitudeReadings, LogError> {
    let t = match format {
        Format::Ros1 => ros::topic_ros1(path, Some(topic), &ros::ATTITUDE, time, progress)?,
        Format::Mcap => ros::topic_mcap(path, Some(topic), &ros::ATTITUDE, time, progress)?,
        Format::Sqlite => ros::topic_sqlite(path, Some(topic), &ros::ATTITUDE, time, progress)?,
        Format::Ulog => return Err(LogError::new(ULOG_HAS_NO_ATTITUDE)),
    };
    Ok(AttitudeReadings { source: format!("topic {}, {}", t.name, t.ty), stamp: time.field(), readings: t.messages })
}

/// The readings on the record's clock: the time \[s\] from the first reading (exact integer nanoseconds,
/// then seconds, so 1.7e18 ns epoch stamps lose nothing) and the rates [rad/s], made as they are taken;
/// `progress` advanced by the rows made.
pub fn on_clock(readings: Vec<Reading>, progress: &crate::progress::Progress) -> impl Iterator<Item = (f64, [f64; 3])> + '_ {
    let t0 = readings.first().map_or(0, |x| x.t_ns);
    readings.into_iter().enumerate().map(move |(k, x)| {
        progress.row(k);
        ((x.t_ns - t0) as f64 / 1e9, x.gyro)
    })
}

/// The topics a file offers, for a message that asks the user to choose one.
pub(crate) fn topic_list(topics: &[(String, String)]) -> String {
    topics.iter().map(|(t, ty)| format!("{t} ({ty})")).collect::<Vec<_>>().join(", ")
}

/// Picks the topic of a kind (`kind`: its types, as a message names them; `option`: the option that names
/// it): `wanted` if given (it must be among `of_kind`), else the only one.
pub(crate) fn choose_topic(
    wanted: Option<&str>,
    of_kind: &[(String, String)],
    all: &[(String, String)],
    kind: &str,
    option: &str,
) -> Result<String, LogError> {
    match wanted {
        Some(w) => match of_kind.iter().find(|(t, _)| t == w) {
            Some((t, _)) => Ok(t.clone()),
            None if all.iter().any(|(t, _)| t == w) => {
                Err(LogError::new(format!("{option} {w} is not of type {kind}; the topics of that type are: {}", none_or(of_kind))))
            }
            None => Err(LogError::new(format!("{option} {w}: no such topic; the file has: {}", none_or(all)))),
        },
        None => match of_kind {
            [] => Err(LogError::new(format!("no topic of type {kind} in the file; it has: {}", none_or(all)))),
            [(t, _)] => Ok(t.clone()),
            many => Err(LogError::new(format!("several topics of type {kind}: {}; choose one with {option}", topic_list(many)))),
        },
    }
}

fn none_or(t: &[(String, String)]) -> String {
    if t.is_empty() {
        "none".into()
    } else {
        topic_list(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Epoch-nanosecond stamps become seconds from the first reading exactly, and every rate is kept as
    /// it was.
    #[test]
    fn the_clock_is_exact() {
        let base = 1_700_000_000_000_000_000i128;
        let g = [1.0 / 3.0, -2.5e-7, std::f64::consts::PI];
        let readings = vec![Reading { t_ns: base, gyro: g }, Reading { t_ns: base + 10_000_001, gyro: g }];
        let off = crate::progress::Progress::new(0, "", false);
        let rows: Vec<(f64, [f64; 3])> = on_clock(readings, &off).collect();
        assert_eq!(rows, vec![(0.0, g), (0.010000001, g)]);
    }

    #[test]
    fn the_only_gyro_topic_is_chosen_and_a_wrong_one_named() {
        let all = vec![("/imu".to_string(), "sensor_msgs/Imu".to_string()), ("/pose".to_string(), "geometry_msgs/PoseStamped".to_string())];
        let gyro = vec![all[0].clone()];
        assert_eq!(choose_topic(None, &gyro, &all, "IMU", "--topic").unwrap(), "/imu");
        assert!(choose_topic(Some("/pose"), &gyro, &all, "IMU", "--topic").unwrap_err().message.contains("is not of type IMU"));
        assert!(choose_topic(Some("/x"), &gyro, &all, "IMU", "--topic").unwrap_err().message.contains("no such topic"));
        let two = vec![all[0].clone(), ("/imu2".to_string(), "sensor_msgs/Imu".to_string())];
        assert!(choose_topic(None, &two, &all, "IMU", "--topic").unwrap_err().message.contains("--topic"));
    }
}
