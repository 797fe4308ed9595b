//! ROS 1 bags (ROS wiki, "Bags/Format/2.0"), read in one pass with one chunk in memory at a time.
//!
//! The file: the line `#ROSBAG V2.0`, then records, each a uint32 header length, the header (fields, each a
//! uint32 length and `name=value`, the value binary), a uint32 data length and the data; little-endian. The
//! header field `op` gives the record's kind: 0x03 the bag header (`index_pos`: where the index starts),
//! 0x05 a chunk (`compression`: none, bz2 or lz4, `size`: its records' uncompressed length; its data: more
//! records, compressed), 0x07 a connection (`conn`, `topic`; its data: the connection header with `type`),
//! 0x02 a message (`conn`, `time`: the record time, uint32 secs and nsecs; its data: the serialized
//! message), 0x04 and 0x06 index records (skipped). The connections are read from the index first (so the
//! topic is chosen before the messages are decoded), then the chunks in file order.
//!
//! Why our own reader: the `rosbag` crate maps the whole file into memory, so a 1 GB bag stayed resident
//! while it was read (BENCHMARKS.md, "Reading bags and flight logs"); the format is short and fully
//! specified. Decompression: the `bzip2` and `lz4` crates (lz4 frames, as ROS writes them).
use super::LogError;
use crate::progress::Counted;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
const OP_MESSAGE: u8 = 0x02;
const OP_BAG_HEADER: u8 = 0x03;
const OP_CHUNK: u8 = 0x05;
const OP_CONNECTION: u8 = 0x07;

/// A record's header (its `name=value` fields, [`fields`]) and its data.
struct Record {
    header: Vec<u8>,
    data: Vec<u8>,
}

/// A record header's fields, (name, value).
type Fields<'a> = Vec<(&'a [u8], &'a [u8])>;

/// The `name=value` fields of a record header.
fn fields(header: &[u8]) -> Result<Fields<'_>, String> {
    let mut out = Vec::new();
    let mut p = 0;
    while p < header.len() {
        let n =
            header.get(p..p + 4).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize).ok_or("a header field cut short")?;
        let f = header.get(p + 4..(p + 4).saturating_add(n)).ok_or("a header field longer than its header")?;
        let eq = f.iter().position(|&c| c == b'=').ok_or("a header field without '='")?;
        out.push((&f[..eq], &f[eq + 1..]));
        p += 4 + n;
    }
    Ok(out)
}

/// Field `name` of parsed header fields.
fn field<'a>(fields: &[(&'a [u8], &'a [u8])], name: &str) -> Result<&'a [u8], String> {
    fields.iter().find(|(n, _)| *n == name.as_bytes()).map(|f| f.1).ok_or_else(|| format!("a record without its {name} field"))
}

/// Field `name` as a little-endian integer of `width` bytes (1, 4 or 8), as the format gives each field.
fn int(fields: &[(&[u8], &[u8])], name: &str, width: usize) -> Result<u64, String> {
    let v = field(fields, name)?;
    match (v.len() == width, width) {
        (true, 1) => Ok(v[0] as u64),
        (true, 4) => Ok(u32::from_le_bytes(v.try_into().expect("4 bytes")) as u64),
        (true, 8) => Ok(u64::from_le_bytes(v.try_into().expect("8 bytes"))),
        _ => Err(format!("field {name} is {} bytes, not {width}", v.len())),
    }
}

/// Field `name` as text.
fn text(fields: &[(&[u8], &[u8])], name: &str) -> Result<String, String> {
    Ok(String::from_utf8_lossy(field(fields, name)?).into_owned())
}

/// The next record of `r`, or `None` at the end; a record cut short is an error.
fn next_record(r: &mut impl Read) -> Result<Option<Record>, String> {
    let mut len = [0u8; 4];
    match r.read(&mut len[..1]) {
        Ok(0) => return Ok(None),
        Ok(_) => {}
        Err(e) => return Err(format!("cannot read: {e}")),
    }
    let cut = |e: std::io::Error| format!("the bag ends inside a record ({e}): a truncated bag");
    r.read_exact(&mut len[1..]).map_err(cut)?;
    // read as it arrives, not allocated from the declared length: a corrupt length ends at the file's end
    let h = u32::from_le_bytes(len) as usize;
    let mut header = Vec::new();
    Read::by_ref(r).take(h as u64).read_to_end(&mut header).map_err(cut)?;
    if header.len() < h {
        return Err("the bag ends inside a record header: a truncated bag".into());
    }
    r.read_exact(&mut len).map_err(cut)?;
    let n = u32::from_le_bytes(len) as usize;
    let mut data = Vec::new();
    Read::by_ref(r).take(n as u64).read_to_end(&mut data).map_err(cut)?;
    if data.len() < n {
        return Err("the bag ends inside a record: a truncated bag".into());
    }
    Ok(Some(Record { header, data }))
}

/// A record's header and data, borrowed from its chunk.
type Borrowed<'a> = (&'a [u8], &'a [u8]);

/// The next record of a chunk's records `buf` (header, data), borrowed, or `None` at its end.
fn next_in<'a>(buf: &mut &'a [u8]) -> Result<Option<Borrowed<'a>>, String> {
    if buf.is_empty() {
        return Ok(None);
    }
    let mut take = |n: usize| -> Result<&'a [u8], String> {
        if buf.len() < n {
            return Err("a record cut short".into());
        }
        let (a, b) = buf.split_at(n);
        *buf = b;
        Ok(a)
    };
    let len = |b: &[u8]| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize;
    let h = len(take(4)?);
    let header = take(h)?;
    let d = len(take(4)?);
    Ok(Some((header, take(d)?)))
}

/// An open bag: its connections (id, topic, type) from the index, and where its chunks start and end.
pub struct Bag {
    path: std::path::PathBuf,
    progress: bool,
    connections: Vec<(u32, String, String)>,
    data_start: u64,
    index_pos: u64,
}

impl Bag {
    /// The bag's header and index; `progress`: a bar (or plain lines) over the file's bytes while a large
    /// bag's messages are read ([`Bag::messages`]).
    pub fn open(path: &Path, progress: bool) -> Result<Bag, LogError> {
        let err = |m: String| LogError::new(m);
        let f = std::fs::File::open(path).map_err(|e| err(format!("cannot read: {e}")))?;
        let len = f.metadata().map_err(|e| err(format!("cannot read: {e}")))?.len();
        let mut file = BufReader::with_capacity(1 << 20, f);
        let mut magic = [0u8; 13];
        file.read_exact(&mut magic).map_err(|_| err("not a ROS 1 bag (no #ROSBAG V2.0 line)".into()))?;
        if magic != MAGIC {
            return Err(err("not a ROS 1 bag (no #ROSBAG V2.0 line)".into()));
        }
        let header = next_record(&mut file).map_err(err)?.ok_or_else(|| err("the bag has no header record: a truncated bag".into()))?;
        let hf = fields(&header.header).map_err(err)?;
        if int(&hf, "op", 1).map_err(err)? != OP_BAG_HEADER as u64 {
            return Err(err("the bag's first record is not its header".into()));
        }
        let index_pos = int(&hf, "index_pos", 8).map_err(err)?;
        if index_pos == 0 {
            return Err(err("the bag has no index (recording was not closed?); `rosbag reindex` writes one".into()));
        }
        if index_pos >= len {
            return Err(err(format!("the bag's index starts at byte {index_pos}, but the file has {len} bytes: a truncated bag")));
        }
        let data_start = file.stream_position().map_err(|e| err(format!("cannot read: {e}")))?;
        file.seek(SeekFrom::Start(index_pos)).map_err(|e| err(format!("cannot read: {e}")))?;
        let mut connections = Vec::new();
        while let Some(r) = next_record(&mut file).map_err(|m| err(format!("the bag's index: {m}")))? {
            let f = fields(&r.header).map_err(err)?;
            if int(&f, "op", 1).map_err(err)? == OP_CONNECTION as u64 {
                // the connection header (its data) holds the message type
                let ty = text(&fields(&r.data).map_err(err)?, "type").map_err(err)?;
                connections.push((int(&f, "conn", 4).map_err(err)? as u32, text(&f, "topic").map_err(err)?, ty));
            }
        }
        Ok(Bag { path: path.to_path_buf(), progress, connections, data_start, index_pos })
    }

    /// Each (topic, type) once, in the order first seen (a topic may have several connections).
    pub fn topics(&self) -> Vec<(String, String)> {
        let mut all: Vec<(String, String)> = Vec::new();
        for (_, t, ty) in &self.connections {
            if !all.iter().any(|(a, b)| a == t && b == ty) {
                all.push((t.clone(), ty.clone()));
            }
        }
        all
    }

    /// The connection ids of `topic`.
    pub fn connections_of(&self, topic: &str) -> Vec<u32> {
        self.connections.iter().filter(|(_, t, _)| t == topic).map(|c| c.0).collect()
    }

    /// Every message in file order: `f(connection, record time [ns], data)`, one chunk decompressed at a time.
    pub fn messages(&self, mut f: impl FnMut(u32, i128, &[u8]) -> Result<(), LogError>) -> Result<(), LogError> {
        let err = |m: String| LogError::new(m);
        let mut file = Counted::file(&self.path, self.progress).map_err(|e| err(format!("cannot read: {e}")))?;
        file.seek(SeekFrom::Start(self.data_start)).map_err(|e| err(format!("cannot read: {e}")))?;
        let mut file = BufReader::with_capacity(1 << 20, file);
        let mut reader = (&mut file).take(self.index_pos - self.data_start);
        let mut chunk = 0usize;
        let mut records = Vec::new();
        while let Some(r) = next_record(&mut reader).map_err(err)? {
            let hf = fields(&r.header).map_err(err)?;
            if int(&hf, "op", 1).map_err(err)? != OP_CHUNK as u64 {
                continue;
            }
            chunk += 1;
            let at = |m: String| LogError::new(format!("chunk {chunk}: {m}"));
            let size = int(&hf, "size", 4).map_err(at)? as usize;
            super::ros::check_chunk_size(size as u64, r.data.len() as u64).map_err(at)?;
            records.clear();
            records.reserve(size);
            // decompressed no further than one byte past the declared size: a chunk that inflates beyond
            // it is refused below without being held
            let most = size as u64 + 1;
            match text(&hf, "compression").map_err(at)?.as_str() {
                "none" => records.extend_from_slice(&r.data),
                "bz2" => {
                    bzip2::read::BzDecoder::new(&r.data[..])
                        .take(most)
                        .read_to_end(&mut records)
                        .map_err(|e| at(format!("bz2: {e} (a corrupted chunk?)")))?;
                }
                "lz4" => {
                    lz4::Decoder::new(&r.data[..])
                        .and_then(|d| d.take(most).read_to_end(&mut records))
                        .map_err(|e| at(format!("lz4: {e} (a corrupted chunk?)")))?;
                }
                other => return Err(at(format!("compression '{other}' is not read (none, bz2, lz4)"))),
            }
            if records.len() != size {
                return Err(at(format!("{} bytes after decompression, its header says {size} (a corrupted chunk?)", records.len())));
            }
            let mut inner = &records[..];
            while let Some((header, data)) = next_in(&mut inner).map_err(|e| at(format!("{e} (a corrupted chunk?)")))? {
                let fs = fields(header).map_err(at)?;
                if int(&fs, "op", 1).map_err(at)? == OP_MESSAGE as u64 {
                    let t = int(&fs, "time", 8).map_err(at)?;
                    // uint32 secs, then uint32 nsecs
                    let ns = (t & 0xffff_ffff) as i128 * 1_000_000_000 + (t >> 32) as i128;
                    f(int(&fs, "conn", 4).map_err(at)? as u32, ns, data)?;
                }
            }
        }
        file.get_ref().finish();
        Ok(())
    }
}
