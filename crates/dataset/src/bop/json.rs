//! Reading BOP's JSON files field by field, so every error names the file and
//! the key path (`"12"[0].cam_t_m2c`) and what was expected; syntax errors
//! carry serde_json's line and column.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::Value;

use crate::error::{DatasetError, Result};

/// Parses `path` as JSON; a missing file is an I/O error naming it.
pub(super) fn read_json(path: &Path) -> Result<Value> {
    let bytes = std::fs::read(path).map_err(|e| DatasetError::io(path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| {
        DatasetError::bad_field(
            path,
            "JSON syntax",
            "valid JSON",
            format!("{e} (line {}, column {})", e.line(), e.column()),
        )
    })
}

/// The top-level object of a per-image file (`scene_camera.json`,
/// `scene_gt.json`, ...) as image id → value, ids parsed from their keys.
pub(super) fn image_map<'a>(path: &Path, root: &'a Value) -> Result<BTreeMap<u32, &'a Value>> {
    let obj = root.as_object().ok_or_else(|| {
        DatasetError::bad_field(path, "<root>", "an object keyed by image id", kind(root))
    })?;
    let mut out = BTreeMap::new();
    for (key, value) in obj {
        let id = key.parse::<u32>().map_err(|_| {
            DatasetError::bad_field(path, key, "a non-negative integer id as key", key)
        })?;
        out.insert(id, value);
    }
    Ok(out)
}

/// A JSON value's kind, for "found ..." messages.
pub(super) fn kind(v: &Value) -> String {
    match v {
        Value::Null => "null".into(),
        Value::Bool(b) => format!("the boolean {b}"),
        Value::Number(n) => format!("the number {n}"),
        Value::String(s) => format!("the string {s:?}"),
        Value::Array(a) => format!("an array of {} elements", a.len()),
        Value::Object(_) => "an object".into(),
    }
}

/// Field access on an object with the key path kept for errors.
pub(super) struct Fields<'a> {
    pub path: &'a Path,
    pub at: String,
    obj: &'a serde_json::Map<String, Value>,
}

impl<'a> Fields<'a> {
    pub fn new(path: &'a Path, at: String, value: &'a Value) -> Result<Self> {
        let obj = value
            .as_object()
            .ok_or_else(|| DatasetError::bad_field(path, &at, "an object", kind(value)))?;
        Ok(Fields { path, at, obj })
    }

    fn name(&self, key: &str) -> String {
        format!("{}.{key}", self.at)
    }

    pub fn get(&self, key: &str) -> Option<&'a Value> {
        self.obj.get(key).filter(|v| !v.is_null())
    }

    fn required(&self, key: &str) -> Result<&'a Value> {
        self.get(key).ok_or_else(|| DatasetError::MissingField {
            path: self.path.to_path_buf(),
            field: self.name(key),
        })
    }

    pub fn f64(&self, key: &str) -> Result<f64> {
        let v = self.required(key)?;
        number(self.path, &self.name(key), v)
    }

    pub fn u64(&self, key: &str) -> Result<u64> {
        let v = self.required(key)?;
        v.as_u64().ok_or_else(|| {
            DatasetError::bad_field(
                self.path,
                &self.name(key),
                "a non-negative integer",
                kind(v),
            )
        })
    }

    pub fn u32(&self, key: &str) -> Result<u32> {
        let n = self.u64(key)?;
        u32::try_from(n).map_err(|_| {
            DatasetError::bad_field(
                self.path,
                &self.name(key),
                "an integer below 2³²",
                n.to_string(),
            )
        })
    }

    pub fn f64s<const N: usize>(&self, key: &str) -> Result<[f64; N]> {
        let v = self.required(key)?;
        numbers(self.path, &self.name(key), v)
    }

    pub fn opt_f64s<const N: usize>(&self, key: &str) -> Result<Option<[f64; N]>> {
        self.get(key)
            .map(|v| numbers(self.path, &self.name(key), v))
            .transpose()
    }

    pub fn i64s<const N: usize>(&self, key: &str) -> Result<[i64; N]> {
        let v = self.required(key)?;
        let name = self.name(key);
        let found = numbers::<N>(self.path, &name, v)?;
        let mut out = [0i64; N];
        for (o, x) in out.iter_mut().zip(found) {
            if x.fract() != 0.0 || x.abs() > 1e15 {
                return Err(DatasetError::bad_field(
                    self.path,
                    &name,
                    format!("{N} integers"),
                    x.to_string(),
                ));
            }
            *o = x as i64;
        }
        Ok(out)
    }
}

fn number(path: &Path, field: &str, v: &Value) -> Result<f64> {
    v.as_f64()
        .filter(|x| x.is_finite())
        .ok_or_else(|| DatasetError::bad_field(path, field, "a finite number", kind(v)))
}

fn numbers<const N: usize>(path: &Path, field: &str, v: &Value) -> Result<[f64; N]> {
    let expected = || format!("an array of {N} numbers");
    let arr = v
        .as_array()
        .filter(|a| a.len() == N)
        .ok_or_else(|| DatasetError::bad_field(path, field, expected(), kind(v)))?;
    let mut out = [0.0; N];
    for (i, (o, x)) in out.iter_mut().zip(arr).enumerate() {
        *o = number(path, &format!("{field}[{i}]"), x)?;
    }
    Ok(out)
}
