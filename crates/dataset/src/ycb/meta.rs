//! The `-meta.mat` file of a YCB-Video frame: read with `matfile`, written with
//! `matrw` (MAT v5, zlib-compressed elements, as the dataset's own files).
//!
//! Fields used (MATLAB is column-major, so element `(r, c, k)` of an `R×C×K`
//! array is at `r + R·c + R·C·k`):
//!
//! - `cls_indexes` (N×1): the class index of each annotated object, 1-based
//!   into YCB-Video's `classes.txt`; the same values appear in `-label.png`.
//! - `poses` (3×4×N; 3×4 when N = 1): `[R | t]` of each object,
//!   `camera_from_object`, so `p_camera = R·p_object + t`, metres.
//! - `intrinsic_matrix` (3×3): `[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`, pixels.
//! - `factor_depth` (1×1): depth PNG value per metre (10000 in YCB-Video).
//!
//! Other variables (`vertmap`, `center`, `rotation_translation_matrix`) are
//! ignored when reading and not written.

use std::path::Path;

use cloud::io::write_file_atomically;
use matrw::{MatFile, MatVariable, MatlabType, NumericArray};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::error::{DatasetError, Result};

/// Largest deviation of `RᵀR` from the identity accepted for a pose rotation.
/// YCB-Video's poses are stored in single precision-ish accuracy; 1e-4 admits
/// them and refuses anything that is not a rotation.
pub const ROTATION_TOLERANCE: f64 = 1e-4;

/// Length of the MAT header's descriptive text; the rest of the 128-byte
/// header is version and endianness.
const MAT_HEADER_TEXT_LEN: usize = 116;

/// A `3×4` `[R | t]` matrix stored row-major: `m[r][c]`.
pub type PoseMatrix = [[f64; 4]; 3];

/// The parsed fields of a `-meta.mat` file.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameMeta {
    /// Class index of each object (1-based, as the label image's values).
    pub cls_indexes: Vec<u32>,
    /// `camera_from_object` of each object, in `cls_indexes` order.
    pub poses: Vec<PoseMatrix>,
    /// Row-major 3×3 camera matrix, pixels.
    pub intrinsic_matrix: [[f64; 3]; 3],
    /// Depth PNG value per metre.
    pub factor_depth: f64,
}

impl FrameMeta {
    /// Object `i`'s pose as an isometry (f32, metres): `p_camera = pose · p_object`.
    /// Errors when the rotation block is not orthonormal within
    /// [`ROTATION_TOLERANCE`] with determinant +1.
    pub fn camera_from_object(&self, i: usize) -> Result<Isometry3<f32>> {
        let m = self.poses.get(i).ok_or_else(|| {
            DatasetError::invalid(
                "object index",
                format!("{i} is beyond the {} poses", self.poses.len()),
            )
        })?;
        pose_to_isometry(m).ok_or_else(|| DatasetError::InvalidParameter {
            name: "poses",
            message: format!("pose {i} is not a rigid transform: {m:?}"),
        })
    }
}

/// `[R | t]` to an isometry, or `None` when `R` is not a proper rotation.
pub fn pose_to_isometry(m: &PoseMatrix) -> Option<Isometry3<f32>> {
    let r = Matrix3::from_fn(|i, j| m[i][j]);
    let t = Vector3::new(m[0][3], m[1][3], m[2][3]);
    let finite = r.iter().chain(t.iter()).all(|x| x.is_finite());
    let orthonormal = (r.transpose() * r - Matrix3::identity()).abs().max() <= ROTATION_TOLERANCE;
    if !(finite && orthonormal && r.determinant() > 0.0) {
        return None;
    }
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Some(Isometry3::from_parts(
        Translation3::from(t.cast::<f32>()),
        q.cast::<f32>(),
    ))
}

/// `[R | t]` of an isometry.
pub fn isometry_to_pose(iso: &Isometry3<f32>) -> PoseMatrix {
    let r = iso.rotation.to_rotation_matrix();
    let t = iso.translation.vector;
    let mut m = [[0.0; 4]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().take(3).enumerate() {
            *x = r[(i, j)] as f64;
        }
        row[3] = t[i] as f64;
    }
    m
}

/// Reads and checks a `-meta.mat` file.
pub fn read_meta(path: &Path) -> Result<FrameMeta> {
    let bytes = std::fs::read(path).map_err(|e| DatasetError::io(path, e))?;
    parse_meta(&bytes, path)
}

/// Parses `-meta.mat` bytes; `path` is only used in errors.
pub fn parse_meta(bytes: &[u8], path: &Path) -> Result<FrameMeta> {
    let mat = matfile::MatFile::parse(bytes).map_err(|e| DatasetError::Mat {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let field = |name: &str| -> Result<(Vec<usize>, Vec<f64>)> {
        let array = mat
            .find_by_name(name)
            .ok_or_else(|| DatasetError::MissingField {
                path: path.to_path_buf(),
                field: name.to_string(),
            })?;
        let values = real_as_f64(array.data()).ok_or_else(|| {
            DatasetError::bad_field(path, name, "a real numeric array", "complex data")
        })?;
        Ok((array.size().clone(), values))
    };

    let (dims, cls) = field("cls_indexes")?;
    let n = cls.len();
    if dims.iter().filter(|&&d| d != 1).count() > 1 {
        return Err(DatasetError::bad_field(
            path,
            "cls_indexes",
            "an N×1 vector",
            format!("{dims:?}"),
        ));
    }
    let cls_indexes = cls
        .iter()
        .map(|&c| {
            if c.fract() == 0.0 && (1.0..=255.0).contains(&c) {
                Ok(c as u32)
            } else {
                Err(DatasetError::bad_field(
                    path,
                    "cls_indexes",
                    "integers in 1..=255 (label image values)",
                    c.to_string(),
                ))
            }
        })
        .collect::<Result<Vec<u32>>>()?;

    let (dims, poses_raw) = field("poses")?;
    let dims_ok = match dims.as_slice() {
        [3, 4] => n == 1,
        [3, 4, k] => *k == n,
        _ => false,
    };
    if !dims_ok || poses_raw.len() != 12 * n {
        return Err(DatasetError::bad_field(
            path,
            "poses",
            format!("3×4×{n} (one [R|t] per cls_indexes entry)"),
            format!("{dims:?}"),
        ));
    }
    let poses = (0..n)
        .map(|k| {
            let mut m = [[0.0; 4]; 3];
            for (r, row) in m.iter_mut().enumerate() {
                for (c, x) in row.iter_mut().enumerate() {
                    *x = poses_raw[r + 3 * c + 12 * k];
                }
            }
            m
        })
        .collect::<Vec<_>>();
    for (k, m) in poses.iter().enumerate() {
        if pose_to_isometry(m).is_none() {
            return Err(DatasetError::bad_field(
                path,
                "poses",
                "[R|t] with R a rotation (RᵀR = I, det = +1)",
                format!("pose {k} = {m:?}"),
            ));
        }
    }

    let (dims, k_raw) = field("intrinsic_matrix")?;
    if dims != [3, 3] || k_raw.len() != 9 {
        return Err(DatasetError::bad_field(
            path,
            "intrinsic_matrix",
            "3×3",
            format!("{dims:?}"),
        ));
    }
    let mut intrinsic_matrix = [[0.0; 3]; 3];
    for (r, row) in intrinsic_matrix.iter_mut().enumerate() {
        for (c, x) in row.iter_mut().enumerate() {
            *x = k_raw[r + 3 * c];
        }
    }
    let [[fx, s, cx], [z, fy, cy], bottom] = intrinsic_matrix;
    let pinhole = fx > 0.0
        && fy > 0.0
        && s == 0.0
        && z == 0.0
        && bottom == [0.0, 0.0, 1.0]
        && cx.is_finite()
        && cy.is_finite()
        && fx.is_finite()
        && fy.is_finite();
    if !pinhole {
        return Err(DatasetError::bad_field(
            path,
            "intrinsic_matrix",
            "[[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0",
            format!("{intrinsic_matrix:?}"),
        ));
    }

    let (_, factor) = field("factor_depth")?;
    let factor_depth = match factor.as_slice() {
        [f] if f.is_finite() && *f > 0.0 => *f,
        other => {
            return Err(DatasetError::bad_field(
                path,
                "factor_depth",
                "one positive number",
                format!("{other:?}"),
            ));
        }
    };

    Ok(FrameMeta {
        cls_indexes,
        poses,
        intrinsic_matrix,
        factor_depth,
    })
}

fn real_as_f64(data: &matfile::NumericData) -> Option<Vec<f64>> {
    use matfile::NumericData as D;
    fn conv<T: Copy + Into<f64>>(real: &[T], imag: &Option<Vec<T>>) -> Option<Vec<f64>> {
        if imag.is_some() {
            return None;
        }
        Some(real.iter().map(|&x| x.into()).collect())
    }
    match data {
        D::Int8 { real, imag } => conv(real, imag),
        D::UInt8 { real, imag } => conv(real, imag),
        D::Int16 { real, imag } => conv(real, imag),
        D::UInt16 { real, imag } => conv(real, imag),
        D::Int32 { real, imag } => conv(real, imag),
        D::UInt32 { real, imag } => conv(real, imag),
        D::Single { real, imag } => conv(real, imag),
        D::Double { real, imag } => conv(real, imag),
        // 64-bit integers have no lossless f64; none of the fields needs them.
        D::Int64 { imag: None, real } => Some(real.iter().map(|&x| x as f64).collect()),
        D::UInt64 { imag: None, real } => Some(real.iter().map(|&x| x as f64).collect()),
        _ => None,
    }
}

fn mat_err(path: &Path, message: impl std::fmt::Display) -> DatasetError {
    DatasetError::Mat {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

fn numeric(path: &Path, dims: Vec<usize>, values: Vec<f64>) -> Result<MatVariable> {
    NumericArray::new(dims, MatlabType::F64(values), None)
        .map(MatVariable::NumericArray)
        .map_err(|e| mat_err(path, format!("{e:?}")))
}

/// Writes `meta` as a compressed MAT v5 file, atomically and deterministically
/// (the header's creation date, which matrw fills with the clock, is replaced
/// by a fixed text). The written bytes are parsed back before the rename, and
/// a file that does not reproduce `meta` exactly is an error.
pub fn write_meta(path: &Path, meta: &FrameMeta) -> Result<()> {
    let n = meta.cls_indexes.len();
    if meta.poses.len() != n {
        return Err(DatasetError::invalid(
            "poses",
            format!("{} poses for {n} cls_indexes", meta.poses.len()),
        ));
    }
    let mut mat = MatFile::new();
    mat.insert(
        "cls_indexes",
        numeric(
            path,
            vec![n, 1],
            meta.cls_indexes.iter().map(|&c| c as f64).collect(),
        )?,
    );
    let mut poses = vec![0.0; 12 * n];
    for (k, m) in meta.poses.iter().enumerate() {
        for (r, row) in m.iter().enumerate() {
            for (c, x) in row.iter().enumerate() {
                poses[r + 3 * c + 12 * k] = *x;
            }
        }
    }
    mat.insert("poses", numeric(path, vec![3, 4, n], poses)?);
    let mut k = vec![0.0; 9];
    for (r, row) in meta.intrinsic_matrix.iter().enumerate() {
        for (c, x) in row.iter().enumerate() {
            k[r + 3 * c] = *x;
        }
    }
    mat.insert("intrinsic_matrix", numeric(path, vec![3, 3], k)?);
    mat.insert(
        "factor_depth",
        numeric(path, vec![1, 1], vec![meta.factor_depth])?,
    );

    // matrw only writes to a path (and drops I/O errors), so it writes a scratch file beside
    // the target, named after this process so that a later run removes it if this one is
    // killed, and the bytes are checked afterwards.
    let (scratch_handle, scratch) =
        cloud::io::TempFileBeside::create(path).map_err(|e| DatasetError::io(path, e))?;
    drop(scratch_handle);
    let scratch_file = scratch.path().to_path_buf();
    let scratch_str = scratch_file
        .to_str()
        .ok_or_else(|| mat_err(path, "directory path is not UTF-8 (matrw needs a str path)"))?;
    matrw::save_matfile_v7(scratch_str, mat, true).map_err(|e| mat_err(path, format!("{e:?}")))?;
    let mut bytes = std::fs::read(&scratch_file).map_err(|e| DatasetError::io(&scratch_file, e))?;
    drop(scratch);
    if bytes.len() < 128 {
        return Err(mat_err(path, "matrw wrote a truncated file"));
    }
    let text = format!(
        "MATLAB 5.0 MAT-file, written by transsc-dataset {}",
        env!("CARGO_PKG_VERSION")
    );
    let mut header = [b' '; MAT_HEADER_TEXT_LEN];
    header[..text.len()].copy_from_slice(text.as_bytes());
    bytes[..MAT_HEADER_TEXT_LEN].copy_from_slice(&header);
    let back = parse_meta(&bytes, path)?;
    if &back != meta {
        return Err(mat_err(
            path,
            "written file does not read back to the same fields",
        ));
    }
    write_file_atomically(path, |out| out.write_all(&bytes))?;
    Ok(())
}
