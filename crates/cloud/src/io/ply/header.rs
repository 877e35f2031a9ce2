//! The PLY header: our own parser, so every error names the line and says what
//! was expected, and the body decoder knows exactly where the header ends.

use std::path::Path;

use super::{PlyEncoding, PlyProperty, PlyPropertyType, PlyScalar};
use crate::error::{CloudError, Location, Result};

/// One `element` line and the `property` lines under it.
#[derive(Debug, Clone)]
pub(super) struct ElementHeader {
    pub name: String,
    pub count: usize,
    pub properties: Vec<PlyProperty>,
}

#[derive(Debug, Clone)]
pub(super) struct Header {
    pub encoding: PlyEncoding,
    pub comments: Vec<String>,
    pub obj_infos: Vec<String>,
    pub elements: Vec<ElementHeader>,
    /// Byte offset of the first body byte (just after `end_header`'s newline).
    pub body_start: usize,
    /// Number of lines the header occupies, so ascii body lines are numbered
    /// as in the file.
    pub lines: usize,
}

const TYPES: &str = "char, uchar, short, ushort, int, uint, float, double \
                     (or int8, uint8, int16, uint16, int32, uint32, float32, float64)";

fn scalar_type(name: &str) -> Option<PlyScalar> {
    Some(match name {
        "char" | "int8" => PlyScalar::I8,
        "uchar" | "uint8" => PlyScalar::U8,
        "short" | "int16" => PlyScalar::I16,
        "ushort" | "uint16" => PlyScalar::U16,
        "int" | "int32" => PlyScalar::I32,
        "uint" | "uint32" => PlyScalar::U32,
        "float" | "float32" => PlyScalar::F32,
        "double" | "float64" => PlyScalar::F64,
        _ => return None,
    })
}

pub(super) fn parse_header(bytes: &[u8], path: &Path) -> Result<Header> {
    let mut encoding = None;
    let mut comments = Vec::new();
    let mut obj_infos = Vec::new();
    let mut elements: Vec<ElementHeader> = Vec::new();
    if !bytes.starts_with(b"ply") {
        let first = bytes.split(|&b| b == b'\n').next().unwrap_or(&[]);
        return Err(CloudError::parse(
            path,
            Location::Line(1),
            format!(
                "the file starts with {:?}; expected the magic word \"ply\"",
                truncate(&String::from_utf8_lossy(first))
            ),
        ));
    }
    let mut pos = 0;
    let mut line_no = 0;
    loop {
        line_no += 1;
        let at = Location::Line(line_no);
        let err = |m: String| CloudError::parse(path, at, m);
        let Some(len) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            return Err(err(if line_no == 1 && bytes.is_empty() {
                "the file is empty; expected a PLY header starting with \"ply\"".to_owned()
            } else {
                "the header ends without an \"end_header\" line".to_owned()
            }));
        };
        let raw = &bytes[pos..pos + len];
        pos += len + 1;
        let line = std::str::from_utf8(raw)
            .map_err(|_| err("header line is not text".to_owned()))?
            .trim_end_matches('\r');
        if line_no == 1 {
            if line.trim_end() != "ply" {
                return Err(err(format!(
                    "the file starts with {:?}; expected the magic word \"ply\"",
                    truncate(line)
                )));
            }
            continue;
        }
        let mut words = line.split_whitespace();
        let keyword = words.next().unwrap_or("");
        let rest: Vec<&str> = words.collect();
        match keyword {
            "end_header" => break,
            "" => {}
            "comment" => comments.push(after_keyword(line, keyword)),
            "obj_info" => obj_infos.push(after_keyword(line, keyword)),
            "format" => {
                if encoding.is_some() {
                    return Err(err("a second \"format\" line".to_owned()));
                }
                encoding = Some(match rest.first().copied() {
                    Some("ascii") => PlyEncoding::Ascii,
                    Some("binary_little_endian") => PlyEncoding::BinaryLittleEndian,
                    Some("binary_big_endian") => PlyEncoding::BinaryBigEndian,
                    other => {
                        return Err(err(format!(
                            "format {:?}; expected ascii, binary_little_endian or \
                             binary_big_endian",
                            other.unwrap_or("")
                        )));
                    }
                });
            }
            "element" => {
                let [name, count] = rest[..] else {
                    return Err(err(format!(
                        "{line:?}; expected \"element <name> <count>\""
                    )));
                };
                let count = count.parse::<usize>().map_err(|_| {
                    err(format!(
                        "element {name} has count {count:?}; expected a whole number"
                    ))
                })?;
                if elements.iter().any(|e| e.name == name) {
                    return Err(err(format!("element {name} is declared twice")));
                }
                elements.push(ElementHeader {
                    name: name.to_owned(),
                    count,
                    properties: Vec::new(),
                });
            }
            "property" => {
                let Some(element) = elements.last_mut() else {
                    return Err(err("a property line before any element line".to_owned()));
                };
                let ty = |t: &str| {
                    scalar_type(t).ok_or_else(|| {
                        err(format!(
                            "unknown property type {t:?}; expected one of {TYPES}"
                        ))
                    })
                };
                let (name, data_type) = match rest[..] {
                    ["list", count, item, name] => (
                        name,
                        PlyPropertyType::List {
                            count: ty(count)?,
                            item: ty(item)?,
                        },
                    ),
                    [t, name] if t != "list" => (name, PlyPropertyType::Scalar(ty(t)?)),
                    _ => {
                        return Err(err(format!(
                            "{line:?}; expected \"property <type> <name>\" or \
                             \"property list <count type> <item type> <name>\""
                        )));
                    }
                };
                if let PlyPropertyType::List { count, .. } = data_type
                    && !count.is_integer()
                {
                    return Err(err(format!(
                        "list {name} has a {count:?} count; list counts must be integers"
                    )));
                }
                if element.properties.iter().any(|p| p.name == name) {
                    return Err(err(format!(
                        "element {} declares property {name} twice",
                        element.name
                    )));
                }
                element.properties.push(PlyProperty {
                    name: name.to_owned(),
                    data_type,
                });
            }
            other => {
                return Err(err(format!(
                    "unknown header keyword {:?}; expected format, comment, obj_info, element, \
                     property or end_header",
                    truncate(other)
                )));
            }
        }
    }
    let encoding = encoding.ok_or_else(|| {
        CloudError::parse(
            path,
            Location::Line(line_no),
            "the header has no \"format\" line",
        )
    })?;
    Ok(Header {
        encoding,
        comments,
        obj_infos,
        elements,
        body_start: pos,
        lines: line_no,
    })
}

/// The text after `keyword` and one separator, as `comment` lines are free text.
fn after_keyword(line: &str, keyword: &str) -> String {
    let rest = line.trim_start()[keyword.len()..].trim_end();
    rest.strip_prefix([' ', '\t']).unwrap_or(rest).to_owned()
}

/// At most 40 characters, so a binary file's first bytes do not flood the message.
fn truncate(s: &str) -> String {
    s.chars().take(40).collect()
}
