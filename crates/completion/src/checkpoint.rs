//! Model checkpoints in the safetensors format: every trainable tensor and every buffer
//! (BatchNorm running statistics) of a [`ParamStore`] under its PyTorch-style name
//! (`encoder.conv1.weight`, `decoder.3.bn2.running_mean`, ...), as little-endian `f32`.
//!
//! [`save_training_checkpoint`] adds Adam's moments and step count, for resuming.
//!
//! Loading is strict: the file must hold exactly the store's tensors with the same shapes, so a
//! checkpoint of another architecture is an error naming the first tensor that differs, never
//! a silent partial load. The values round-trip bit for bit. Writes go to a temporary file in
//! the same directory, then a rename, so a crash never leaves a truncated checkpoint.
//!
//! Linear weights are stored `[c_out, c_in]`; PyTorch's `Conv1d(kernel_size=1)` weights, as
//! AtlasNet saves them, have a trailing `1` (`[c_out, c_in, 1]`), which a converter must add.

use crate::error::{CompletionError, Result};
use nn::{Adam, AdamConfig, ParamStore};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

fn checkpoint_err(path: &Path, message: impl Into<String>) -> CompletionError {
    CompletionError::Checkpoint {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn io_err(path: &Path, source: std::io::Error) -> CompletionError {
    CompletionError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The store's tensors as `(name, shape, little-endian bytes)`: parameters, then buffers.
fn tensors_of(store: &ParamStore) -> Vec<(String, Vec<usize>, Vec<u8>)> {
    let params = store.param_entries().iter().map(|e| (e, store.values()));
    let buffers = store.buffer_entries().iter().map(|e| (e, store.buffers()));
    params
        .chain(buffers)
        .map(|(e, array)| {
            let bytes = array[e.offset..e.offset + e.len]
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect();
            (e.name.clone(), e.shape.clone(), bytes)
        })
        .collect()
}

/// Writes every parameter and buffer of `store` to `path` (safetensors), with `metadata`
/// (e.g. the configuration and step) in the header.
pub fn save_checkpoint(
    store: &ParamStore,
    path: &Path,
    metadata: Option<HashMap<String, String>>,
) -> Result<()> {
    write_tensors(path, tensors_of(store), metadata)
}

/// [`save_checkpoint`] plus Adam's state: the moments as tensors `optimizer.exp_avg` and
/// `optimizer.exp_avg_sq` (store layout, `[num_params]`) and the step count under the metadata
/// key `optimizer.step`, so training resumes bit-identically with [`load_training_checkpoint`].
pub fn save_training_checkpoint(
    store: &ParamStore,
    adam: &Adam,
    path: &Path,
    metadata: Option<HashMap<String, String>>,
) -> Result<()> {
    let mut owned = tensors_of(store);
    for (name, v) in [(ADAM_M, adam.exp_avg()), (ADAM_V, adam.exp_avg_sq())] {
        let bytes = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        owned.push((name.to_string(), vec![v.len()], bytes));
    }
    let mut metadata = metadata.unwrap_or_default();
    metadata.insert(ADAM_STEP.to_string(), adam.step_count().to_string());
    write_tensors(path, owned, Some(metadata))
}

/// Reads a checkpoint written by [`save_training_checkpoint`] into `store` and returns the
/// optimiser (with `config`, which a checkpoint does not hold) and the remaining metadata.
pub fn load_training_checkpoint(
    store: &mut ParamStore,
    path: &Path,
    config: AdamConfig,
) -> Result<(Adam, Option<HashMap<String, String>>)> {
    let n = store.num_params();
    let (mut extra, metadata) = read_into(store, path, &[ADAM_M, ADAM_V], n)?;
    let mut metadata = metadata.unwrap_or_default();
    let step = metadata
        .remove(ADAM_STEP)
        .ok_or_else(|| checkpoint_err(path, format!("metadata has no `{ADAM_STEP}`")))?;
    let step = step.parse::<u64>().map_err(|_| {
        checkpoint_err(
            path,
            format!("`{ADAM_STEP}` = {step:?} is not a step count"),
        )
    })?;
    let v = extra.pop().unwrap_or_default();
    let m = extra.pop().unwrap_or_default();
    let adam = Adam::from_state(config, m, v, step)?;
    Ok((adam, (!metadata.is_empty()).then_some(metadata)))
}

const ADAM_M: &str = "optimizer.exp_avg";
const ADAM_V: &str = "optimizer.exp_avg_sq";
const ADAM_STEP: &str = "optimizer.step";

fn write_tensors(
    path: &Path,
    owned: Vec<(String, Vec<usize>, Vec<u8>)>,
    metadata: Option<HashMap<String, String>>,
) -> Result<()> {
    let views = owned
        .iter()
        .map(|(name, shape, bytes)| {
            TensorView::new(Dtype::F32, shape.clone(), bytes)
                .map(|v| (name.as_str(), v))
                .map_err(|e| checkpoint_err(path, format!("tensor `{name}`: {e}")))
        })
        .collect::<Result<Vec<_>>>()?;
    let bytes = safetensors::serialize(views, metadata)
        .map_err(|e| checkpoint_err(path, format!("serialising: {e}")))?;
    let bytes = with_sorted_header(bytes, path)?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let file_name = path
        .file_name()
        .ok_or_else(|| checkpoint_err(path, "the path names no file"))?;
    let tmp = dir.join(format!(".{}.tmp", file_name.to_string_lossy()));
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(&bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    };
    write().map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io_err(path, e)
    })
}

/// `bytes` with the JSON header's keys (and the metadata's) in sorted order. safetensors
/// writes the metadata `HashMap` in its per-process random iteration order, so without this
/// the same network saved twice gives different bytes; readers locate tensors by their
/// offsets, never by header order.
fn with_sorted_header(bytes: Vec<u8>, path: &Path) -> Result<Vec<u8>> {
    let bad = || checkpoint_err(path, "serialiser produced a malformed header");
    let n = bytes
        .get(..8)
        .and_then(|b| <[u8; 8]>::try_from(b).ok())
        .map(u64::from_le_bytes)
        .and_then(|n| usize::try_from(n).ok())
        .ok_or_else(bad)?;
    let header = bytes.get(8..8 + n).ok_or_else(bad)?;
    // serde_json's map is a BTreeMap (no `preserve_order`): re-serialising sorts every level.
    let value: serde_json::Value = serde_json::from_slice(header).map_err(|_| bad())?;
    let mut sorted = serde_json::to_vec(&value).map_err(|_| bad())?;
    sorted.resize(sorted.len().next_multiple_of(8), b' ');
    let mut out = Vec::with_capacity(8 + sorted.len() + bytes.len() - 8 - n);
    out.extend((sorted.len() as u64).to_le_bytes());
    out.extend(sorted);
    out.extend(&bytes[8 + n..]);
    Ok(out)
}

/// What is wrong with a file that does not parse as safetensors, in words: too short for
/// the header length, a header longer than the file, or tensor data cut short (a truncated
/// copy or download). `None` when none of these explains it.
fn safetensors_damage(bytes: &[u8]) -> Option<String> {
    let Some(len_bytes) = bytes.get(..8) else {
        return Some(format!(
            "only {} bytes; a safetensors checkpoint starts with an 8-byte header length",
            bytes.len()
        ));
    };
    let n = u64::from_le_bytes(len_bytes.try_into().ok()?);
    let have = bytes.len() as u64;
    if n.saturating_add(8) > have {
        return Some(format!(
            "the header claims {n} bytes but the file has only {} after the length: it is \
             truncated or not a safetensors checkpoint",
            have - 8
        ));
    }
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n as usize]).ok()?;
    let end = header
        .as_object()?
        .values()
        .filter_map(|t| t.get("data_offsets")?.get(1)?.as_u64())
        .max()
        .unwrap_or(0);
    let data = have - 8 - n;
    (end != data).then(|| {
        format!(
            "its header describes {end} bytes of tensor data but the file holds {data}: it is \
             truncated (an interrupted copy or download?) or was changed after it was written"
        )
    })
}

/// Reads a checkpoint written by [`save_checkpoint`] into `store`, which must have exactly the
/// same tensor names and shapes; returns the header's metadata. On error the store is left
/// unchanged.
pub fn load_checkpoint(
    store: &mut ParamStore,
    path: &Path,
) -> Result<Option<HashMap<String, String>>> {
    Ok(read_into(store, path, &[], 0)?.1)
}

/// Loads the store's tensors and returns the `extra` tensors (each `[extra_len]`) in order.
#[allow(clippy::type_complexity)]
fn read_into(
    store: &mut ParamStore,
    path: &Path,
    extra: &[&str],
    extra_len: usize,
) -> Result<(Vec<Vec<f32>>, Option<HashMap<String, String>>)> {
    let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
    let unreadable = |e: safetensors::SafeTensorError| {
        checkpoint_err(
            path,
            safetensors_damage(&bytes).unwrap_or_else(|| format!("not a safetensors file: {e}")),
        )
    };
    let (_, header) = SafeTensors::read_metadata(&bytes).map_err(unreadable)?;
    let file = SafeTensors::deserialize(&bytes).map_err(unreadable)?;
    if let Some(missing) = extra.iter().find(|n| file.tensor(n).is_err()) {
        return Err(checkpoint_err(
            path,
            format!(
                "holds no `{missing}`: it is a model without its optimiser state (as \
                 `cargo xtask export-model` writes), so training cannot resume from it; resume \
                 from the run's checkpoint.safetensors, or start a new run"
            ),
        ));
    }
    let expected = store.param_entries().len() + store.buffer_entries().len() + extra.len();
    // Loading only the model from a training checkpoint skips the optimiser's tensors.
    let skipped = if extra.is_empty() {
        [ADAM_M, ADAM_V]
            .iter()
            .filter(|n| file.tensor(n).is_ok())
            .count()
    } else {
        0
    };
    if file.len() != expected + skipped {
        return Err(checkpoint_err(
            path,
            format!(
                "holds {} tensors, the model has {expected}",
                file.len() - skipped
            ),
        ));
    }
    // Decode everything first, so a bad tensor leaves the store untouched.
    let decode = |entries: &[nn::Entry]| -> Result<Vec<(usize, Vec<f32>)>> {
        entries
            .iter()
            .map(|e| {
                let t = file
                    .tensor(&e.name)
                    .map_err(|_| checkpoint_err(path, format!("tensor `{}` is missing", e.name)))?;
                if t.dtype() != Dtype::F32 {
                    return Err(checkpoint_err(
                        path,
                        format!("tensor `{}` is {:?}, expected F32", e.name, t.dtype()),
                    ));
                }
                if t.shape() != e.shape.as_slice() {
                    return Err(checkpoint_err(
                        path,
                        format!(
                            "tensor `{}` has shape {:?}, the model expects {:?}",
                            e.name,
                            t.shape(),
                            e.shape
                        ),
                    ));
                }
                let values = t
                    .data()
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .collect();
                Ok((e.offset, values))
            })
            .collect()
    };
    let params = decode(store.param_entries())?;
    let buffers = decode(store.buffer_entries())?;
    let extra_entries: Vec<nn::Entry> = extra
        .iter()
        .map(|name| nn::Entry {
            name: name.to_string(),
            shape: vec![extra_len],
            offset: 0,
            len: extra_len,
        })
        .collect();
    let extras = decode(&extra_entries)?
        .into_iter()
        .map(|(_, v)| v)
        .collect();
    for (offset, v) in params {
        store.values_mut()[offset..offset + v.len()].copy_from_slice(&v);
    }
    for (offset, v) in buffers {
        store.buffers_mut()[offset..offset + v.len()].copy_from_slice(&v);
    }
    Ok((extras, header.metadata().clone()))
}

/// The header metadata of a safetensors file, reading only the header: enough to decide what
/// network to build before loading its tensors.
pub(crate) fn read_metadata(path: &Path) -> Result<HashMap<String, String>> {
    use std::io::Read;
    let mut file = std::fs::File::open(path).map_err(|e| io_err(path, e))?;
    let mut len = [0u8; 8];
    file.read_exact(&mut len)
        .map_err(|e| checkpoint_err(path, format!("no safetensors header length: {e}")))?;
    let len = u64::from_le_bytes(len);
    // safetensors itself refuses headers over 100 MB; a checkpoint's is a few kB.
    if len > 100_000_000 {
        return Err(checkpoint_err(
            path,
            format!("header length {len} bytes is not plausible"),
        ));
    }
    let mut bytes = Vec::with_capacity(len as usize + 8);
    bytes.extend_from_slice(&len.to_le_bytes());
    file.take(len)
        .read_to_end(&mut bytes)
        .map_err(|e| io_err(path, e))?;
    if bytes.len() as u64 != len + 8 {
        return Err(checkpoint_err(
            path,
            format!("truncated: header declares {len} bytes, file ends sooner"),
        ));
    }
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..])
        .map_err(|e| checkpoint_err(path, format!("header is not JSON: {e}")))?;
    let Some(meta) = header.get("__metadata__").and_then(|m| m.as_object()) else {
        return Ok(HashMap::new());
    };
    Ok(meta
        .iter()
        .filter_map(|(k, v)| v.as_str().map(|s| (k.clone(), s.to_string())))
        .collect())
}
