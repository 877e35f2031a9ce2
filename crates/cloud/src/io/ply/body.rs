//! The PLY body, ascii and binary, decoded against the header.
//!
//! Both decoders insist that the file holds exactly what the header declares:
//! missing entries, short or long ascii lines and data after the last declared
//! entry are errors that give both numbers, because a header count lower than
//! the data would otherwise silently drop points. Only trailing whitespace
//! shorter than one record is tolerated after a binary body (some writers end
//! the file with a newline).

use std::path::Path;

use super::header::{ElementHeader, Header};
use super::{PlyElement, PlyEncoding, PlyList, PlyPropertyType, PlyScalar};
use crate::error::{CloudError, Location, Result};

pub(super) fn decode_body(bytes: &[u8], header: &Header, path: &Path) -> Result<Vec<PlyElement>> {
    let body = bytes.get(header.body_start..).unwrap_or(&[]);
    match header.encoding {
        PlyEncoding::Ascii => decode_ascii(body, header, path),
        PlyEncoding::BinaryLittleEndian => decode_binary(body, header, false, path),
        PlyEncoding::BinaryBigEndian => decode_binary(body, header, true, path),
    }
}

/// Collects one element's values; `count` rows of scalars plus list rows.
struct Builder {
    scalars: Vec<f64>,
    lists: Vec<PlyList>,
}

impl Builder {
    fn new(def: &ElementHeader, capacity_hint: usize) -> Self {
        let n_lists = def
            .properties
            .iter()
            .filter(|p| is_list(p.data_type))
            .count();
        let n_scalars = def.properties.len() - n_lists;
        // The hint bounds the allocation by the file size, not the declared count.
        let rows = def.count.min(capacity_hint);
        Builder {
            scalars: Vec::with_capacity(rows * n_scalars),
            lists: vec![
                PlyList {
                    offsets: vec![0],
                    values: Vec::new(),
                };
                n_lists
            ],
        }
    }

    fn finish(self, def: &ElementHeader) -> PlyElement {
        PlyElement {
            name: def.name.clone(),
            count: def.count,
            properties: def.properties.clone(),
            scalars: self.scalars,
            lists: self.lists,
        }
    }
}

fn is_list(t: PlyPropertyType) -> bool {
    matches!(t, PlyPropertyType::List { .. })
}

fn property_names(def: &ElementHeader) -> String {
    def.properties
        .iter()
        .map(|p| p.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

fn type_name(t: PlyScalar) -> &'static str {
    match t {
        PlyScalar::I8 => "char",
        PlyScalar::U8 => "uchar",
        PlyScalar::I16 => "short",
        PlyScalar::U16 => "ushort",
        PlyScalar::I32 => "int",
        PlyScalar::U32 => "uint",
        PlyScalar::F32 => "float",
        PlyScalar::F64 => "double",
    }
}

fn ends_early(def: &ElementHeader, read: usize) -> String {
    format!(
        "file ends after {read} of the {} {} entries the header declares",
        def.count, def.name
    )
}

// ---------------------------------------------------------------- ascii

/// Non-blank lines of the body with their 1-based line numbers in the file.
struct Lines<'a> {
    rest: Option<&'a [u8]>,
    line_no: usize,
}

impl<'a> Lines<'a> {
    /// The next line holding something other than whitespace, or `None` at
    /// the end of the file (then `line_no` is the last line's number).
    fn next_data(&mut self, path: &Path) -> Result<Option<(usize, &'a str)>> {
        while let Some(rest) = self.rest {
            self.line_no += 1;
            let (raw, tail) = match rest.iter().position(|&b| b == b'\n') {
                Some(i) => (&rest[..i], Some(&rest[i + 1..])),
                None => (rest, None),
            };
            self.rest = tail;
            let line = std::str::from_utf8(raw).map_err(|_| {
                CloudError::parse(
                    path,
                    Location::Line(self.line_no),
                    "data line is not text (an ascii PLY body must be text)",
                )
            })?;
            if !line.trim().is_empty() {
                return Ok(Some((self.line_no, line)));
            }
        }
        Ok(None)
    }
}

fn decode_ascii(body: &[u8], header: &Header, path: &Path) -> Result<Vec<PlyElement>> {
    let mut lines = Lines {
        rest: (!body.is_empty()).then_some(body),
        line_no: header.lines,
    };
    let mut elements = Vec::with_capacity(header.elements.len());
    for def in &header.elements {
        let mut out = Builder::new(def, body.len() / 2);
        // An element without properties occupies no lines.
        let count = if def.properties.is_empty() {
            0
        } else {
            def.count
        };
        for i in 0..count {
            let Some((line_no, line)) = lines.next_data(path)? else {
                return Err(CloudError::parse(
                    path,
                    Location::Line(lines.line_no.max(header.lines + 1)),
                    ends_early(def, i),
                ));
            };
            ascii_entry(def, i, line, &mut out)
                .map_err(|m| CloudError::parse(path, Location::Line(line_no), m))?;
        }
        elements.push(out.finish(def));
    }
    if let Some((line_no, _)) = lines.next_data(path)? {
        let mut extra = 1;
        while lines.next_data(path)?.is_some() {
            extra += 1;
        }
        let declared = match header
            .elements
            .iter()
            .rev()
            .find(|e| !e.properties.is_empty())
        {
            Some(e) => format!("the header declares {} {} entries", e.count, e.name),
            None => "the header declares no data".to_owned(),
        };
        return Err(CloudError::parse(
            path,
            Location::Line(line_no),
            format!(
                "{extra} more data line(s) follow the last entry; {declared} (is a count in \
                 the header too low?)"
            ),
        ));
    }
    Ok(elements)
}

/// Parses one ascii entry; errors are the message only (the caller adds the line).
fn ascii_entry(
    def: &ElementHeader,
    i: usize,
    line: &str,
    out: &mut Builder,
) -> std::result::Result<(), String> {
    let tokens: Vec<&str> = line.split_whitespace().collect();
    let has_lists = def.properties.iter().any(|p| is_list(p.data_type));
    let too_few = || {
        if has_lists {
            format!(
                "{} {i} has {} values, too few for its properties ({})",
                def.name,
                tokens.len(),
                property_names(def)
            )
        } else {
            too_few_or_many(def, i, tokens.len())
        }
    };
    let mut next = tokens.iter();
    let mut list_k = 0;
    for p in &def.properties {
        let mut value = |t: PlyScalar| -> std::result::Result<f64, String> {
            let token = next.next().ok_or_else(too_few)?;
            ascii_value(t, token).ok_or_else(|| {
                format!(
                    "{} {i}, property {}: expected {} ({}), found {token:?}",
                    def.name,
                    p.name,
                    if t.is_integer() {
                        "a whole number"
                    } else {
                        "a number"
                    },
                    type_name(t),
                )
            })
        };
        match p.data_type {
            PlyPropertyType::Scalar(t) => {
                let v = value(t)?;
                out.scalars.push(v);
            }
            PlyPropertyType::List { count, item } => {
                let n = value(count)?;
                if n < 0.0 {
                    return Err(format!(
                        "{} {i}, list {}: count {n} is negative",
                        def.name, p.name
                    ));
                }
                let list = &mut out.lists[list_k];
                for _ in 0..n as usize {
                    let v = value(item)?;
                    list.values.push(v);
                }
                list.offsets.push(list.values.len());
                list_k += 1;
            }
        }
    }
    let used = tokens.len() - next.len();
    if next.len() > 0 {
        return Err(if has_lists {
            format!(
                "{} {i} has {} values but its properties ({}) take {used}",
                def.name,
                tokens.len(),
                property_names(def)
            )
        } else {
            too_few_or_many(def, i, tokens.len())
        });
    }
    Ok(())
}

fn too_few_or_many(def: &ElementHeader, i: usize, found: usize) -> String {
    format!(
        "{} {i} has {found} values, the header declares {} properties ({})",
        def.name,
        def.properties.len(),
        property_names(def)
    )
}

/// One ascii value checked against its declared type. Floats accept `nan`,
/// `inf` and `-inf` in any case (Python's plyfile writes them).
fn ascii_value(t: PlyScalar, token: &str) -> Option<f64> {
    let int = |lo: i64, hi: i64| {
        token
            .parse::<i64>()
            .ok()
            .filter(|v| (lo..=hi).contains(v))
            .map(|v| v as f64)
    };
    match t {
        PlyScalar::I8 => int(i8::MIN.into(), i8::MAX.into()),
        PlyScalar::U8 => int(0, u8::MAX.into()),
        PlyScalar::I16 => int(i16::MIN.into(), i16::MAX.into()),
        PlyScalar::U16 => int(0, u16::MAX.into()),
        PlyScalar::I32 => int(i32::MIN.into(), i32::MAX.into()),
        PlyScalar::U32 => int(0, u32::MAX.into()),
        // Parsing float as f32 directly avoids double rounding through f64.
        PlyScalar::F32 => token.parse::<f32>().ok().map(f64::from),
        PlyScalar::F64 => token.parse::<f64>().ok(),
    }
}

// ---------------------------------------------------------------- binary

fn decode_binary(
    body: &[u8],
    header: &Header,
    big_endian: bool,
    path: &Path,
) -> Result<Vec<PlyElement>> {
    let mut pos = 0usize;
    let at = |pos: usize| Location::Byte((header.body_start + pos) as u64);
    let mut elements = Vec::with_capacity(header.elements.len());
    for def in &header.elements {
        let min_entry: usize = def
            .properties
            .iter()
            .map(|p| match p.data_type {
                PlyPropertyType::Scalar(s) => s.size(),
                PlyPropertyType::List { count, .. } => count.size(),
            })
            .sum();
        let remaining = body.len() - pos;
        // Fails fast on a corrupt count instead of reading entry by entry.
        if def
            .count
            .checked_mul(min_entry)
            .is_none_or(|n| n > remaining)
        {
            return Err(CloudError::parse(
                path,
                at(pos),
                format!(
                    "element '{}' declares {} entries of at least {min_entry} bytes each, \
                     but only {remaining} bytes remain (truncated file or wrong count)",
                    def.name, def.count
                ),
            ));
        }
        let mut out = Builder::new(def, remaining / min_entry.max(1));
        let count = if min_entry == 0 { 0 } else { def.count };
        for i in 0..count {
            let mut list_k = 0;
            for p in &def.properties {
                let value = |t: PlyScalar, pos: &mut usize| -> Result<f64> {
                    let v = body
                        .get(*pos..*pos + t.size())
                        .map(|b| binary_value(t, b, big_endian))
                        .ok_or_else(|| {
                            CloudError::parse(
                                path,
                                at(*pos),
                                format!("{} (in property {})", ends_early(def, i), p.name),
                            )
                        })?;
                    *pos += t.size();
                    Ok(v)
                };
                match p.data_type {
                    PlyPropertyType::Scalar(t) => {
                        let v = value(t, &mut pos)?;
                        out.scalars.push(v);
                    }
                    PlyPropertyType::List { count, item } => {
                        let start = pos;
                        let n = value(count, &mut pos)?;
                        let need = (n.max(0.0) as usize).saturating_mul(item.size());
                        if n < 0.0 || need > body.len() - pos {
                            return Err(CloudError::parse(
                                path,
                                at(start),
                                format!(
                                    "{} {i}, list {}: count {n} needs {need} bytes but {} \
                                     remain",
                                    def.name,
                                    p.name,
                                    body.len() - pos
                                ),
                            ));
                        }
                        let list = &mut out.lists[list_k];
                        for _ in 0..n as usize {
                            let v = value(item, &mut pos)?;
                            list.values.push(v);
                        }
                        list.offsets.push(list.values.len());
                        list_k += 1;
                    }
                }
            }
        }
        elements.push(out.finish(def));
    }
    check_binary_tail(body, pos, header, path)?;
    Ok(elements)
}

/// Data after the last declared entry means a header count is too low.
fn check_binary_tail(body: &[u8], pos: usize, header: &Header, path: &Path) -> Result<()> {
    let tail = &body[pos..];
    if tail.is_empty() {
        return Ok(());
    }
    let last = header
        .elements
        .iter()
        .rev()
        .find(|e| !e.properties.is_empty());
    let fixed_size = last.and_then(|e| {
        e.properties
            .iter()
            .map(|p| match p.data_type {
                PlyPropertyType::Scalar(s) => Some(s.size()),
                PlyPropertyType::List { .. } => None,
            })
            .sum::<Option<usize>>()
    });
    let record = fixed_size.unwrap_or(1).max(1);
    let whitespace = tail.iter().all(|b| b.is_ascii_whitespace() || *b == 0);
    if whitespace && tail.len() < record {
        return Ok(());
    }
    let what = match (last, fixed_size) {
        (Some(e), Some(size)) => format!(
            "room for {} more {} records of {size} bytes; the header declares {}",
            tail.len() / size.max(1),
            e.name,
            e.count
        ),
        (Some(e), None) => format!("the header declares {} {} entries", e.count, e.name),
        (None, _) => "the header declares no data".to_owned(),
    };
    Err(CloudError::parse(
        path,
        Location::Byte((header.body_start + pos) as u64),
        format!(
            "{} more bytes follow the last declared entry ({what}; is a count in the header \
             too low?)",
            tail.len()
        ),
    ))
}

fn binary_value(t: PlyScalar, b: &[u8], big_endian: bool) -> f64 {
    macro_rules! num {
        ($ty:ty, $n:expr) => {{
            let mut a = [0u8; $n];
            a.copy_from_slice(&b[..$n]);
            f64::from(if big_endian {
                <$ty>::from_be_bytes(a)
            } else {
                <$ty>::from_le_bytes(a)
            })
        }};
    }
    match t {
        PlyScalar::I8 => num!(i8, 1),
        PlyScalar::U8 => num!(u8, 1),
        PlyScalar::I16 => num!(i16, 2),
        PlyScalar::U16 => num!(u16, 2),
        PlyScalar::I32 => num!(i32, 4),
        PlyScalar::U32 => num!(u32, 4),
        PlyScalar::F32 => num!(f32, 4),
        PlyScalar::F64 => num!(f64, 8),
    }
}
