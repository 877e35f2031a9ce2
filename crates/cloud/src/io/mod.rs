//! Reading and writing point clouds and triangle meshes.
//!
//! The entry points dispatch on the file extension (case-insensitive):
//!
//! | extension | read cloud | read mesh | write cloud | write mesh |
//! |---|---|---|---|---|
//! | `.ply` | `vertex` element | vertices + faces | ascii, binary LE (default), binary BE | binary LE |
//! | `.pcd` | `x y z [normal_x normal_y normal_z] [rgb\|rgba]` | – | ascii, binary (default), binary_compressed | – |
//! | `.npy` | N×3 or N×6 (xyz + normals) | – | N×3 `<f4` | – |
//! | `.xyz` `.txt` | `x y z [nx ny nz \| r g b]` lines (decided by the values, [`xyz`]) | – | ascii | – |
//! | `.xyzn` | `x y z nx ny nz` lines | – | ascii (normals required) | – |
//! | `.xyzrgb` | `x y z r g b` lines | – | ascii, `[0, 1]` colours (required) | – |
//! | `.pts` | `[count]` then `x y z [i] [r g b]` lines | – | ascii | – |
//! | `.obj` | every `v` record | tobj, triangulated | – | ascii |
//! | `.stl` | de-duplicated vertices | ascii (every `solid`) or binary | – | binary |
//!
//! Coordinates are whatever the file holds; the crate's convention is metres,
//! and nothing here rescales. Colours are `[0, 1]` floats in memory and 8-bit
//! channels in PLY, PCD and PTS files.
//!
//! Non-finite points, one policy for every format: a point with a NaN or
//! infinite coordinate is **dropped and counted**. [`read_point_cloud`] drops
//! them (what Open3D's `read_point_cloud` does with `remove_nan_points=True,
//! remove_infinite_points=True`, and PCL's `removeNaNFromPointCloud`);
//! [`read_point_cloud_reporting`] also says how many, for callers that must
//! report it. Organized PCD files mark missing depth with NaN, and ascii PLY,
//! PCD, XYZ and PTS may spell them `nan`, `inf`, `-inf` (any case). STL and
//! OBJ meshes reject non-finite vertices instead (a triangle cannot lose a
//! corner). The format modules ([`pcd`], [`ply`], ...) expose the raw
//! contents, e.g. [`pcd::PcdFile`] keeps width, height, viewpoint and the NaN
//! points.
//!
//! No reader returns less than the file holds without saying so: a header
//! count lower than the data (PLY, binary STL, NPY shape, ascii PCD) is an
//! error giving both numbers, as is one higher than the data; so are non-zero
//! bytes after the points of a binary PCD (PCL pads its files with zeros,
//! which are ignored).
//!
//! ROS 2 bags: [`ros2`] reads and writes `sensor_msgs/msg/PointCloud2` messages in MCAP
//! files ([`read_point_cloud2_mcap`], [`list_point_cloud2_topics`],
//! [`write_point_cloud2_mcap`]); a bag holds many clouds, so it is not in the table above.
//!
//! Every writer replaces its file atomically ([`write_file_atomically`]).
//! Every parser also works on bytes in memory (`parse_*`), so tests can feed
//! them arbitrary input; none of them panics on bad input.

mod atomic;
pub mod npy;
pub mod obj;
pub mod pcd;
pub mod ply;
pub mod ros2;
pub mod stl;
pub mod xyz;

use std::path::Path;

pub use atomic::{STALE_TEMP_AGE, TempFileBeside, remove_stale_temp_files, write_file_atomically};
pub use ros2::{
    Ros2Header, Ros2Time, list_point_cloud2_topics, read_point_cloud2_mcap, write_point_cloud2_mcap,
};

use crate::error::{CloudError, Location, Result};
use crate::mesh::TriangleMesh;
use crate::point_cloud::PointCloud;

/// How a file body is encoded; not every format has every encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Encoding {
    /// Text: PLY ascii, PCD `DATA ascii`, XYZ/PTS.
    Ascii,
    /// PLY `binary_little_endian`, PCD `DATA binary` (PCL writes little-endian),
    /// NPY `<f4`.
    BinaryLittleEndian,
    /// PLY `binary_big_endian` only.
    BinaryBigEndian,
    /// PCD `DATA binary_compressed` (LZF) only.
    BinaryCompressed,
}

/// A file format this crate reads or writes, chosen by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FileFormat {
    /// `.ply`: points with optional normals and colours, or a mesh.
    Ply,
    /// `.pcd` (PCL), ascii, binary or binary-compressed.
    Pcd,
    /// `.npy`: an N×3 or N×6 NumPy array.
    Npy,
    /// `.xyz` and `.txt`: normals or colours decided by the values.
    Xyz,
    /// `.xyzn`: `x y z nx ny nz`.
    Xyzn,
    /// `.xyzrgb`: `x y z r g b`, colours in `[0, 1]`.
    Xyzrgb,
    /// `.pts` (Leica/Open3D): optional count line, then points.
    Pts,
    /// `.obj` (Wavefront): a mesh, or its vertices as a cloud.
    Obj,
    /// `.stl`, ascii or binary: a mesh, or its de-duplicated corners as a cloud.
    Stl,
}

const CLOUD_EXTENSIONS: &str = ".ply, .pcd, .npy, .xyz, .txt, .xyzn, .xyzrgb, .pts, .obj, .stl";
const MESH_EXTENSIONS: &str = ".ply, .obj, .stl";

impl FileFormat {
    /// The format named by `path`'s extension (case-insensitive), if any.
    pub fn from_extension(path: &Path) -> Option<FileFormat> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        Some(match ext.as_str() {
            "ply" => FileFormat::Ply,
            "pcd" => FileFormat::Pcd,
            "npy" => FileFormat::Npy,
            "xyz" | "txt" => FileFormat::Xyz,
            "xyzn" => FileFormat::Xyzn,
            "xyzrgb" => FileFormat::Xyzrgb,
            "pts" => FileFormat::Pts,
            "obj" => FileFormat::Obj,
            "stl" => FileFormat::Stl,
            _ => return None,
        })
    }

    fn of(path: &Path, expected: &'static str) -> Result<FileFormat> {
        Self::from_extension(path).ok_or_else(|| CloudError::UnknownFormat {
            path: path.to_path_buf(),
            expected,
        })
    }

    /// The encoding [`write_point_cloud`] uses.
    pub fn default_encoding(self) -> Encoding {
        match self {
            FileFormat::Ply | FileFormat::Pcd | FileFormat::Npy => Encoding::BinaryLittleEndian,
            FileFormat::Xyz
            | FileFormat::Xyzn
            | FileFormat::Xyzrgb
            | FileFormat::Pts
            | FileFormat::Obj => Encoding::Ascii,
            FileFormat::Stl => Encoding::BinaryLittleEndian,
        }
    }
}

/// A point cloud as read from a file, with what reading it dropped.
#[derive(Debug, Clone, PartialEq)]
pub struct CloudFileReport {
    /// The finite points, in file order (with their normals and colours).
    pub cloud: PointCloud,
    /// How many points had a NaN or infinite coordinate and were dropped.
    pub non_finite_dropped: usize,
}

/// Reads a point cloud, choosing the format by extension (see the module
/// table). Points with a non-finite coordinate are dropped without a word;
/// callers that must report them use [`read_point_cloud_reporting`], and the
/// format modules give the raw contents.
pub fn read_point_cloud(path: &Path) -> Result<PointCloud> {
    read_point_cloud_reporting(path).map(|r| r.cloud)
}

/// [`read_point_cloud`], also counting the points dropped for a NaN or
/// infinite coordinate.
pub fn read_point_cloud_reporting(path: &Path) -> Result<CloudFileReport> {
    let format = FileFormat::of(path, CLOUD_EXTENSIONS)?;
    parse_point_cloud_reporting(&read_bytes(path)?, path, format)
}

/// [`read_point_cloud_reporting`] on bytes in memory, in a given format;
/// `path` is only used in errors.
pub fn parse_point_cloud_reporting(
    bytes: &[u8],
    path: &Path,
    format: FileFormat,
) -> Result<CloudFileReport> {
    let mut cloud = match format {
        FileFormat::Ply => ply::parse_ply_cloud(bytes, path)?,
        FileFormat::Pcd => pcd::parse_pcd(bytes, path)?.cloud,
        FileFormat::Npy => npy::parse_npy_cloud(bytes, path)?,
        FileFormat::Xyz => xyz::parse_xyz(bytes, path)?,
        FileFormat::Xyzn => xyz::parse_xyz_with(bytes, path, xyz::XyzColumns::Normals)?,
        FileFormat::Xyzrgb => xyz::parse_xyz_with(bytes, path, xyz::XyzColumns::Colors)?,
        FileFormat::Pts => xyz::parse_pts(bytes, path)?,
        FileFormat::Obj => obj::parse_obj_vertices(bytes, path)?,
        FileFormat::Stl => PointCloud::new(stl::parse_stl_mesh(bytes, path)?.into_parts().0),
    };
    let non_finite_dropped = cloud.remove_non_finite();
    Ok(CloudFileReport {
        cloud,
        non_finite_dropped,
    })
}

/// Writes a point cloud in the format named by the extension, with that
/// format's default encoding (binary for PLY, PCD and NPY).
pub fn write_point_cloud(path: &Path, cloud: &PointCloud) -> Result<()> {
    let format = FileFormat::of(path, CLOUD_EXTENSIONS)?;
    write_point_cloud_with(path, cloud, format.default_encoding())
}

/// Writes a point cloud with an explicit encoding. A combination the format
/// does not have (e.g. XYZ binary, PLY compressed) is an `InvalidParameter`
/// error; OBJ and STL are mesh formats and are `Unsupported` here.
///
/// What each format keeps: PLY and PCD keep normals and colours (colours
/// rounded to 8 bits); XYZ keeps normals; PTS keeps colours; NPY keeps only
/// the points (N×3 `<f4`).
pub fn write_point_cloud_with(path: &Path, cloud: &PointCloud, encoding: Encoding) -> Result<()> {
    let format = FileFormat::of(path, CLOUD_EXTENSIONS)?;
    match (format, encoding) {
        (FileFormat::Ply, Encoding::Ascii) => {
            ply::write_ply_cloud(path, cloud, ply::PlyEncoding::Ascii)
        }
        (FileFormat::Ply, Encoding::BinaryLittleEndian) => {
            ply::write_ply_cloud(path, cloud, ply::PlyEncoding::BinaryLittleEndian)
        }
        (FileFormat::Ply, Encoding::BinaryBigEndian) => {
            ply::write_ply_cloud(path, cloud, ply::PlyEncoding::BinaryBigEndian)
        }
        (FileFormat::Pcd, Encoding::Ascii) => pcd::write_pcd(path, cloud, pcd::PcdData::Ascii),
        (FileFormat::Pcd, Encoding::BinaryLittleEndian) => {
            pcd::write_pcd(path, cloud, pcd::PcdData::Binary)
        }
        (FileFormat::Pcd, Encoding::BinaryCompressed) => {
            pcd::write_pcd(path, cloud, pcd::PcdData::BinaryCompressed)
        }
        (FileFormat::Npy, Encoding::BinaryLittleEndian) => npy::write_npy(path, cloud),
        (FileFormat::Xyz, Encoding::Ascii) => xyz::write_xyz(path, cloud),
        (FileFormat::Xyzn, Encoding::Ascii) => {
            if cloud.normals().is_none() {
                return Err(CloudError::invalid(
                    "cloud",
                    format!(
                        "{} is an .xyzn file but the cloud has no normals",
                        path.display()
                    ),
                ));
            }
            xyz::write_xyz(path, cloud)
        }
        (FileFormat::Xyzrgb, Encoding::Ascii) => {
            if cloud.colors().is_none() {
                return Err(CloudError::invalid(
                    "cloud",
                    format!(
                        "{} is an .xyzrgb file but the cloud has no colours",
                        path.display()
                    ),
                ));
            }
            write_file_atomically(path, |w| xyz::write_xyzrgb_to(w, cloud))
        }
        (FileFormat::Pts, Encoding::Ascii) => xyz::write_pts(path, cloud),
        (FileFormat::Obj | FileFormat::Stl, _) => Err(CloudError::Unsupported {
            path: path.to_path_buf(),
            message: "OBJ and STL are written as meshes (write_triangle_mesh), not point clouds"
                .to_owned(),
        }),
        (format, encoding) => Err(CloudError::invalid(
            "encoding",
            format!(
                "{format:?} files cannot be written as {encoding:?}; {format:?} supports {}",
                match format {
                    FileFormat::Ply => "Ascii, BinaryLittleEndian, BinaryBigEndian",
                    FileFormat::Pcd => "Ascii, BinaryLittleEndian, BinaryCompressed",
                    FileFormat::Npy => "BinaryLittleEndian",
                    _ => "Ascii",
                }
            ),
        )),
    }
}

/// Reads a triangle mesh from `.obj` (tobj: triangulated, all models merged,
/// materials not loaded, vertices numbered by first use), `.stl` (ascii or
/// binary; identical vertices merged) or `.ply` (faces fan-triangulated).
pub fn read_triangle_mesh(path: &Path) -> Result<TriangleMesh> {
    let parse = match FileFormat::of(path, MESH_EXTENSIONS)? {
        FileFormat::Ply => ply::parse_ply_mesh,
        FileFormat::Obj => obj::parse_obj_mesh,
        FileFormat::Stl => stl::parse_stl_mesh,
        _ => return Err(unknown_mesh_format(path)),
    };
    parse(&read_bytes(path)?, path)
}

/// Writes a triangle mesh as `.ply` (binary little-endian), `.obj` or `.stl`
/// (binary, facet normals from the right-hand rule).
pub fn write_triangle_mesh(path: &Path, mesh: &TriangleMesh) -> Result<()> {
    match FileFormat::of(path, MESH_EXTENSIONS)? {
        FileFormat::Ply => ply::write_ply_mesh(path, mesh, ply::PlyEncoding::BinaryLittleEndian),
        FileFormat::Obj => obj::write_obj(path, mesh),
        FileFormat::Stl => stl::write_stl(path, mesh),
        _ => Err(unknown_mesh_format(path)),
    }
}

fn unknown_mesh_format(path: &Path) -> CloudError {
    CloudError::UnknownFormat {
        path: path.to_path_buf(),
        expected: MESH_EXTENSIONS,
    }
}

pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| CloudError::io(path, e))
}

/// Turns a [`TriangleMesh::new`] rejection (which knows no file) into a parse
/// error naming the file and the offending vertex or triangle.
pub(crate) fn mesh_error(path: &Path, e: CloudError) -> CloudError {
    let location = match &e {
        CloudError::NonFinite { index, .. } => Location::Element(*index),
        CloudError::BadTriangle { triangle, .. } => Location::Element(*triangle),
        _ => Location::File,
    };
    CloudError::parse(path, location, e.to_string())
}
