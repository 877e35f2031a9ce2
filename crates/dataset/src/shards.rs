//! Shard files: `.npy` arrays of float32 `[S, N, 3]` (little-endian, C order,
//! NumPy format 1.0), readable with `numpy.load`. Written atomically and
//! byte-deterministically (fixed header layout).
//!
//! [`CloudBatchWriter`] streams clouds to a temporary file beside the target
//! and fills in the header (whose shape needs `S`) at the end, so a shard of
//! any size costs one cloud of memory. The header is padded to the length the
//! largest possible `S` would need (128 bytes for any realistic `N`), which
//! leaves room for the real `S` without moving the data.
//!
//! [`CloudBatchWriter::finish`] returns the file's size and CRC-32 ([`FileDigest`]), which
//! the shard record keeps so that a resumed build can tell a complete shard from one cut
//! short or damaged after it was written ([`FileDigest::of_file`]).

use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use cloud::io::TempFileBeside;
use nalgebra::Point3;

use crate::error::{DatasetError, Result};

/// The directory of a dataset, under its root, that holds the shard files.
pub const SHARDS_DIR: &str = "shards";

/// `<dataset>/shards`: where a dataset rooted at `dataset` keeps its shard arrays and
/// records.
pub fn shards_dir(dataset: &Path) -> PathBuf {
    dataset.join(SHARDS_DIR)
}

/// Which half of a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Half {
    /// The back-projected partial view.
    Partial,
    /// The FPS-sampled complete model.
    Complete,
}

impl Half {
    /// Both halves, in the order a shard's files are written and listed.
    pub const ALL: [Half; 2] = [Half::Partial, Half::Complete];

    /// `partial` or `complete`, as in the file names.
    pub fn name(self) -> &'static str {
        match self {
            Half::Partial => "partial",
            Half::Complete => "complete",
        }
    }
}

/// `<shard>-<half>.npy`: the file name of one half's array of shard `shard`.
pub fn shard_array_name(shard: &str, half: Half) -> String {
    format!("{shard}-{}.npy", half.name())
}

/// `shards_dir/<shard>-<half>.npy` ([`shards_dir`], [`shard_array_name`]).
pub fn shard_array_path(shards_dir: &Path, shard: &str, half: Half) -> PathBuf {
    shards_dir.join(shard_array_name(shard, half))
}

/// Writes `clouds` (each `n` points) as a float32 `[clouds.len(), n, 3]` array.
/// Errors when the clouds differ in length.
pub fn write_cloud_batch_npy(path: &Path, clouds: &[&[Point3<f32>]]) -> Result<()> {
    let n = clouds.first().map_or(0, |c| c.len());
    let mut writer = CloudBatchWriter::create(path, n)?;
    for cloud in clouds {
        writer.push(cloud)?;
    }
    writer.finish().map(|_| ())
}

/// Size and CRC-32 (IEEE, as zlib and `cksum -a crc32b`) of a written file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileDigest {
    /// File size, bytes.
    pub bytes: u64,
    /// CRC-32 of the whole file.
    pub crc32: u32,
}

impl FileDigest {
    /// Reads `path` whole and digests it.
    pub fn of_file(path: &Path) -> Result<FileDigest> {
        let mut file = File::open(path).map_err(|e| DatasetError::io(path, e))?;
        let mut hasher = crc32fast::Hasher::new();
        let mut buffer = vec![0u8; 1 << 16];
        let mut bytes = 0u64;
        loop {
            let n = file
                .read(&mut buffer)
                .map_err(|e| DatasetError::io(path, e))?;
            if n == 0 {
                break;
            }
            hasher.update(&buffer[..n]);
            bytes += n as u64;
        }
        Ok(FileDigest {
            bytes,
            crc32: hasher.finalize(),
        })
    }
}

/// `.npy` magic, version, header length and header for `[count, points, 3]`,
/// padded with spaces to `padded_len` bytes in all (a multiple of 64).
fn npy_prefix(count: u64, points: usize, padded_len: usize) -> Vec<u8> {
    let mut header =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({count}, {points}, 3), }}");
    // Magic (6) + version (2) + header length (2) + header + '\n'.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat(padded_len.saturating_sub(unpadded)));
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out
}

/// Streams `[S, points, 3]` float32 clouds into `path`; nothing appears at
/// `path` until [`CloudBatchWriter::finish`] renames the complete file there
/// (dropping the writer unfinished removes the temporary file).
pub struct CloudBatchWriter {
    path: PathBuf,
    points: usize,
    count: u64,
    prefix_len: usize,
    out: BufWriter<File>,
    temp: TempFileBeside,
    /// CRC of the data after the header, which is only known at the end.
    data_crc: crc32fast::Hasher,
}

impl CloudBatchWriter {
    /// Starts a shard of clouds of `points` points each.
    pub fn create(path: &Path, points: usize) -> Result<Self> {
        // Named after this process, so a later run can remove it if this one is killed.
        let (file, temp) = TempFileBeside::create(path).map_err(|e| DatasetError::io(path, e))?;
        // The longest header any count could need, rounded up to 64 as NumPy
        // pads; the real one is padded to the same length.
        let longest = npy_prefix(u64::MAX, points, 0).len();
        let prefix_len = longest.next_multiple_of(64);
        if prefix_len > 10 + u16::MAX as usize {
            return Err(DatasetError::invalid("points", "npy header too long"));
        }
        let mut out = BufWriter::new(file);
        out.write_all(&vec![b' '; prefix_len])
            .map_err(|e| DatasetError::io(path, e))?;
        Ok(CloudBatchWriter {
            path: path.to_path_buf(),
            points,
            count: 0,
            prefix_len,
            out,
            temp,
            data_crc: crc32fast::Hasher::new(),
        })
    }

    /// Appends one cloud; errors when it has a different number of points.
    pub fn push(&mut self, cloud: &[Point3<f32>]) -> Result<()> {
        if cloud.len() != self.points {
            return Err(DatasetError::invalid(
                "clouds",
                format!(
                    "cloud {} has {} points, the shard holds clouds of {}",
                    self.count,
                    cloud.len(),
                    self.points
                ),
            ));
        }
        let mut bytes = Vec::with_capacity(cloud.len() * 12);
        for p in cloud {
            for c in p.coords.iter() {
                bytes.extend_from_slice(&c.to_le_bytes());
            }
        }
        self.out
            .write_all(&bytes)
            .map_err(|e| DatasetError::io(&self.path, e))?;
        self.data_crc.update(&bytes);
        self.count += 1;
        Ok(())
    }

    /// The file this writer creates.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Clouds pushed so far.
    pub fn len(&self) -> u64 {
        self.count
    }

    /// Whether no cloud has been pushed.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Writes the header, syncs, and renames the file into place; returns its digest.
    pub fn finish(self) -> Result<FileDigest> {
        let path = self.path;
        let io = |e: std::io::Error| DatasetError::io(&path, e);
        let mut file = self.out.into_inner().map_err(|e| io(e.into_error()))?;
        let prefix = npy_prefix(self.count, self.points, self.prefix_len);
        file.seek(SeekFrom::Start(0)).map_err(io)?;
        file.write_all(&prefix).map_err(io)?;
        file.sync_all().map_err(io)?;
        drop(file);
        self.temp.persist(&path).map_err(io)?;
        let mut crc = crc32fast::Hasher::new();
        crc.update(&prefix);
        crc.combine(&self.data_crc);
        Ok(FileDigest {
            bytes: prefix.len() as u64 + self.count * self.points as u64 * 12,
            crc32: crc.finalize(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streamed_header_has_numpy_padding() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.npy");
        let cloud = [Point3::new(1.0f32, -2.0, 0.5), Point3::new(0.0, 0.25, 3.0)];
        write_cloud_batch_npy(&path, &[&cloud, &cloud, &cloud]).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        // The minimal NumPy padding for this header is 128 bytes too.
        let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!(10 + header_len, 128);
        let header = std::str::from_utf8(&bytes[10..128]).unwrap();
        assert!(
            header.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (3, 2, 3), }")
        );
        assert!(header.ends_with(" \n"));
        assert_eq!(bytes.len(), 128 + 3 * 2 * 3 * 4);
        assert_eq!(&bytes[128..132], &1.0f32.to_le_bytes());
        assert_eq!(&bytes[132..136], &(-2.0f32).to_le_bytes());
        // The streamed digest is the file's own (header written last included).
        let mut again = CloudBatchWriter::create(&dir.path().join("c.npy"), 2).unwrap();
        for _ in 0..3 {
            again.push(&cloud).unwrap();
        }
        let digest = again.finish().unwrap();
        assert_eq!(digest, FileDigest::of_file(&path).unwrap());
        assert_eq!(digest.bytes, bytes.len() as u64);
        assert_eq!(digest.crc32, crc32fast::hash(&bytes));
        std::fs::remove_file(dir.path().join("c.npy")).unwrap();
        // Mismatched clouds are refused and leave no file.
        let bad = dir.path().join("b.npy");
        assert_err!(
            write_cloud_batch_npy(&bad, &[&cloud, &cloud[..1]]),
            crate::DatasetError::InvalidParameter { .. }
        );
        assert!(!bad.exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}

/// The layout of a float32 `[S, N, 3]` shard, from its header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CloudBatchHeader {
    /// Byte offset of the first value.
    pub data_start: u64,
    /// `S`: clouds in the shard.
    pub rows: usize,
    /// `N`: points per cloud.
    pub points: usize,
}

/// Opens a shard and checks its NumPy 1.0/2.0/3.0 header: float32 `[S, N, 3]`, C order, and
/// a file long enough for its shape. Errors name the file and the header field.
pub fn open_cloud_batch_npy(path: &Path) -> Result<(File, CloudBatchHeader)> {
    let mut file = File::open(path).map_err(|e| DatasetError::io(path, e))?;
    let len = file
        .metadata()
        .map_err(|e| DatasetError::io(path, e))?
        .len();
    let bad = |field: &str, expected: &str, found: String| {
        DatasetError::bad_field(path, field, expected, found)
    };
    let mut pre = [0u8; 12];
    file.read_exact(&mut pre[..10])
        .map_err(|_| bad("magic", "an NPY file (\\x93NUMPY)", format!("{len} bytes")))?;
    if &pre[..6] != b"\x93NUMPY" {
        return Err(bad(
            "magic",
            "\\x93NUMPY",
            format!("{:?}", String::from_utf8_lossy(&pre[..6])),
        ));
    }
    let (header_len, header_at) = match pre[6] {
        1 => (u16::from_le_bytes([pre[8], pre[9]]) as u64, 10u64),
        2 | 3 => {
            file.read_exact(&mut pre[10..12])
                .map_err(|e| DatasetError::io(path, e))?;
            (
                u32::from_le_bytes([pre[8], pre[9], pre[10], pre[11]]) as u64,
                12u64,
            )
        }
        v => return Err(bad("version", "NPY format 1, 2 or 3", v.to_string())),
    };
    if header_at + header_len > len {
        return Err(bad(
            "header",
            &format!("{header_len} header bytes"),
            format!("a {len}-byte file"),
        ));
    }
    let mut header = vec![0u8; header_len as usize];
    file.read_exact(&mut header)
        .map_err(|e| DatasetError::io(path, e))?;
    let header = String::from_utf8_lossy(&header).into_owned();
    let compact: String = header.chars().filter(|c| !c.is_whitespace()).collect();
    if !(compact.contains("'descr':'<f4'") || compact.contains("\"descr\":\"<f4\"")) {
        return Err(bad(
            "descr",
            "'<f4' (little-endian float32)",
            short(header.trim()),
        ));
    }
    if !compact.contains("'fortran_order':False") {
        return Err(bad("fortran_order", "False", short(header.trim())));
    }
    let shape = compact
        .split("'shape':(")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| bad("shape", "a shape tuple", short(header.trim())))?;
    let dims: Vec<usize> = shape
        .split(',')
        .filter(|d| !d.is_empty())
        .map(str::parse)
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| bad("shape", "integers", format!("({shape})")))?;
    let &[rows, points, 3] = dims.as_slice() else {
        return Err(bad("shape", "(S, N, 3)", format!("({shape})")));
    };
    let data_start = header_at + header_len;
    let need = rows
        .checked_mul(points)
        .and_then(|v| v.checked_mul(12))
        .map(|v| v as u64);
    let Some(need) = need else {
        return Err(bad(
            "shape",
            "a shape whose byte size fits in 64 bits",
            format!("({shape})"),
        ));
    };
    if data_start + need > len {
        return Err(bad(
            "data",
            &format!("{need} data bytes for shape ({shape}) after byte {data_start}"),
            format!("a {len}-byte file (truncated?)"),
        ));
    }
    Ok((
        file,
        CloudBatchHeader {
            data_start,
            rows,
            points,
        },
    ))
}

/// `s` cut to 60 characters for error messages.
pub(crate) fn short(s: &str) -> String {
    if s.len() <= 60 {
        s.to_string()
    } else {
        let cut = (0..=60).rev().find(|&i| s.is_char_boundary(i)).unwrap_or(0);
        format!("{}…", &s[..cut])
    }
}
