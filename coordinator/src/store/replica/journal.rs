//! The replica's journal: append-only segment files of records, each record every row a
//! run of commits changed, as the rows stood after the last of them (row images, not
//! statements, so that replaying needs no code of the build that wrote them).
//!
//! A segment is `journal-SEQ.log`, SEQ (20 digits) the sequence number of its first
//! record; it starts with [`MAGIC`] and holds records one after another:
//! `u32 length | u32 CRC-32 of the body | body`, little-endian. A body is `u64 seq`, then
//! its tables: `str name | u16 columns | str column… | u32 rows | (i64 rowid, value…)… |
//! u32 deletions | i64 rowid…`. A value is a tag (0 null, 1 integer, 2 real, 3 text,
//! 4 blob) and its bytes. One process appends to a segment and fsyncs after each record,
//! so only a segment's last record can be torn by a crash: a reader stops there.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// The first bytes of every segment.
pub const MAGIC: &[u8; 8] = b"GBREPL01";

/// One column's value, as SQLite stores it.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// NULL.
    Null,
    /// An integer.
    Integer(i64),
    /// A real (its bits are kept).
    Real(f64),
    /// Text.
    Text(String),
    /// A blob.
    Blob(Vec<u8>),
}

/// The changed rows of one table.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TableChanges {
    /// The table.
    pub name: String,
    /// Its columns, in the order of each row's values.
    pub columns: Vec<String>,
    /// Rows as they now stand: rowid and values.
    pub rows: Vec<(i64, Vec<Value>)>,
    /// Rowids no longer there.
    pub deleted: Vec<i64>,
}

/// One record: the changes of the commits since the one before.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Record {
    /// Its sequence number (one more than the record before it).
    pub seq: u64,
    /// The tables it changes.
    pub tables: Vec<TableChanges>,
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

impl Record {
    /// The record as it is appended: length, checksum, body.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::new();
        Self::encode_into(self.seq, &self.tables, &mut out);
        out
    }

    /// Appends the encoding of the record `seq` of `tables` to `out` (several records
    /// go out in one write).
    pub fn encode_into(seq: u64, tables: &[TableChanges], out: &mut Vec<u8>) {
        let start = out.len();
        out.extend_from_slice(&[0; 8]);
        let body = out;
        body.extend_from_slice(&seq.to_le_bytes());
        body.extend_from_slice(&(tables.len() as u32).to_le_bytes());
        for t in tables {
            put_str(body, &t.name);
            body.extend_from_slice(&(t.columns.len() as u16).to_le_bytes());
            for c in &t.columns {
                put_str(body, c);
            }
            body.extend_from_slice(&(t.rows.len() as u32).to_le_bytes());
            for (rowid, values) in &t.rows {
                body.extend_from_slice(&rowid.to_le_bytes());
                for v in values {
                    match v {
                        Value::Null => body.push(0),
                        Value::Integer(i) => {
                            body.push(1);
                            body.extend_from_slice(&i.to_le_bytes());
                        }
                        Value::Real(r) => {
                            body.push(2);
                            body.extend_from_slice(&r.to_bits().to_le_bytes());
                        }
                        Value::Text(s) => {
                            body.push(3);
                            put_str(body, s);
                        }
                        Value::Blob(b) => {
                            body.push(4);
                            body.extend_from_slice(&(b.len() as u32).to_le_bytes());
                            body.extend_from_slice(b);
                        }
                    }
                }
            }
            body.extend_from_slice(&(t.deleted.len() as u32).to_le_bytes());
            for rowid in &t.deleted {
                body.extend_from_slice(&rowid.to_le_bytes());
            }
        }
        let len = body.len() - start - 8;
        let crc = crc32fast::hash(&body[start + 8..]);
        body[start..start + 4].copy_from_slice(&(len as u32).to_le_bytes());
        body[start + 4..start + 8].copy_from_slice(&crc.to_le_bytes());
    }

    /// Decodes a body whose checksum was checked; `None` if it does not parse.
    fn decode(body: &[u8]) -> Option<Self> {
        let mut r = Cursor { bytes: body, at: 0 };
        let seq = r.u64()?;
        let mut tables = Vec::new();
        for _ in 0..r.u32()? {
            let name = r.str()?;
            let ncols = r.u16()? as usize;
            let columns = (0..ncols).map(|_| r.str()).collect::<Option<Vec<_>>>()?;
            let mut rows = Vec::new();
            for _ in 0..r.u32()? {
                let rowid = r.u64()? as i64;
                let mut values = Vec::with_capacity(ncols);
                for _ in 0..ncols {
                    values.push(match r.take(1)?[0] {
                        0 => Value::Null,
                        1 => Value::Integer(r.u64()? as i64),
                        2 => Value::Real(f64::from_bits(r.u64()?)),
                        3 => Value::Text(r.str()?),
                        4 => {
                            let n = r.u32()? as usize;
                            Value::Blob(r.take(n)?.to_vec())
                        }
                        _ => return None,
                    });
                }
                rows.push((rowid, values));
            }
            let deleted = (0..r.u32()?)
                .map(|_| r.u64().map(|v| v as i64))
                .collect::<Option<Vec<_>>>()?;
            tables.push(TableChanges {
                name,
                columns,
                rows,
                deleted,
            });
        }
        (r.at == body.len()).then_some(Self { seq, tables })
    }
}

struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Cursor<'_> {
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        let end = self.at.checked_add(n)?;
        let s = self.bytes.get(self.at..end)?;
        self.at = end;
        Some(s)
    }
    fn u16(&mut self) -> Option<u16> {
        Some(u16::from_le_bytes(self.take(2)?.try_into().ok()?))
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
    fn str(&mut self) -> Option<String> {
        let n = self.u32()? as usize;
        String::from_utf8(self.take(n)?.to_vec()).ok()
    }
}

/// The file name of the segment whose first record is `seq`.
pub fn segment_name(seq: u64) -> String {
    format!("journal-{seq:020}.log")
}

/// The sequence number a segment's or a snapshot's file name carries.
pub fn seq_of(name: &str, prefix: &str, suffix: &str) -> Option<u64> {
    let digits = name.strip_prefix(prefix)?.strip_suffix(suffix)?;
    (digits.len() == 20 && digits.bytes().all(|b| b.is_ascii_digit()))
        .then(|| digits.parse().ok())
        .flatten()
}

/// A segment's records as read: every whole record, and where reading stopped if it
/// stopped before the end (a torn or damaged record at that byte).
#[derive(Debug)]
pub struct SegmentRead {
    /// The records, in order.
    pub records: Vec<Record>,
    /// The byte at which an incomplete or damaged record begins, if one does.
    pub torn_at: Option<u64>,
}

/// Reads a segment file.
pub fn read_segment(path: &Path) -> std::io::Result<SegmentRead> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)?.read_to_end(&mut bytes)?;
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Ok(SegmentRead {
            records: Vec::new(),
            torn_at: Some(0),
        });
    }
    let mut at = MAGIC.len();
    let mut records = Vec::new();
    while at < bytes.len() {
        let record = bytes.get(at..at + 8).and_then(|head| {
            let len = u32::from_le_bytes(head[..4].try_into().ok()?) as usize;
            let crc = u32::from_le_bytes(head[4..].try_into().ok()?);
            let body = bytes.get(at + 8..at + 8 + len)?;
            (crc32fast::hash(body) == crc)
                .then(|| Record::decode(body))
                .flatten()
                .map(|r| (r, 8 + len))
        });
        match record {
            Some((r, n)) => {
                records.push(r);
                at += n;
            }
            None => {
                return Ok(SegmentRead {
                    records,
                    torn_at: Some(at as u64),
                })
            }
        }
    }
    Ok(SegmentRead {
        records,
        torn_at: None,
    })
}

/// The open segment a replica appends to.
#[derive(Debug)]
pub struct Segment {
    file: std::fs::File,
    path: PathBuf,
    bytes: u64,
}

impl Segment {
    /// Creates the segment whose first record will be `seq` in `dir`, durable (the file and
    /// the folder's entry fsynced) before it is returned.
    pub fn create(dir: &Path, seq: u64) -> std::io::Result<Self> {
        let path = dir.join(segment_name(seq));
        let mut file = std::fs::OpenOptions::new()
            .create_new(true)
            .append(true)
            .open(&path)?;
        file.write_all(MAGIC)?;
        file.sync_all()?;
        super::files::sync_dir(dir)?;
        Ok(Self {
            file,
            path,
            bytes: MAGIC.len() as u64,
        })
    }

    /// Appends one encoded record and fsyncs it.
    pub fn append(&mut self, encoded: &[u8]) -> std::io::Result<()> {
        self.file.write_all(encoded)?;
        self.file.sync_data()?;
        self.bytes += encoded.len() as u64;
        Ok(())
    }

    /// Its size so far.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Its path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(seq: u64) -> Record {
        Record {
            seq,
            tables: vec![TableChanges {
                name: "jobs".into(),
                columns: vec!["id".into(), "x".into(), "s".into(), "b".into(), "n".into()],
                rows: vec![(
                    7,
                    vec![
                        Value::Integer(7),
                        Value::Real(-0.0),
                        Value::Text("é".into()),
                        Value::Blob(vec![0, 255]),
                        Value::Null,
                    ],
                )],
                deleted: vec![3, 9],
            }],
        }
    }

    #[test]
    fn records_read_back_as_written_and_a_torn_tail_is_named() {
        let dir = std::env::temp_dir().join(format!("gb-journal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut seg = Segment::create(&dir, 5).unwrap();
        seg.append(&record(5).encode()).unwrap();
        seg.append(&record(6).encode()).unwrap();
        let whole = seg.bytes();
        let torn = record(7).encode();
        seg.append(&torn[..torn.len() - 3]).unwrap();
        let read = read_segment(seg.path()).unwrap();
        assert_eq!(read.records, vec![record(5), record(6)]);
        assert_eq!(read.torn_at, Some(whole));
        // A flipped byte inside a record is caught by its checksum.
        let mut bytes = std::fs::read(seg.path()).unwrap();
        bytes[MAGIC.len() + 20] ^= 1;
        std::fs::write(seg.path(), &bytes).unwrap();
        let read = read_segment(seg.path()).unwrap();
        assert!(read.records.is_empty());
        assert_eq!(read.torn_at, Some(MAGIC.len() as u64));
        assert_eq!(seq_of(&segment_name(42), "journal-", ".log"), Some(42));
        assert_eq!(seq_of("journal-42.log", "journal-", ".log"), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
