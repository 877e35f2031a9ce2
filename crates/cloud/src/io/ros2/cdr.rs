//! Plain CDR (XCDR1, what ROS 2's rmw layers put on the wire and rosbag2 stores): a 4-byte
//! encapsulation header, then primitives aligned to their own size, counted from the first
//! byte after that header.
//!
//! What the messages of this crate and the grasp crates need: `u8`, `bool`, `u32`, `i32`,
//! `f64`, strings, byte and `float64` sequences. Every read is bounds-checked; a short or
//! corrupt message is an error carrying the byte offset (from the start of the message,
//! header included). A sequence of `f64` is its `u32` length, then each element aligned to 8
//! (no padding when it is empty), as Fast-CDR and mcap-ros2-support do.
//!
//! [`CdrReader`] and [`CdrWriter`] are public so that crates above this one encode their own
//! ROS 2 messages (e.g. `grasp_proposal::ros2`'s grasp array) the same way.

/// Byte order of a CDR message, from its encapsulation header.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CdrEndianness {
    /// Encapsulation kind `0x0000` (`CDR_BE`).
    Big,
    /// Encapsulation kind `0x0001` (`CDR_LE`), what little-endian ROS 2 hosts write.
    Little,
}

/// The encapsulation header is the 2-byte kind (big-endian on the wire) and 2 option bytes.
pub(crate) const ENCAPSULATION_LEN: usize = 4;

/// A decoding problem: where in the message and what was wrong. It converts into
/// [`crate::CloudError::Ros2Message`] (`?` in a function returning [`crate::Result`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CdrError {
    /// Offset from the start of the message (encapsulation header included).
    pub byte: usize,
    /// What was wrong, naming the field.
    pub message: String,
}

/// The result of a CDR read.
pub type CdrResult<T> = std::result::Result<T, CdrError>;

/// Reads the fields of one CDR message in order; each read names its field (`what`) for the
/// error.
pub struct CdrReader<'a> {
    /// The message after the encapsulation header: alignment is relative to its start.
    body: &'a [u8],
    pos: usize,
    endianness: CdrEndianness,
}

impl<'a> CdrReader<'a> {
    /// A reader of `message` (encapsulation header included); an error unless the header is
    /// plain CDR, big- or little-endian.
    pub fn new(message: &'a [u8]) -> CdrResult<Self> {
        let Some((header, body)) = message.split_first_chunk::<ENCAPSULATION_LEN>() else {
            return Err(CdrError {
                byte: message.len(),
                message: format!(
                    "message has {} bytes, too short for the 4-byte CDR encapsulation header",
                    message.len()
                ),
            });
        };
        let endianness = match [header[0], header[1]] {
            [0, 0] => CdrEndianness::Big,
            [0, 1] => CdrEndianness::Little,
            kind => {
                return Err(CdrError {
                    byte: 0,
                    message: format!(
                        "CDR encapsulation kind 0x{:04x} is not read; ROS 2 messages use plain \
                         CDR (XCDR1), kind 0x0000 (big-endian) or 0x0001 (little-endian)",
                        u16::from_be_bytes(kind)
                    ),
                });
            }
        };
        Ok(CdrReader {
            body,
            pos: 0,
            endianness,
        })
    }

    /// The byte order the encapsulation header declared.
    pub fn endianness(&self) -> CdrEndianness {
        self.endianness
    }

    /// Offset of the next byte from the start of the message.
    pub fn offset(&self) -> usize {
        self.pos + ENCAPSULATION_LEN
    }

    fn error(&self, message: String) -> CdrError {
        CdrError {
            byte: self.offset(),
            message,
        }
    }

    fn take(&mut self, n: usize, what: &str) -> CdrResult<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.body.len());
        match end {
            Some(end) => {
                let s = &self.body[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            None => Err(self.error(format!(
                "message ends inside {what}: needs {n} bytes, {} left",
                self.body.len() - self.pos
            ))),
        }
    }

    fn align(&mut self, n: usize, what: &str) -> CdrResult<()> {
        let pad = (n - self.pos % n) % n;
        self.take(pad, what).map(|_| ())
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.body.len() - self.pos
    }

    /// A `uint8`.
    pub fn u8(&mut self, what: &str) -> CdrResult<u8> {
        Ok(self.take(1, what)?[0])
    }

    /// A `bool` (a byte that must be 0 or 1).
    pub fn bool(&mut self, what: &str) -> CdrResult<bool> {
        let at = self.offset();
        match self.u8(what)? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(CdrError {
                byte: at,
                message: format!("{what} is {v}; a CDR bool is 0 or 1"),
            }),
        }
    }

    /// A `uint32`, aligned to 4.
    pub fn u32(&mut self, what: &str) -> CdrResult<u32> {
        self.align(4, what)?;
        let b: [u8; 4] = self
            .take(4, what)?
            .try_into()
            .map_err(|_| self.error(format!("{what}: short read")))?;
        Ok(match self.endianness {
            CdrEndianness::Big => u32::from_be_bytes(b),
            CdrEndianness::Little => u32::from_le_bytes(b),
        })
    }

    /// An `int32`, aligned to 4.
    pub fn i32(&mut self, what: &str) -> CdrResult<i32> {
        Ok(self.u32(what)? as i32)
    }

    /// A `float64`, aligned to 8.
    pub fn f64(&mut self, what: &str) -> CdrResult<f64> {
        self.align(8, what)?;
        let b: [u8; 8] = self
            .take(8, what)?
            .try_into()
            .map_err(|_| self.error(format!("{what}: short read")))?;
        Ok(match self.endianness {
            CdrEndianness::Big => f64::from_be_bytes(b),
            CdrEndianness::Little => f64::from_le_bytes(b),
        })
    }

    /// A `float64[]` sequence.
    pub fn f64_sequence(&mut self, what: &str) -> CdrResult<Vec<f64>> {
        let n = self.sequence_len(what, 8)?;
        (0..n).map(|_| self.f64(what)).collect()
    }

    /// A sequence length, checked against the bytes left so that a corrupt length cannot
    /// make the caller reserve gigabytes: each element takes at least `min_element_len` bytes.
    pub fn sequence_len(&mut self, what: &str, min_element_len: usize) -> CdrResult<usize> {
        let at = self.offset();
        let n = self.u32(what)? as usize;
        let left = self.body.len() - self.pos;
        if n.saturating_mul(min_element_len) > left {
            return Err(CdrError {
                byte: at,
                message: format!(
                    "{what} is {n} but only {left} bytes follow (each element takes at least \
                     {min_element_len})"
                ),
            });
        }
        Ok(n)
    }

    /// A CDR string: `u32` length counting the terminating NUL, the bytes, the NUL. A length
    /// of 0 (some writers' empty string) is accepted too.
    pub fn string(&mut self, what: &str) -> CdrResult<String> {
        let n = self.sequence_len(what, 1)?;
        let at = self.offset();
        let bytes = self.take(n, what)?;
        let text = match bytes.split_last() {
            None => &[][..],
            Some((0, text)) => text,
            Some(_) => {
                return Err(CdrError {
                    byte: at + n - 1,
                    message: format!("{what} does not end with a NUL byte"),
                });
            }
        };
        String::from_utf8(text.to_vec()).map_err(|e| CdrError {
            byte: at + e.utf8_error().valid_up_to(),
            message: format!("{what} is not UTF-8"),
        })
    }

    /// A `uint8[]` sequence, borrowed.
    pub fn byte_sequence(&mut self, what: &str) -> CdrResult<&'a [u8]> {
        let n = self.sequence_len(what, 1)?;
        self.take(n, what)
    }
}

/// Writes the fields of one CDR message in order, aligned as [`CdrReader`] reads them.
pub struct CdrWriter {
    buf: Vec<u8>,
    endianness: CdrEndianness,
}

impl CdrWriter {
    /// A message with the encapsulation header of `endianness`, room for `capacity` more
    /// bytes.
    pub fn new(endianness: CdrEndianness, capacity: usize) -> Self {
        let mut buf = Vec::with_capacity(capacity + ENCAPSULATION_LEN);
        let kind: u8 = match endianness {
            CdrEndianness::Big => 0,
            CdrEndianness::Little => 1,
        };
        buf.extend_from_slice(&[0, kind, 0, 0]);
        CdrWriter { buf, endianness }
    }

    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - ENCAPSULATION_LEN;
        let pad = (n - pos % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    /// A `uint8`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `bool`.
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    /// A `uint32`, aligned to 4.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        let b = match self.endianness {
            CdrEndianness::Big => v.to_be_bytes(),
            CdrEndianness::Little => v.to_le_bytes(),
        };
        self.buf.extend_from_slice(&b);
    }

    /// An `int32`, aligned to 4.
    pub fn i32(&mut self, v: i32) {
        self.u32(v as u32);
    }

    /// A `float64`, aligned to 8.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        let b = match self.endianness {
            CdrEndianness::Big => v.to_be_bytes(),
            CdrEndianness::Little => v.to_le_bytes(),
        };
        self.buf.extend_from_slice(&b);
    }

    /// A `float64[]` sequence. Callers check that lengths fit `u32` before writing.
    pub fn f64_sequence(&mut self, values: &[f64]) {
        self.u32(values.len() as u32);
        for &v in values {
            self.f64(v);
        }
    }

    /// A string (length counting the NUL, bytes, NUL). Callers check that lengths fit `u32`
    /// before writing.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// A `uint8[]` sequence. Callers check that lengths fit `u32` before writing.
    pub fn byte_sequence(&mut self, bytes: &[u8]) {
        self.u32(bytes.len() as u32);
        self.buf.extend_from_slice(bytes);
    }

    /// The message bytes, encapsulation header included.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_counts_from_after_the_encapsulation_header() {
        let mut w = CdrWriter::new(CdrEndianness::Little, 0);
        w.u8(7);
        w.u32(0x0102_0304);
        let bytes = w.finish();
        // 4 header bytes, the u8, 3 padding bytes, the u32: aligned to 4 within the body.
        assert_eq!(bytes, [0, 1, 0, 0, 7, 0, 0, 0, 4, 3, 2, 1]);
        let mut r = CdrReader::new(&bytes).unwrap();
        assert_eq!(r.u8("a").unwrap(), 7);
        assert_eq!(r.u32("b").unwrap(), 0x0102_0304);
    }

    #[test]
    fn big_endian_strings_round_trip() {
        let mut w = CdrWriter::new(CdrEndianness::Big, 0);
        w.string("camera_link");
        w.string("");
        let bytes = w.finish();
        assert_eq!(&bytes[..8], &[0, 0, 0, 0, 0, 0, 0, 12]);
        let mut r = CdrReader::new(&bytes).unwrap();
        assert_eq!(r.endianness(), CdrEndianness::Big);
        assert_eq!(r.string("s").unwrap(), "camera_link");
        assert_eq!(r.string("t").unwrap(), "");
    }

    #[test]
    fn corrupt_lengths_are_errors_with_offsets() {
        // A sequence claiming 2^32-1 bytes in a 12-byte message.
        let bytes = [0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff, 1, 2, 3, 4];
        let e = CdrReader::new(&bytes)
            .unwrap()
            .byte_sequence("data")
            .unwrap_err();
        assert_eq!(e.byte, 4);
        assert!(e.message.contains("4294967295"), "{}", e.message);
        let e = CdrReader::new(&[0, 1, 0]).err().unwrap();
        assert!(e.message.contains("too short"));
        let e = CdrReader::new(&[0, 7, 0, 0]).err().unwrap();
        assert!(e.message.contains("0x0007"), "{}", e.message);
        let mut r = CdrReader::new(&[0, 1, 0, 0, 2]).unwrap();
        assert!(r.bool("is_dense").unwrap_err().message.contains("is 2"));
        let mut r = CdrReader::new(&[0, 1, 0, 0, 2, 0, 0, 0, b'a', b'b']).unwrap();
        assert!(r.string("frame_id").unwrap_err().message.contains("NUL"));
    }
}
