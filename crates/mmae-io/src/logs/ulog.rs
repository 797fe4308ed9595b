//! PX4 ULog flight logs (docs.px4.io, "ULog File Format"): the gyro of `sensor_combined` (`timestamp` \[us\],
//! `gyro_rad[3]` [rad/s]) or of a `sensor_gyro` instance (`timestamp`, `x`, `y`, `z`).
//!
//! The file: a 16-byte header (the magic "ULog" 0x01 0x12 0x35, a version byte, a uint64 start time), then
//! messages, each a uint16 size, a uint8 type and that many bytes, all little-endian. The ones read here:
//! 'F' a format ("name:type field;type field;..."; a type is a primitive, a primitive array `float[3]`, or
//! another format, packed without alignment, `_padding` fields included), 'A' a subscription (uint8
//! multi_id, uint16 msg_id, the format's name) and 'D' data (uint16 msg_id, then the format's bytes). The
//! others (flag bits, info, parameters, logging, sync, dropouts) are skipped by their size. A last message
//! cut off by the end of the file is dropped, as pyulog does.
use super::{choose_topic, LogError, Reading, Readings};
use std::collections::HashMap;
use std::path::Path;

const MAGIC: &[u8] = b"ULog\x01\x12\x35";

/// The gyro fields a format may hold: (format name, time field, the three rate fields).
enum GyroLayout {
    /// `sensor_combined`: `gyro_rad[3]`.
    Combined { t: usize, g: usize },
    /// `sensor_gyro`: `x`, `y`, `z`.
    Separate { t: usize, g: [usize; 3] },
}

/// Byte size of a primitive type, or None for a nested format.
fn primitive(ty: &str) -> Option<usize> {
    Some(match ty {
        "int8_t" | "uint8_t" | "bool" | "char" => 1,
        "int16_t" | "uint16_t" => 2,
        "int32_t" | "uint32_t" | "float" => 4,
        "int64_t" | "uint64_t" | "double" => 8,
        _ => return None,
    })
}

/// "float[3]" -> ("float", 3); "uint64_t" -> ("uint64_t", 1).
fn array(ty: &str) -> Result<(&str, usize), String> {
    match ty.split_once('[') {
        None => Ok((ty, 1)),
        Some((base, n)) => {
            let n = n.strip_suffix(']').and_then(|n| n.parse().ok()).ok_or_else(|| format!("bad array type '{ty}'"))?;
            Ok((base, n))
        }
    }
}

/// The formats: name -> [(type, field name)].
type Formats = HashMap<String, Vec<(String, String)>>;

/// The most bytes one ULog message holds (its size is a uint16): no format a data message carries is larger.
const MAX_MESSAGE: usize = u16::MAX as usize;

/// `size + one * n`, refused past [`MAX_MESSAGE`] (a corrupt or hostile format may declare any count).
fn grow(size: usize, one: usize, n: usize, name: &str) -> Result<usize, String> {
    one.checked_mul(n)
        .and_then(|b| size.checked_add(b))
        .filter(|&s| s <= MAX_MESSAGE)
        .ok_or_else(|| format!("format '{name}' declares more than {MAX_MESSAGE} bytes, more than a ULog message holds"))
}

/// The byte size of format `name` (nested formats resolved; `depth` guards a cycle in a corrupt file).
fn size_of(formats: &Formats, name: &str, depth: usize) -> Result<usize, String> {
    sized(formats, name, depth, &mut HashMap::new())
}

/// [`size_of`] with the sizes resolved so far (`memo`), so a format nested many times is sized once: a
/// file of formats each holding thousands of the next costs its fields, not their product.
fn sized<'a>(formats: &'a Formats, name: &str, depth: usize, memo: &mut HashMap<&'a str, usize>) -> Result<usize, String> {
    if let Some(&s) = memo.get(name) {
        return Ok(s);
    }
    if depth > 16 {
        return Err(format!("format '{name}' nests too deep (a cycle?)"));
    }
    let (key, fields) = formats.get_key_value(name).ok_or_else(|| format!("no format '{name}'"))?;
    let mut size = 0;
    for (ty, _) in fields {
        let (base, n) = array(ty)?;
        let one = match primitive(base) {
            Some(s) => s,
            None => sized(formats, base, depth + 1, memo)?,
        };
        size = grow(size, one, n, name)?;
    }
    memo.insert(key.as_str(), size);
    Ok(size)
}

/// The bytes a data message of format `name` holds: its size without a trailing `_padding` field, which
/// the logger does not write (the specification's "_padding" rule; nested, the padding counts).
fn logged_size(formats: &Formats, name: &str) -> Result<usize, String> {
    let mut size = size_of(formats, name, 0)?;
    if let Some((ty, field)) = formats.get(name).and_then(|f| f.last()) {
        if field.starts_with("_padding") {
            let (base, n) = array(ty)?;
            size -= primitive(base).map_or_else(|| size_of(formats, base, 1), Ok)? * n;
        }
    }
    Ok(size)
}

/// The byte offset of each top-level field of format `name`, by name.
fn offsets(formats: &Formats, name: &str) -> Result<HashMap<String, (usize, String)>, String> {
    let mut out = HashMap::new();
    let (mut pos, mut memo) = (0, HashMap::new());
    for (ty, field) in formats.get(name).ok_or_else(|| format!("no format '{name}'"))? {
        let (base, n) = array(ty)?;
        let one = match primitive(base) {
            Some(s) => s,
            None => sized(formats, base, 1, &mut memo)?,
        };
        out.insert(field.clone(), (pos, ty.clone()));
        pos = grow(pos, one, n, name)?;
    }
    Ok(out)
}

/// The gyro fields of format `name`: `gyro_rad[3]` (sensor_combined), or `x, y, z` of `sensor_gyro` only
/// (a position or a velocity has x, y, z floats too: `vehicle_local_position`, `att_pos_mocap`).
fn gyro_layout(formats: &Formats, name: &str) -> Option<GyroLayout> {
    let o = offsets(formats, name).ok()?;
    let field = |f: &str, ty: &str| o.get(f).filter(|(_, t)| t == ty).map(|(p, _)| *p);
    let t = field("timestamp", "uint64_t")?;
    if let Some(g) = field("gyro_rad", "float[3]") {
        return Some(GyroLayout::Combined { t, g });
    }
    if name != "sensor_gyro" {
        return None;
    }
    Some(GyroLayout::Separate { t, g: [field("x", "float")?, field("y", "float")?, field("z", "float")?] })
}

fn u16_at(b: &[u8], p: usize) -> u16 {
    u16::from_le_bytes([b[p], b[p + 1]])
}

/// A subscription ('A'): its topic as shown (`sensor_gyro.1` for multi_id 1), its format, and, for a gyro
/// format, its layout, the bytes a message needs and the readings decoded so far (or the first message that
/// could not be).
struct Subscription {
    shown: String,
    format: String,
    gyro: Option<(GyroLayout, usize)>,
    readings: Result<Vec<Reading>, LogError>,
}

/// Reads until `buf` is full or the file ends; the bytes read.
fn read_full(r: &mut impl std::io::Read, buf: &mut [u8]) -> Result<usize, LogError> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(LogError::new(format!("cannot read: {e}"))),
        }
    }
    Ok(n)
}

/// One data message of a gyro format: its `timestamp` \[us\] and rates.
fn decode(m: &[u8], layout: &GyroLayout, need: usize, fmt: &str, k: usize) -> Result<Reading, LogError> {
    let (t, g) = match layout {
        GyroLayout::Combined { t, g } => (*t, [*g, g + 4, g + 8]),
        GyroLayout::Separate { t, g } => (*t, *g),
    };
    // the fields' own ends too: a format's padding rule must not let a field reach past the message
    let need = g.iter().map(|p| p + 4).chain([t + 8, need]).max().unwrap_or(need);
    if m.len() < need {
        return Err(LogError::at(k, format!("a {fmt} message of {} bytes, its format needs {need}", m.len())));
    }
    let f32_at = |p: usize| f32::from_le_bytes([m[p], m[p + 1], m[p + 2], m[p + 3]]) as f64;
    let t_us = u64::from_le_bytes(m[t..t + 8].try_into().expect("8 bytes"));
    Ok(Reading { t_ns: t_us as i128 * 1000, gyro: [f32_at(g[0]), f32_at(g[1]), f32_at(g[2])] })
}

/// The gyro readings of a ULog: `topic` ("sensor_combined", "sensor_gyro", "sensor_gyro.1" for its
/// instance 1), by default `sensor_combined`, else the only gyro topic. Streamed: one pass over the file,
/// holding one message at a time and the readings of the gyro topics that can be chosen (the named one,
/// or every gyro topic when none is named).
pub fn read(path: &Path, topic: Option<&str>, progress: bool) -> Result<Readings, LogError> {
    let file = crate::progress::Counted::file(path, progress).map_err(|e| LogError::new(format!("cannot read: {e}")))?;
    let mut r = std::io::BufReader::with_capacity(1 << 20, file);
    let mut head = [0u8; 16];
    if read_full(&mut r, &mut head)? < 16 || &head[..7] != MAGIC {
        return Err(LogError::new("not a ULog file (no ULog header)"));
    }
    let mut formats: Formats = HashMap::new();
    let mut subs: HashMap<u16, Subscription> = HashMap::new();
    let mut m = Vec::with_capacity(u16::MAX as usize);
    let mut n_msg = 0;
    loop {
        let mut h = [0u8; 3];
        if read_full(&mut r, &mut h)? < 3 {
            break;
        }
        let (size, ty) = (u16_at(&h, 0) as usize, h[2]);
        m.resize(size, 0);
        if read_full(&mut r, &mut m)? < size {
            break; // the last message, cut off by the end of the log
        }
        n_msg += 1;
        match ty {
            b'F' => {
                let text = std::str::from_utf8(&m).map_err(|_| LogError::at(n_msg, "a format definition is not text"))?;
                let (name, fields) = text
                    .split_once(':')
                    .ok_or_else(|| LogError::at(n_msg, format!("bad format definition '{}'", crate::error::cap(text, 80))))?;
                let fields = fields
                    .split(';')
                    .filter(|f| !f.is_empty())
                    .map(|f| f.split_once(' ').map(|(t, n)| (t.to_string(), n.to_string())))
                    .collect::<Option<Vec<_>>>()
                    .ok_or_else(|| LogError::at(n_msg, format!("bad field in format '{name}'")))?;
                formats.insert(name.to_string(), fields);
            }
            b'A' if size >= 3 => {
                let multi = m[0];
                let id = u16_at(&m, 1);
                let name = String::from_utf8_lossy(&m[3..]).to_string();
                let shown = if multi == 0 { name.clone() } else { format!("{name}.{multi}") };
                // the formats are all defined by now (the definitions section comes before the data)
                let gyro = match gyro_layout(&formats, &name) {
                    Some(l) if topic.is_none_or(|t| t == shown) => Some((l, logged_size(&formats, &name).map_err(LogError::new)?)),
                    _ => None,
                };
                subs.insert(id, Subscription { shown, format: name, gyro, readings: Ok(Vec::new()) });
            }
            b'D' if size >= 2 => {
                if let Some(s) = subs.get_mut(&u16_at(&m, 0)) {
                    if let (Some((layout, need)), Ok(v)) = (&s.gyro, &mut s.readings) {
                        match decode(&m[2..], layout, *need, &s.format, v.len() + 1) {
                            Ok(x) => v.push(x),
                            Err(e) => s.readings = Err(e),
                        }
                    }
                }
            }
            _ => {}
        }
    }
    r.get_ref().finish();
    let mut all: Vec<(String, String)> = subs.values().map(|s| (s.shown.clone(), s.format.clone())).collect();
    all.sort();
    let gyro: Vec<(String, String)> = all.iter().filter(|(_, f)| gyro_layout(&formats, f).is_some()).cloned().collect();
    let wanted = topic.or_else(|| gyro.iter().any(|(t, _)| t == "sensor_combined").then_some("sensor_combined"));
    let chosen = choose_topic(wanted, &gyro, &all, "gyro (sensor_combined, sensor_gyro)", "--topic")?;
    let s = subs.into_values().find(|s| s.shown == chosen).expect("chosen from the list");
    let fields: [&'static str; 4] = match s.gyro {
        Some((GyroLayout::Combined { .. }, _)) => ["timestamp", "gyro_rad[0]", "gyro_rad[1]", "gyro_rad[2]"],
        _ => ["timestamp", "x", "y", "z"],
    };
    Ok(Readings {
        source: format!("{} (PX4 ULog, topic {chosen})", path.display()),
        topic: chosen.to_string(),
        fields,
        readings: s.readings?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sizes and offsets of nested formats, padding included, as the specification's example lays them out.
    #[test]
    fn nested_formats_are_sized_and_offsets_found() {
        let mut f: Formats = HashMap::new();
        f.insert("inner".into(), vec![("float[2]".into(), "v".into()), ("uint8_t[3]".into(), "_padding0".into())]);
        f.insert(
            "outer".into(),
            vec![("uint64_t".into(), "timestamp".into()), ("inner[2]".into(), "pair".into()), ("float[3]".into(), "gyro_rad".into())],
        );
        assert_eq!(size_of(&f, "inner", 0).unwrap(), 11);
        assert_eq!(size_of(&f, "outer", 0).unwrap(), 8 + 22 + 12);
        // a trailing padding is not logged; nested (inside "pair") it is
        assert_eq!(logged_size(&f, "inner").unwrap(), 8);
        assert_eq!(logged_size(&f, "outer").unwrap(), 8 + 22 + 12);
        assert_eq!(offsets(&f, "outer").unwrap()["gyro_rad"].0, 30);
        assert!(matches!(gyro_layout(&f, "outer"), Some(GyroLayout::Combined { t: 0, g: 30 })));
        f.insert("loop".into(), vec![("loop".into(), "x".into())]);
        assert!(size_of(&f, "loop", 0).unwrap_err().contains("cycle"));
    }

    /// A format that declares more bytes than a message holds (an array of 2^64 - 16 before the gyro, whose
    /// offset would wrap) is refused by name; formats nested thousands wide, six deep, are sized at once.
    #[test]
    fn hostile_formats_are_refused_or_sized_quickly() {
        let mut f: Formats = HashMap::new();
        f.insert(
            "sensor_combined".into(),
            vec![
                ("uint8_t[18446744073709551600]".into(), "pad".into()),
                ("uint64_t".into(), "timestamp".into()),
                ("float[3]".into(), "gyro_rad".into()),
            ],
        );
        assert!(size_of(&f, "sensor_combined", 0).unwrap_err().contains("more than 65535 bytes"));
        assert!(gyro_layout(&f, "sensor_combined").is_none());
        let mut wide: Formats = HashMap::new();
        wide.insert("l0".into(), vec![("uint8_t[0]".into(), "x".into())]);
        for d in 1..=6 {
            wide.insert(format!("l{d}"), (0..2000).map(|i| (format!("l{}", d - 1), format!("f{i}"))).collect());
        }
        // 2000^6 resolutions without the memo: this test would not end
        assert_eq!(size_of(&wide, "l6", 0).unwrap(), 0);
        // a field past a short message's end is an error, not an index out of range
        let layout = GyroLayout::Combined { t: 0, g: 8 };
        assert!(decode(&[0u8; 12], &layout, 4, "sensor_combined", 1).is_err());
    }
}
