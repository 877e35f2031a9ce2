//! PointNetGPD checkpoints in the safetensors format: every parameter and batch-norm running
//! statistic under its PyTorch-style name (see [`PointNetGpd`]), little-endian `f32`, and a
//! self-describing header: [`FORMAT_KEY`] = [`CHECKPOINT_FORMAT`] and [`CONFIG_KEY`] = the
//! [`PointNetGpdConfig`] as JSON, so a file loads without being told what it holds.
//!
//! Loading checks the format, then the configuration, then that the file holds exactly the
//! tensors that configuration builds, with the same shapes; any mismatch (another network, a
//! truncated or foreign file) is a [`PointNetGpdError::Checkpoint`] naming the file and what
//! differs. Writing goes through `cloud::io::write_file_atomically`, with the header's keys
//! sorted, so the same network always gives the same bytes. [`PointNetGpd::save_training`] adds
//! Adam's state for resuming.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use super::error::{PointNetGpdError, Result};
use super::model::{PointNetGpd, PointNetGpdConfig};

/// Version of the checkpoint layout; bumped when a tensor or configuration field changes meaning.
pub const CHECKPOINT_FORMAT: &str = "transsc-pointnetgpd-1";
/// Header metadata key of [`CHECKPOINT_FORMAT`].
pub const FORMAT_KEY: &str = "transsc.format";
/// Header metadata key of the JSON [`PointNetGpdConfig`].
pub const CONFIG_KEY: &str = "transsc.pointnetgpd.config";

fn bad(path: &Path, message: impl Into<String>) -> PointNetGpdError {
    PointNetGpdError::Checkpoint {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// `bytes` with the JSON header re-serialised with sorted keys (safetensors writes its
/// metadata map in random order).
fn with_sorted_header(bytes: Vec<u8>, path: &Path) -> Result<Vec<u8>> {
    let malformed = || bad(path, "the serialiser produced a malformed header");
    let n = bytes
        .get(..8)
        .and_then(|b| <[u8; 8]>::try_from(b).ok())
        .map(u64::from_le_bytes)
        .and_then(|n| usize::try_from(n).ok())
        .ok_or_else(malformed)?;
    let header = bytes.get(8..8 + n).ok_or_else(malformed)?;
    let value: serde_json::Value = serde_json::from_slice(header).map_err(|_| malformed())?;
    let mut sorted = serde_json::to_vec(&value).map_err(|_| malformed())?;
    sorted.resize(sorted.len().next_multiple_of(8), b' ');
    let mut out = Vec::with_capacity(bytes.len() + sorted.len());
    out.extend((sorted.len() as u64).to_le_bytes());
    out.extend(sorted);
    out.extend(&bytes[8 + n..]);
    Ok(out)
}

const ADAM_M: &str = "optimizer.exp_avg";
const ADAM_V: &str = "optimizer.exp_avg_sq";
const ADAM_STEP: &str = "optimizer.step";

fn to_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

impl PointNetGpd {
    /// Writes the network's weights and running statistics to `path` (safetensors), atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        self.write(path, false, HashMap::new())
    }

    /// [`save`](Self::save) plus Adam's moments (tensors `optimizer.exp_avg`,
    /// `optimizer.exp_avg_sq`, store layout) and step count (`optimizer.step`), and `extra`
    /// header entries (the training loop's progress), so training resumes bit-identically with
    /// [`load_training`](Self::load_training).
    pub fn save_training(&self, path: &Path, extra: HashMap<String, String>) -> Result<()> {
        self.write(path, true, extra)
    }

    fn write(&self, path: &Path, optimizer: bool, extra: HashMap<String, String>) -> Result<()> {
        let store = self.store();
        let mut tensors: Vec<(String, Vec<usize>, Vec<u8>)> = store
            .param_entries()
            .iter()
            .map(|e| (e, store.values()))
            .chain(store.buffer_entries().iter().map(|e| (e, store.buffers())))
            .map(|(e, array)| {
                let bytes = to_bytes(&array[e.offset..e.offset + e.len]);
                (e.name.clone(), e.shape.clone(), bytes)
            })
            .collect();
        let mut metadata = extra;
        if optimizer {
            let adam = self.adam();
            for (name, v) in [(ADAM_M, adam.exp_avg()), (ADAM_V, adam.exp_avg_sq())] {
                tensors.push((name.to_string(), vec![v.len()], to_bytes(v)));
            }
            metadata.insert(ADAM_STEP.to_string(), adam.step_count().to_string());
        }
        let views = tensors
            .iter()
            .map(|(name, shape, bytes)| {
                TensorView::new(Dtype::F32, shape.clone(), bytes)
                    .map(|v| (name.as_str(), v))
                    .map_err(|e| bad(path, format!("tensor `{name}`: {e}")))
            })
            .collect::<Result<Vec<_>>>()?;
        let config = serde_json::to_string(self.config())
            .map_err(|e| bad(path, format!("configuration: {e}")))?;
        metadata.insert(FORMAT_KEY.to_string(), CHECKPOINT_FORMAT.to_string());
        metadata.insert(CONFIG_KEY.to_string(), config);
        let bytes = safetensors::serialize(views, Some(metadata))
            .map_err(|e| bad(path, format!("serialising: {e}")))?;
        let bytes = with_sorted_header(bytes, path)?;
        cloud::io::write_file_atomically(path, |w| w.write_all(&bytes))?;
        Ok(())
    }

    /// Reads a checkpoint written by [`save`](Self::save) or
    /// [`save_training`](Self::save_training): builds the network its header describes and
    /// loads every weight and running statistic into it. Evaluation gives the saved network's
    /// outputs bit for bit; the optimiser starts fresh.
    pub fn load(path: &Path) -> Result<PointNetGpd> {
        Ok(Self::read(path, false)?.0)
    }

    /// Reads a checkpoint written by [`save_training`](Self::save_training): the network, its
    /// Adam state, and the header's other entries (the `extra` given when saving).
    pub fn load_training(path: &Path) -> Result<(PointNetGpd, HashMap<String, String>)> {
        Self::read(path, true)
    }

    fn read(path: &Path, optimizer: bool) -> Result<(PointNetGpd, HashMap<String, String>)> {
        let bytes = std::fs::read(path).map_err(|source| PointNetGpdError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let (_, header) = SafeTensors::read_metadata(&bytes)
            .map_err(|e| bad(path, format!("not a readable safetensors header: {e}")))?;
        let mut metadata = header.metadata().clone().unwrap_or_default();
        match metadata.remove(FORMAT_KEY) {
            Some(f) if f == CHECKPOINT_FORMAT => {}
            Some(f) => {
                return Err(bad(
                    path,
                    format!("format {f:?}; this build reads {CHECKPOINT_FORMAT:?}"),
                ));
            }
            None => {
                return Err(bad(
                    path,
                    format!("no `{FORMAT_KEY}` in the header: not a PointNetGPD checkpoint"),
                ));
            }
        }
        let json = metadata
            .remove(CONFIG_KEY)
            .ok_or_else(|| bad(path, format!("no `{CONFIG_KEY}` in the header")))?;
        let config: PointNetGpdConfig = serde_json::from_str(&json).map_err(|e| {
            bad(
                path,
                format!("`{CONFIG_KEY}` is not a PointNetGPD configuration: {e}"),
            )
        })?;
        config
            .validate()
            .map_err(|e| bad(path, format!("`{CONFIG_KEY}`: {e}")))?;
        let mut net = PointNetGpd::new(config, 0)?;
        let file =
            SafeTensors::deserialize(&bytes).map_err(|e| bad(path, format!("contents: {e}")))?;
        let has_optimizer = file.tensor(ADAM_M).is_ok() || file.tensor(ADAM_V).is_ok();
        if optimizer && !has_optimizer {
            return Err(bad(
                path,
                "holds no optimiser state (written by `save`, not `save_training`)",
            ));
        }
        let store = net.store_mut();
        let n_params = store.num_params();
        let expected = store.param_entries().len()
            + store.buffer_entries().len()
            + if has_optimizer { 2 } else { 0 };
        if file.len() != expected {
            return Err(bad(
                path,
                format!(
                    "holds {} tensors, the configured network has {expected}",
                    file.len()
                ),
            ));
        }
        let decode = |name: &str, shape: &[usize]| -> Result<Vec<f32>> {
            let t = file
                .tensor(name)
                .map_err(|_| bad(path, format!("tensor `{name}` is missing")))?;
            if t.dtype() != Dtype::F32 || t.shape() != shape {
                return Err(bad(
                    path,
                    format!(
                        "tensor `{name}` is {:?} {:?}, the network expects F32 {shape:?}",
                        t.dtype(),
                        t.shape(),
                    ),
                ));
            }
            Ok(t.data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect())
        };
        let params = store
            .param_entries()
            .iter()
            .map(|e| Ok((e.offset, decode(&e.name, &e.shape)?)))
            .collect::<Result<Vec<_>>>()?;
        let buffers = store
            .buffer_entries()
            .iter()
            .map(|e| Ok((e.offset, decode(&e.name, &e.shape)?)))
            .collect::<Result<Vec<_>>>()?;
        let adam = if optimizer {
            let m = decode(ADAM_M, &[n_params])?;
            let v = decode(ADAM_V, &[n_params])?;
            let step = metadata
                .remove(ADAM_STEP)
                .ok_or_else(|| bad(path, format!("no `{ADAM_STEP}` in the header")))?;
            let step = step.parse::<u64>().map_err(|_| {
                bad(
                    path,
                    format!("`{ADAM_STEP}` = {step:?} is not a step count"),
                )
            })?;
            Some(nn::Adam::from_state(net.adam().config, m, v, step)?)
        } else {
            metadata.remove(ADAM_STEP);
            None
        };
        let store = net.store_mut();
        for (offset, v) in params {
            store.values_mut()[offset..offset + v.len()].copy_from_slice(&v);
        }
        for (offset, v) in buffers {
            store.buffers_mut()[offset..offset + v.len()].copy_from_slice(&v);
        }
        if let Some(adam) = adam {
            *net.adam_mut() = adam;
        }
        Ok((net, metadata))
    }
}
