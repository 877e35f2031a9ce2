//! The parameter store: every trainable value in one `Vec<f32>`, every gradient in a second of
//! the same layout, and non-trainable state (BatchNorm running statistics) in a third.
//!
//! The gradient array is allocated on first use (a backward pass, an optimiser step, or a
//! read through [`ParamStore::grads`]), all zeros: a network that only runs inference never
//! pays for a second copy of its weights.
//!
//! One contiguous layout is what lets the optimiser be a single loop and a checkpoint be three
//! flat arrays plus a table of names. Layers hold [`Param`]/[`Buffer`] handles (offset and
//! length) instead of references, so a model can borrow the store's halves separately: read
//! weights while writing their gradients.
//!
//! Initial values come from the store's seed: each tensor draws from its own ChaCha8 stream
//! chosen by its name, so adding a layer does not change the initial values of the others.

use crate::error::{NnError, Result, checked_product};
use crate::init::Init;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::collections::HashMap;
use std::ops::Range;
use std::sync::OnceLock;

/// A trainable tensor's place in a [`ParamStore`]'s value and gradient buffers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Param {
    offset: usize,
    len: usize,
}

/// A non-trainable tensor's place in a [`ParamStore`]'s buffer array.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Buffer {
    offset: usize,
    len: usize,
}

macro_rules! handle_methods {
    ($t:ty, $what:literal) => {
        impl $t {
            /// Index range of this tensor in its array.
            pub fn range(&self) -> Range<usize> {
                self.offset..self.offset + self.len
            }
            /// First index in its array.
            pub fn offset(&self) -> usize {
                self.offset
            }
            /// Number of values.
            pub fn len(&self) -> usize {
                self.len
            }
            /// Whether the tensor holds no values.
            pub fn is_empty(&self) -> bool {
                self.len == 0
            }
            /// This tensor's values within `array` (a store's values, gradients or buffers).
            pub fn of<'a>(&self, array: &'a [f32]) -> Result<&'a [f32]> {
                array.get(self.range()).ok_or(self.foreign(array.len()))
            }
            /// This tensor's values within `array`, mutably.
            pub fn of_mut<'a>(&self, array: &'a mut [f32]) -> Result<&'a mut [f32]> {
                let n = array.len();
                array.get_mut(self.range()).ok_or(self.foreign(n))
            }
            /// Mutable views of several distinct tensors' slices of one array (e.g. a weight's
            /// and a bias's gradients), for layers whose backward writes more than one.
            pub fn disjoint_mut<const K: usize>(
                array: &mut [f32],
                handles: [Self; K],
            ) -> Result<[&mut [f32]; K]> {
                let n = array.len();
                let ranges = handles.map(|h| h.range());
                array.get_disjoint_mut(ranges).map_err(|_| {
                    match handles.iter().find(|h| h.offset + h.len > n) {
                        Some(h) => h.foreign(n),
                        None => NnError::InvalidParameter {
                            op: "disjoint_mut",
                            name: $what,
                            message: "the same tensor was passed twice".into(),
                        },
                    }
                })
            }
            fn foreign(&self, store_len: usize) -> NnError {
                NnError::ForeignHandle {
                    what: $what,
                    offset: self.offset,
                    len: self.len,
                    store_len,
                }
            }
        }
    };
}
handle_methods!(Param, "param");
handle_methods!(Buffer, "buffer");

/// Mutable views of several distinct parameters' slices of one array; see
/// [`Param::disjoint_mut`].
pub fn disjoint_mut<const K: usize>(
    array: &mut [f32],
    params: [Param; K],
) -> Result<[&mut [f32]; K]> {
    Param::disjoint_mut(array, params)
}

/// One named tensor of the store.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// Dotted name, e.g. `encoder.fc1.weight`.
    pub name: String,
    /// Shape (PyTorch's layout for the tensor of the same name).
    pub shape: Vec<usize>,
    /// First index in its array.
    pub offset: usize,
    /// Number of values (product of `shape`).
    pub len: usize,
}

#[derive(Clone, Copy, Debug)]
enum Slot {
    Param(usize),
    Buffer(usize),
}

/// The three arrays of a store, borrowed separately.
pub struct StoreParts<'a> {
    /// Trainable values.
    pub values: &'a mut [f32],
    /// Their gradients (same layout as `values`).
    pub grads: &'a mut [f32],
    /// Non-trainable state.
    pub buffers: &'a mut [f32],
}

/// All parameters, gradients and buffers of a model.
#[derive(Clone, Debug)]
pub struct ParamStore {
    seed: u64,
    values: Vec<f32>,
    /// Unset until something needs gradients; then `values.len()` long.
    grads: OnceLock<Vec<f32>>,
    buffers: Vec<f32>,
    params: Vec<Entry>,
    buffer_entries: Vec<Entry>,
    names: HashMap<String, Slot>,
}

/// 64-bit FNV-1a: picks each tensor's random stream from its name.
fn stream_of(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

impl ParamStore {
    /// An empty store whose initialisers draw from `seed`.
    pub fn new(seed: u64) -> Self {
        ParamStore {
            seed,
            values: Vec::new(),
            grads: OnceLock::new(),
            buffers: Vec::new(),
            params: Vec::new(),
            buffer_entries: Vec::new(),
            names: HashMap::new(),
        }
    }

    /// The seed initial values are drawn from.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    fn fill_new(&self, name: &str, shape: &[usize], init: Init) -> Result<Vec<f32>> {
        if self.names.contains_key(name) {
            return Err(NnError::DuplicateName { name: name.into() });
        }
        let len = checked_product("ParamStore::add", "shape", shape)?;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(stream_of(name));
        let mut v = vec![0.0; len];
        init.fill(&mut v, shape, &mut rng)?;
        Ok(v)
    }

    /// Registers a trainable tensor, initialised by `init`; its gradient starts at zero.
    pub fn add_param(&mut self, name: &str, shape: &[usize], init: Init) -> Result<Param> {
        let v = self.fill_new(name, shape, init)?;
        let p = Param {
            offset: self.values.len(),
            len: v.len(),
        };
        self.values.extend_from_slice(&v);
        let n = self.values.len();
        if let Some(g) = self.grads.get_mut() {
            g.resize(n, 0.0);
        }
        self.names
            .insert(name.into(), Slot::Param(self.params.len()));
        self.params.push(Entry {
            name: name.into(),
            shape: shape.to_vec(),
            offset: p.offset,
            len: p.len,
        });
        Ok(p)
    }

    /// Registers a non-trainable tensor (running statistics and the like).
    pub fn add_buffer(&mut self, name: &str, shape: &[usize], init: Init) -> Result<Buffer> {
        let v = self.fill_new(name, shape, init)?;
        let b = Buffer {
            offset: self.buffers.len(),
            len: v.len(),
        };
        self.buffers.extend_from_slice(&v);
        self.names
            .insert(name.into(), Slot::Buffer(self.buffer_entries.len()));
        self.buffer_entries.push(Entry {
            name: name.into(),
            shape: shape.to_vec(),
            offset: b.offset,
            len: b.len,
        });
        Ok(b)
    }

    /// The trainable tensor registered as `name`.
    pub fn param(&self, name: &str) -> Result<Param> {
        match self.names.get(name) {
            Some(Slot::Param(i)) => {
                let e = &self.params[*i];
                Ok(Param {
                    offset: e.offset,
                    len: e.len,
                })
            }
            _ => Err(NnError::UnknownName { name: name.into() }),
        }
    }

    /// The buffer registered as `name`.
    pub fn buffer(&self, name: &str) -> Result<Buffer> {
        match self.names.get(name) {
            Some(Slot::Buffer(i)) => {
                let e = &self.buffer_entries[*i];
                Ok(Buffer {
                    offset: e.offset,
                    len: e.len,
                })
            }
            _ => Err(NnError::UnknownName { name: name.into() }),
        }
    }

    /// Trainable tensors in registration order.
    pub fn param_entries(&self) -> &[Entry] {
        &self.params
    }

    /// Buffers in registration order.
    pub fn buffer_entries(&self) -> &[Entry] {
        &self.buffer_entries
    }

    /// Number of trainable values.
    pub fn num_params(&self) -> usize {
        self.values.len()
    }

    /// A parameter's values.
    pub fn value(&self, p: Param) -> Result<&[f32]> {
        p.of(&self.values)
    }
    /// A parameter's values, mutably.
    pub fn value_mut(&mut self, p: Param) -> Result<&mut [f32]> {
        p.of_mut(&mut self.values)
    }
    /// A parameter's gradient (zeros if no backward pass has run).
    pub fn grad(&self, p: Param) -> Result<&[f32]> {
        p.of(self.grads())
    }
    /// A parameter's gradient, mutably.
    pub fn grad_mut(&mut self, p: Param) -> Result<&mut [f32]> {
        p.of_mut(self.grads_mut())
    }
    /// A buffer's values.
    pub fn buffer_values(&self, b: Buffer) -> Result<&[f32]> {
        b.of(&self.buffers)
    }
    /// A buffer's values, mutably.
    pub fn buffer_values_mut(&mut self, b: Buffer) -> Result<&mut [f32]> {
        b.of_mut(&mut self.buffers)
    }

    /// All trainable values, in layout order.
    pub fn values(&self) -> &[f32] {
        &self.values
    }
    /// All trainable values, mutably (loading a checkpoint).
    pub fn values_mut(&mut self) -> &mut [f32] {
        &mut self.values
    }
    /// All gradients, in the layout of [`values`](Self::values); allocates them (zeros) if
    /// nothing has yet.
    pub fn grads(&self) -> &[f32] {
        self.grads.get_or_init(|| vec![0.0; self.values.len()])
    }
    /// All gradients, mutably; allocates them (zeros) if nothing has yet.
    pub fn grads_mut(&mut self) -> &mut [f32] {
        if self.grads.get().is_none() {
            self.grads = OnceLock::from(vec![0.0; self.values.len()]);
        }
        // Set just above, so `get_mut` finds it.
        self.grads
            .get_mut()
            .map(Vec::as_mut_slice)
            .unwrap_or_default()
    }
    /// Whether the gradient array exists yet (it is allocated on first use).
    pub fn has_grads(&self) -> bool {
        self.grads.get().is_some()
    }
    /// Frees the gradient array (an inference-only network after loading a training
    /// checkpoint); the next use allocates it again, all zeros.
    pub fn release_grads(&mut self) {
        self.grads = OnceLock::new();
    }
    /// All buffers.
    pub fn buffers(&self) -> &[f32] {
        &self.buffers
    }
    /// All buffers, mutably.
    pub fn buffers_mut(&mut self) -> &mut [f32] {
        &mut self.buffers
    }
    /// Values and gradients at once: read weights while accumulating their gradients.
    pub fn values_and_grads_mut(&mut self) -> (&[f32], &mut [f32]) {
        self.grads_mut();
        let grads = self
            .grads
            .get_mut()
            .map(Vec::as_mut_slice)
            .unwrap_or_default();
        (&self.values, grads)
    }
    /// Values and buffers at once, without touching (or allocating) the gradients: what a
    /// forward pass that updates running statistics needs.
    pub fn values_and_buffers_mut(&mut self) -> (&[f32], &mut [f32]) {
        (&self.values, &mut self.buffers)
    }
    /// All three arrays at once.
    pub fn parts_mut(&mut self) -> StoreParts<'_> {
        self.grads_mut();
        let grads = self
            .grads
            .get_mut()
            .map(Vec::as_mut_slice)
            .unwrap_or_default();
        StoreParts {
            values: &mut self.values,
            grads,
            buffers: &mut self.buffers,
        }
    }

    /// Sets every gradient to zero; backward passes add into gradients, so call this before each.
    /// Gradients not yet allocated already read as zeros and stay unallocated. Runs on the
    /// current rayon pool: at the paper's sizes this is a 100 MiB fill.
    pub fn zero_grad(&mut self) {
        if let Some(g) = self.grads.get_mut() {
            g.par_chunks_mut(1 << 16).for_each(|c| c.fill(0.0));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_names_and_handles() {
        let mut s = ParamStore::new(3);
        let w = s
            .add_param("fc.weight", &[4, 3], Init::TorchDefault)
            .unwrap();
        let b = s.add_param("fc.bias", &[4], Init::Ones).unwrap();
        let rm = s.add_buffer("bn.running_mean", &[4], Init::Zeros).unwrap();
        assert_eq!((w.offset(), w.len(), b.offset(), b.len()), (0, 12, 12, 4));
        assert_eq!(s.num_params(), 16);
        assert_eq!(s.grads().len(), 16);
        assert_eq!(s.param("fc.bias").unwrap(), b);
        assert_eq!(s.buffer("bn.running_mean").unwrap(), rm);
        assert!(matches!(
            s.param("bn.running_mean"),
            Err(NnError::UnknownName { .. })
        ));
        assert!(matches!(
            s.add_param("fc.bias", &[1], Init::Zeros),
            Err(NnError::DuplicateName { .. })
        ));
        assert_eq!(s.value(b).unwrap(), &[1.0; 4]);
        let [gw, gb] = disjoint_mut(s.grads_mut(), [w, b]).unwrap();
        gw[0] = 1.0;
        gb[0] = 2.0;
        assert_eq!(s.grads()[0], 1.0);
        assert_eq!(s.grads()[12], 2.0);
        assert_err!(
            disjoint_mut(s.grads_mut(), [w, w]),
            crate::NnError::InvalidParameter { .. }
        );
        s.zero_grad();
        assert!(s.grads().iter().all(|&g| g == 0.0));
        let other = ParamStore::new(3);
        assert!(matches!(other.value(w), Err(NnError::ForeignHandle { .. })));
    }

    #[test]
    fn gradients_are_allocated_on_first_use_and_read_as_zeros() {
        let mut s = ParamStore::new(5);
        let w = s.add_param("w", &[3, 2], Init::TorchDefault).unwrap();
        s.add_buffer("b", &[2], Init::Zeros).unwrap();
        s.zero_grad();
        s.values_and_buffers_mut().1[0] = 4.0;
        assert!(
            !s.has_grads(),
            "zero_grad and buffer updates allocate no gradients"
        );
        assert_eq!(s.grad(w).unwrap(), &[0.0; 6]);
        assert!(s.has_grads());
        s.release_grads();
        s.values_and_grads_mut().1[1] = 2.0;
        // A parameter registered after the gradients exist gets its own zeros.
        let v = s.add_param("v", &[4], Init::Ones).unwrap();
        assert_eq!(s.grads().len(), 10);
        assert_eq!(s.grad(w).unwrap()[1], 2.0);
        assert_eq!(s.grad(v).unwrap(), &[0.0; 4]);
        s.release_grads();
        assert!(!s.has_grads());
        assert_eq!(s.parts_mut().grads.len(), 10);
    }

    #[test]
    fn initial_values_depend_on_seed_and_name_not_on_order() {
        let mut a = ParamStore::new(11);
        a.add_param("x", &[8, 8], Init::TorchDefault).unwrap();
        let ya = a.add_param("y", &[8, 8], Init::TorchDefault).unwrap();
        let mut b = ParamStore::new(11);
        let yb = b.add_param("y", &[8, 8], Init::TorchDefault).unwrap();
        assert_eq!(a.value(ya).unwrap(), b.value(yb).unwrap());
        let mut c = ParamStore::new(12);
        let yc = c.add_param("y", &[8, 8], Init::TorchDefault).unwrap();
        assert_ne!(c.value(yc).unwrap(), b.value(yb).unwrap());
        let x = a.param("x").unwrap();
        assert_ne!(a.value(x).unwrap(), a.value(ya).unwrap());
    }
}
