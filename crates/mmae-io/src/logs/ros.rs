//! ROS bags: `sensor_msgs/Imu` messages (or an attitude topic's) of one topic, from ROS 1 bags (our own reader,
//! [`super::ros1`]) and ROS 2 bags in
//! MCAP (`mcap` crate) or sqlite3 (`rusqlite`) storage.
//!
//! The message layout (sensor_msgs/msg/Imu, std_msgs/msg/Header): header (stamp, frame_id), orientation
//! (x, y, z, w), its 3 x 3 covariance, angular_velocity (x, y, z) [rad/s], its covariance, then the linear
//! acceleration. ROS 1 writes it packed, little-endian, with a `seq` before the stamp (uint32 secs, nsecs)
//! and strings as a uint32 length and bytes (ROS wiki, "roscpp serialization"). ROS 2 writes CDR (OMG
//! DDS-XTypes 7.4.3.5): a 4-byte encapsulation header (0x00 0x01: little-endian), then each primitive
//! aligned to its own size from the start of the payload after that header; the stamp is int32 sec,
//! uint32 nanosec; a string is a uint32 length that counts its closing NUL, then the bytes.
//!
//! Attitude topics (`--attitude-topic`): geometry_msgs PoseStamped, PoseWithCovarianceStamped,
//! QuaternionStamped, TransformStamped and nav_msgs/Odometry, their orientation read after the header (and
//! the position or a child frame id where the type has one), in the same two serializations.
use super::{choose_topic, LogError, Reading, Readings};
use std::path::Path;

/// One message decoded: (data, type name, CDR or ROS 1) to its header stamp \[ns\] and a value.
pub type Decode<V> = fn(data: &[u8], ty: &str, cdr: bool) -> Result<(i128, V), String>;

/// What a topic is read for: the message types it may have, and how one message is decoded into its
/// header stamp \[ns\] and a value.
pub struct Kind<V> {
    /// The types, as a message names them: "sensor_msgs/Imu".
    pub what: &'static str,
    /// The option that names the topic.
    pub option: &'static str,
    /// Whether a topic's type (its ROS 1 or ROS 2 name) is one this kind decodes.
    pub accepts: fn(&str) -> bool,
    /// One message of type `ty` (its ROS 1 or ROS 2 name) in ROS 1 serialization (`cdr` false) or CDR.
    pub decode: Decode<V>,
}

/// A gyro topic: sensor_msgs/Imu's stamp \[ns\] and angular velocity [rad/s].
pub const IMU: Kind<[f64; 3]> = Kind {
    what: "sensor_msgs/Imu",
    option: "--topic",
    accepts: |ty| ty == "sensor_msgs/Imu" || ty == "sensor_msgs/msg/Imu",
    decode: |d, _, cdr| if cdr { imu_cdr(d) } else { imu_ros1(d) },
};

/// The message types an attitude topic may have (a motion-capture system's or a star tracker's output),
/// each with its orientation quaternion (x, y, z, w), the rotation from the body frame to the reference
/// frame (REP 103, geometry_msgs): the convention of the tool's truth and `mq_*` columns.
pub const ATTITUDE_TYPES: [&str; 5] = [
    "geometry_msgs/PoseStamped",
    "geometry_msgs/PoseWithCovarianceStamped",
    "geometry_msgs/QuaternionStamped",
    "geometry_msgs/TransformStamped",
    "nav_msgs/Odometry",
];

/// An attitude topic: its stamp \[ns\] and orientation, scalar first (w, x, y, z), as written (the reader
/// checks the norm).
pub const ATTITUDE: Kind<[f64; 4]> = Kind {
    what:
        "pose or orientation (geometry_msgs/PoseStamped, PoseWithCovarianceStamped, QuaternionStamped, TransformStamped, nav_msgs/Odometry)",
    option: "--attitude-topic",
    accepts: |ty| ATTITUDE_TYPES.iter().any(|t| ros1_name(ty) == *t),
    decode: attitude_msg,
};

/// A type's ROS 1 name: `pkg/msg/Name` becomes `pkg/Name`.
fn ros1_name(ty: &str) -> String {
    ty.replacen("/msg/", "/", 1)
}

/// A little-endian reader over a message's bytes. ROS 1 is packed; CDR (`cdr`) aligns each primitive to
/// its own size, counted from `base` (the payload after the encapsulation header).
struct Bytes<'a> {
    data: &'a [u8],
    pos: usize,
    base: usize,
    cdr: bool,
}

impl<'a> Bytes<'a> {
    /// After the 4-byte encapsulation header of a CDR message (0x00 0x01: little-endian), or from the first
    /// byte of a ROS 1 one.
    fn new(data: &'a [u8], cdr: bool) -> Result<Self, String> {
        if !cdr {
            return Ok(Bytes { data, pos: 0, base: 0, cdr });
        }
        match data.get(..2) {
            Some([0x00, 0x01]) => Ok(Bytes { data, pos: 4, base: 4, cdr }),
            Some([0x00, 0x00]) => Err("big-endian CDR is not read (the message's encapsulation header is 0x0000)".into()),
            _ => Err("not a CDR message (its encapsulation header is not 0x0001)".into()),
        }
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.data.len()).ok_or_else(|| {
            format!("the message ends after {} bytes, inside its fields (a truncated or mistyped message)", self.data.len())
        })?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn align(&mut self, n: usize) {
        let off = (self.pos - self.base) % n;
        if self.cdr && off != 0 {
            self.pos += n - off;
        }
    }
    fn u32(&mut self) -> Result<u32, String> {
        self.align(4);
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    fn f64(&mut self) -> Result<f64, String> {
        self.align(8);
        Ok(f64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
    fn skip_f64s(&mut self, n: usize) -> Result<(), String> {
        self.align(8);
        self.take(8 * n).map(|_| ())
    }
    fn skip_string(&mut self) -> Result<(), String> {
        let n = self.u32()? as usize;
        if n > self.data.len() {
            return Err(format!("a string length of {n} bytes in a {}-byte message (a mistyped message?)", self.data.len()));
        }
        self.take(n).map(|_| ())
    }
    /// std_msgs/Header: ROS 1 `seq`, then the stamp (ROS 1 uint32 secs, nsecs; ROS 2 int32 sec, uint32
    /// nanosec) and `frame_id`. The stamp \[ns\].
    fn header(&mut self) -> Result<i128, String> {
        if !self.cdr {
            let _seq = self.u32()?;
        }
        let secs = self.u32()?;
        let secs = if self.cdr { secs as i32 as i128 } else { secs as i128 };
        let nsecs = self.u32()?;
        self.skip_string()?;
        Ok(secs * 1_000_000_000 + nsecs as i128)
    }
}

/// (stamp \[ns\], angular velocity [rad/s]) of a ROS 1 sensor_msgs/Imu.
pub fn imu_ros1(data: &[u8]) -> Result<(i128, [f64; 3]), String> {
    imu(Bytes::new(data, false)?)
}

/// (stamp \[ns\], angular velocity [rad/s]) of a ROS 2 sensor_msgs/msg/Imu in CDR.
pub fn imu_cdr(data: &[u8]) -> Result<(i128, [f64; 3]), String> {
    imu(Bytes::new(data, true)?)
}

/// The whole message is read (orientation and its covariance, the angular velocity and its covariance,
/// the linear acceleration and its covariance), so a message of another type under the Imu's name (an
/// Odometry, say) is refused by its length rather than read as zeros; a first covariance element of -1
/// says the message carries no angular velocity (REP 145), which is refused too.
fn imu(mut b: Bytes) -> Result<(i128, [f64; 3]), String> {
    let t = b.header()?;
    b.skip_f64s(4 + 9)?;
    let w = [b.f64()?, b.f64()?, b.f64()?];
    let cov0 = b.f64()?;
    b.skip_f64s(8 + 3 + 9)?;
    let left = b.data.len() - b.pos;
    if left >= 8 {
        return Err(format!(
            "{left} bytes after the last field of a sensor_msgs/Imu ({} in all): another message type under the Imu's name?",
            b.data.len()
        ));
    }
    if cov0 == -1.0 {
        return Err("angular_velocity_covariance[0] is -1: the message says it carries no angular velocity (REP 145)".into());
    }
    Ok((t, w))
}

/// (stamp \[ns\], orientation w, x, y, z) of an attitude message of type `ty` ([`ATTITUDE_TYPES`]): after the
/// header, a QuaternionStamped holds the quaternion; a pose (PoseStamped, PoseWithCovarianceStamped) a
/// position (3 doubles) first; Odometry and TransformStamped a `child_frame_id` string, then the position
/// or translation, then the quaternion.
fn attitude_msg(data: &[u8], ty: &str, cdr: bool) -> Result<(i128, [f64; 4]), String> {
    let mut b = Bytes::new(data, cdr)?;
    let t = b.header()?;
    match ros1_name(ty).as_str() {
        "geometry_msgs/QuaternionStamped" => {}
        "geometry_msgs/PoseStamped" | "geometry_msgs/PoseWithCovarianceStamped" => b.skip_f64s(3)?,
        "geometry_msgs/TransformStamped" | "nav_msgs/Odometry" => {
            b.skip_string()?;
            b.skip_f64s(3)?;
        }
        other => return Err(format!("{other} is not an attitude type")),
    }
    let (x, y, z, w) = (b.f64()?, b.f64()?, b.f64()?, b.f64()?);
    Ok((t, [w, x, y, z]))
}

/// One topic's decoded messages, (time \[ns\], value), in the order the bag holds them (record-time order;
/// a time that goes backwards is the CSV reader's to refuse, naming the message), and the topic's name
/// and type.
pub struct Topic<V> {
    /// The topic's name.
    pub name: String,
    /// The topic's message type, as the bag names it.
    pub ty: String,
    /// (time \[ns\], value) per message.
    pub messages: Vec<(i128, V)>,
}

/// Which time a message is read at (`--time-source`): its header stamp (when the sensor measured) or the
/// bag's record time (when the recorder received it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeSource {
    /// The message's `header.stamp`.
    Header,
    /// The bag's record (receive) time.
    Receive,
}

impl TimeSource {
    /// The time's name in a message (errors name it).
    pub fn field(self) -> &'static str {
        match self {
            TimeSource::Header => "header.stamp",
            TimeSource::Receive => "the record time",
        }
    }
}

/// A decoded message at the time `source` picks (`received`: the bag's record time \[ns\]).
fn at_time<V>(decoded: (i128, V), received: i128, source: TimeSource) -> (i128, V) {
    match source {
        TimeSource::Header => decoded,
        TimeSource::Receive => (received, decoded.1),
    }
}

/// A ROS 1 bag's topic of `kind`: `topic`, or the bag's only one of that kind ([`super::ros1`]: one chunk in
/// memory at a time).
pub fn topic_ros1<V>(path: &Path, topic: Option<&str>, kind: &Kind<V>, time: TimeSource, progress: bool) -> Result<Topic<V>, LogError> {
    let bag = super::ros1::Bag::open(path, progress)?;
    let all = bag.topics();
    let of_kind: Vec<(String, String)> = all.iter().filter(|(_, ty)| (kind.accepts)(ty)).cloned().collect();
    let chosen = choose_topic(topic, &of_kind, &all, kind.what, kind.option)?;
    let ty = of_kind.iter().find(|(t, _)| *t == chosen).map(|x| x.1.clone()).expect("chosen from the list");
    let ids = bag.connections_of(&chosen);
    let mut out = Vec::new();
    bag.messages(|conn, received, data| {
        if ids.contains(&conn) {
            let m = (kind.decode)(data, &ty, false).map_err(|e| LogError::at(out.len() + 1, e))?;
            out.push(at_time(m, received, time));
        }
        Ok(())
    })?;
    Ok(Topic { name: chosen, ty, messages: out })
}

/// A ROS 2 MCAP file's topic of `kind` (CDR), streamed from the file. One pass over the messages (MCAP's summary, which would list
/// the channels first, is optional): every topic of the kind is decoded as it comes, and the topic is
/// chosen once all are known.
pub fn topic_mcap<V>(path: &Path, topic: Option<&str>, kind: &Kind<V>, time: TimeSource, progress: bool) -> Result<Topic<V>, LogError> {
    check_mcap_records(path)?;
    let file = crate::progress::Counted::file(path, progress).map_err(|e| LogError::new(format!("cannot read: {e}")))?;
    let mut all: Vec<(String, String)> = Vec::new();
    // per topic of the kind its messages, or the first one it could not decode
    let mut decoded: Vec<Result<Vec<(i128, V)>, LogError>> = Vec::new();
    // streamed: memory of the largest chunk, not of the file
    let mut reader = mcap::io::MessageReader::new(std::io::BufReader::with_capacity(1 << 20, file));
    for m in &mut reader {
        let m = m.map_err(|e| LogError::new(format!("{e} (a truncated or corrupted MCAP file?)")))?;
        let k = match all.iter().position(|(t, _)| *t == m.channel.topic) {
            Some(k) => k,
            None => {
                let ty = m.channel.schema.as_ref().map_or(String::new(), |s| s.name.clone());
                all.push((m.channel.topic.clone(), ty));
                decoded.push(Ok(Vec::new()));
                all.len() - 1
            }
        };
        if !(kind.accepts)(&all[k].1) {
            continue;
        }
        if let Ok(v) = &mut decoded[k] {
            let r = if m.channel.message_encoding != "cdr" {
                Err(LogError::new(format!("topic {}: message encoding '{}', not cdr", m.channel.topic, m.channel.message_encoding)))
            } else {
                (kind.decode)(&m.data, &all[k].1, true)
                    .map(|x| at_time(x, m.log_time as i128, time))
                    .map_err(|e| LogError::at(v.len() + 1, e))
            };
            match r {
                Ok(x) => v.push(x),
                Err(e) => decoded[k] = Err(e),
            }
        }
    }
    reader.into_inner().get_ref().finish();
    let of_kind: Vec<(String, String)> = all.iter().filter(|(_, ty)| (kind.accepts)(ty)).cloned().collect();
    let name = choose_topic(topic, &of_kind, &all, kind.what, kind.option)?;
    let k = all.iter().position(|(t, _)| *t == name).expect("chosen from the list");
    let messages = std::mem::replace(&mut decoded[k], Ok(Vec::new()))?;
    Ok(Topic { name, ty: all[k].1.clone(), messages })
}

/// A decompressed chunk may hold at most this many times its compressed bytes, beyond
/// [`MAX_PLAIN_CHUNK`]: readings of a sensor do not compress a thousandfold, a decompression bomb does.
pub const MAX_CHUNK_RATIO: u64 = 1000;

/// Chunks up to this size \[bytes\] are read whatever their compression ratio.
pub const MAX_PLAIN_CHUNK: u64 = 64 << 20;

/// Whether a chunk of `compressed` bytes may declare `plain` bytes after decompression (see
/// [`MAX_CHUNK_RATIO`]); the error says why not.
pub fn check_chunk_size(plain: u64, compressed: u64) -> Result<(), String> {
    if plain > MAX_PLAIN_CHUNK && plain / MAX_CHUNK_RATIO > compressed {
        return Err(format!(
            "a chunk declares {plain} bytes from {compressed} compressed, a ratio over {MAX_CHUNK_RATIO} that no record of readings reaches (a corrupted file or a decompression bomb?)"
        ));
    }
    Ok(())
}

/// The MCAP file's records checked before the `mcap` crate reads them (it allocates what a record
/// declares): each record's length within what the file has left, and each chunk's declared
/// uncompressed size within [`check_chunk_size`]. Headers only, each record skipped by a seek.
fn check_mcap_records(path: &Path) -> Result<(), LogError> {
    use std::io::{Read, Seek, SeekFrom};
    let bad = |at: u64, m: String| LogError::new(format!("MCAP record at byte {at}: {m} (a truncated or corrupted MCAP file?)"));
    let mut f = std::fs::File::open(path).map_err(|e| LogError::new(format!("cannot read: {e}")))?;
    let len = f.metadata().map_err(|e| LogError::new(format!("cannot read: {e}")))?.len();
    let mut at = 8u64; // the magic
    let mut head = [0u8; 9];
    // every record header the file holds (a truncated file has no closing magic to leave out)
    while at + 9 <= len {
        f.seek(SeekFrom::Start(at)).and_then(|_| f.read_exact(&mut head)).map_err(|e| bad(at, e.to_string()))?;
        let n = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
        let left = len - at - 9;
        if n > left {
            return Err(bad(at, format!("its length {n} exceeds the {left} bytes the file has left")));
        }
        // a chunk: start and end time, uncompressed size, crc, compression (u32 length, text), records
        if head[0] == 0x06 && n >= 28 {
            let mut c = [0u8; 28];
            f.read_exact(&mut c).map_err(|e| bad(at, e.to_string()))?;
            let plain = u64::from_le_bytes(c[16..24].try_into().expect("8 bytes"));
            check_chunk_size(plain, n).map_err(|m| bad(at, m))?;
            // then the compression's name (u32 length, text) and the records (u64 length, bytes)
            let mut cl = [0u8; 4];
            f.read_exact(&mut cl).map_err(|e| bad(at, e.to_string()))?;
            if u32::from_le_bytes(cl) == 0 && n >= 40 {
                // an uncompressed chunk's records are read in place: each one's length within the chunk
                let mut rl = [0u8; 8];
                f.read_exact(&mut rl).map_err(|e| bad(at, e.to_string()))?;
                let records = u64::from_le_bytes(rl).min(n - 40);
                let start = at + 9 + 40;
                let mut i = 0u64;
                while i + 9 <= records {
                    f.seek(SeekFrom::Start(start + i)).and_then(|_| f.read_exact(&mut head)).map_err(|e| bad(start + i, e.to_string()))?;
                    let m = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
                    if m > records - i - 9 {
                        return Err(bad(start + i, format!("its length {m} exceeds the {} bytes its chunk has left", records - i - 9)));
                    }
                    i += 9 + m;
                }
            }
        }
        at += 9 + n;
    }
    Ok(())
}

/// A ROS 2 sqlite3 bag's topic of `kind` (tables `topics` and `messages`, rosbag2's schema).
pub fn topic_sqlite<V>(path: &Path, topic: Option<&str>, kind: &Kind<V>, time: TimeSource, progress: bool) -> Result<Topic<V>, LogError> {
    use rusqlite::{Connection, OpenFlags};
    let sql = |e: rusqlite::Error| LogError::new(format!("not a readable ROS 2 sqlite3 bag: {e}"));
    let db = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY).map_err(sql)?;
    let mut st = db.prepare("SELECT id, name, type FROM topics").map_err(sql)?;
    let topics: Vec<(i64, String, String)> =
        st.query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?))).map_err(sql)?.collect::<Result<_, _>>().map_err(sql)?;
    let all: Vec<(String, String)> = topics.iter().map(|(_, t, ty)| (t.clone(), ty.clone())).collect();
    let of_kind: Vec<(String, String)> = all.iter().filter(|(_, ty)| (kind.accepts)(ty)).cloned().collect();
    let name = choose_topic(topic, &of_kind, &all, kind.what, kind.option)?;
    let (id, ty) = topics.iter().find(|(_, t, _)| *t == name).map(|t| (t.0, t.2.clone())).expect("chosen from the list");
    // progress by the topic's messages (SQLite reads its pages in the order it chooses, not the file's)
    let len = std::fs::metadata(path).map_or(0, |m| m.len());
    let bar = match progress && len >= crate::progress::READ_PROGRESS_MIN_BYTES {
        true => {
            let n: u64 = db.query_row("SELECT COUNT(*) FROM messages WHERE topic_id = ?1", [id], |r| r.get(0)).map_err(sql)?;
            crate::progress::Progress::new(n, &format!("reading {}, messages", crate::progress::file_name(path)), true)
        }
        false => crate::progress::Progress::new(0, "", false),
    };
    let mut st = db.prepare("SELECT data, timestamp FROM messages WHERE topic_id = ?1 ORDER BY timestamp, id").map_err(sql)?;
    let mut rows = st.query([id]).map_err(sql)?;
    let mut out = Vec::new();
    while let Some(r) = rows.next().map_err(sql)? {
        let (data, received): (Vec<u8>, i64) = (r.get(0).map_err(sql)?, r.get(1).map_err(sql)?);
        let m = (kind.decode)(&data, &ty, true).map_err(|e| LogError::at(out.len() + 1, e))?;
        bar.row(out.len());
        out.push(at_time(m, received as i128, time));
    }
    bar.finish_at(out.len() as u64);
    Ok(Topic { name, ty, messages: out })
}

/// A bag's gyro topic as readings; `storage`: "ROS 1 bag", "ROS 2 bag, MCAP", ...
fn gyro_readings(path: &Path, storage: &str, t: Topic<[f64; 3]>, time: TimeSource) -> Readings {
    let at = if time == TimeSource::Receive { ", times received" } else { "" };
    Readings {
        source: format!("{} ({storage}, topic {}, {}{at})", path.display(), t.name, t.ty),
        topic: t.name.clone(),
        fields: [time.field(), "angular_velocity.x", "angular_velocity.y", "angular_velocity.z"],
        readings: t.messages.into_iter().map(|(t_ns, gyro)| Reading { t_ns, gyro }).collect(),
    }
}

/// A ROS 1 bag's sensor_msgs/Imu topic.
pub fn read_ros1(path: &Path, topic: Option<&str>, time: TimeSource, progress: bool) -> Result<Readings, LogError> {
    Ok(gyro_readings(path, "ROS 1 bag", topic_ros1(path, topic, &IMU, time, progress)?, time))
}

/// A ROS 2 MCAP file's sensor_msgs/msg/Imu topic.
pub fn read_mcap(path: &Path, topic: Option<&str>, time: TimeSource, progress: bool) -> Result<Readings, LogError> {
    Ok(gyro_readings(path, "ROS 2 bag, MCAP", topic_mcap(path, topic, &IMU, time, progress)?, time))
}

/// A ROS 2 sqlite3 bag's sensor_msgs/msg/Imu topic.
pub fn read_sqlite(path: &Path, topic: Option<&str>, time: TimeSource, progress: bool) -> Result<Readings, LogError> {
    Ok(gyro_readings(path, "ROS 2 bag, sqlite3", topic_sqlite(path, topic, &IMU, time, progress)?, time))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ROS 1 Imu laid out by hand from the message definition: seq, stamp, a 4-byte frame id, then the
    /// orientation block; the rate is read from where the definition puts it.
    #[test]
    fn ros1_imu_fields_are_where_the_definition_puts_them() {
        let mut m = Vec::new();
        m.extend(7u32.to_le_bytes());
        m.extend(1_700_000_000u32.to_le_bytes());
        m.extend(250u32.to_le_bytes());
        m.extend(4u32.to_le_bytes());
        m.extend(b"imu0");
        m.extend([0u8; 8 * 13]);
        for v in [0.125f64, -2.0, 3.5] {
            m.extend(v.to_le_bytes());
        }
        m.extend([0u8; 8 * 21]);
        assert_eq!(imu_ros1(&m).unwrap(), (1_700_000_000_000_000_250, [0.125, -2.0, 3.5]));
        assert!(imu_ros1(&m[..40]).unwrap_err().contains("truncated"));
        // a longer message under the Imu's name (an Odometry is 85 doubles and a string after its header)
        let mut long = m.clone();
        long.extend([0u8; 8 * 50]);
        assert!(imu_ros1(&long).unwrap_err().contains("another message type"));
        // REP 145: angular_velocity_covariance[0] = -1, no angular velocity in the message
        let mut none = m.clone();
        let at = 4 * 4 + 4 + 8 * 16;
        none[at..at + 8].copy_from_slice(&(-1.0f64).to_le_bytes());
        assert!(imu_ros1(&none).unwrap_err().contains("REP 145"));
    }

    /// CDR: the frame id "imu" (length 4 with its NUL) ends at offset 16 of the payload, already 8-aligned;
    /// "imu_1" (6) ends at 18, so 6 padding bytes come before the doubles.
    #[test]
    fn cdr_imu_aligns_the_doubles() {
        for frame in ["imu", "imu_1"] {
            let mut m = vec![0x00, 0x01, 0x00, 0x00];
            m.extend(5i32.to_le_bytes());
            m.extend(9u32.to_le_bytes());
            m.extend((frame.len() as u32 + 1).to_le_bytes());
            m.extend(frame.as_bytes());
            m.push(0);
            while (m.len() - 4) % 8 != 0 {
                m.push(0xAA);
            }
            m.extend([0u8; 8 * 13]);
            for v in [1.0f64, 2.0, -3.0] {
                m.extend(v.to_le_bytes());
            }
            m.extend([0u8; 8 * 21]);
            assert_eq!(imu_cdr(&m).unwrap(), (5_000_000_009, [1.0, 2.0, -3.0]), "{frame}");
        }
        assert!(imu_cdr(&[0x00, 0x00, 0, 0]).unwrap_err().contains("big-endian"));
    }

    /// Declared sizes a file cannot back are refused before any allocation: an MCAP record longer than the
    /// file (2^60 bytes), a chunk whose uncompressed size is a bomb's; a bag's chunk ratio likewise, while
    /// plain and ordinary chunks pass.
    #[test]
    fn declared_sizes_are_checked_before_they_are_allocated() {
        let magic = b"\x89MCAP0\r\n";
        let dir = std::env::temp_dir().join(format!("mmae-mcap-sizes-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let write = |name: &str, record: &[u8]| {
            let f = dir.join(name);
            std::fs::write(&f, [&magic[..], record, &magic[..]].concat()).unwrap();
            f
        };
        let mut long = vec![0x06u8];
        long.extend((1u64 << 60).to_le_bytes());
        long.extend([0u8; 40]);
        let e = check_mcap_records(&write("long.mcap", &long)).unwrap_err();
        assert!(e.message.contains("exceeds the 48 bytes the file has left"), "{}", e.message);
        // a 40-byte chunk record: start and end time, then its declared uncompressed size, crc, compression
        let chunk = |plain: u64| [&[0x06u8][..], &40u64.to_le_bytes(), &[0u8; 16], &plain.to_le_bytes(), &[0u8; 16]].concat();
        let e = check_mcap_records(&write("bomb.mcap", &chunk(1 << 40))).unwrap_err();
        assert!(e.message.contains("decompression bomb"), "{}", e.message);
        assert!(check_mcap_records(&write("fine.mcap", &chunk(4000))).is_ok());
        std::fs::remove_dir_all(&dir).ok();
        assert!(check_chunk_size(1 << 30, 168_000).is_err());
        assert!(check_chunk_size(768_000, 100_000).is_ok());
        assert!(check_chunk_size(MAX_PLAIN_CHUNK, 1).is_ok());
    }
}
