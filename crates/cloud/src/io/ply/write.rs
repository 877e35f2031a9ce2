//! Writing PLY through the `ply-rs-bw` crate.

use std::io::{self, Write};
use std::path::Path;

use nalgebra::{Point3, Vector3};
use ply_rs_bw::ply::{
    self as plyrs, ElementDef, PropertyAccess, PropertyDef, PropertyType, ScalarType,
};
use ply_rs_bw::writer::Writer;

use super::PlyEncoding;
use crate::error::Result;
use crate::io::write_file_atomically;
use crate::mesh::TriangleMesh;
use crate::point_cloud::PointCloud;

/// Writes `cloud` as a PLY file: `float x y z`, `float nx ny nz` when the cloud
/// has normals, `uchar red green blue` when it has colours (rounded to 8 bits).
pub fn write_ply_cloud(path: &Path, cloud: &PointCloud, encoding: PlyEncoding) -> Result<()> {
    if encoding == PlyEncoding::Ascii {
        cloud.check_finite()?;
    }
    write_file_atomically(path, |w| write_ply_cloud_to(w, cloud, encoding))
}

/// Writes `mesh` as a PLY file with `vertex` (float x y z) and `face`
/// (`list uchar uint vertex_indices`) elements.
pub fn write_ply_mesh(path: &Path, mesh: &TriangleMesh, encoding: PlyEncoding) -> Result<()> {
    write_file_atomically(path, |w| write_ply_mesh_to(w, mesh, encoding))
}

/// The body of [`write_ply_cloud`], for any writer. Does not check finiteness.
pub fn write_ply_cloud_to(
    mut out: &mut dyn Write,
    cloud: &PointCloud,
    encoding: PlyEncoding,
) -> io::Result<()> {
    let vertex_def = vertex_def(
        cloud.len(),
        cloud.normals().is_some(),
        cloud.colors().is_some(),
    );
    let header = header_of(encoding, vec![vertex_def.clone()]);
    let writer = Writer::<VertexOut>::new();
    writer.write_header(&mut out, &header)?;
    let rows: Vec<VertexOut> = (0..cloud.len())
        .map(|i| VertexOut {
            p: cloud.points()[i],
            n: cloud.normals().map(|n| n[i]),
            c: cloud.colors().map(|c| c[i].map(color_to_u8)),
        })
        .collect();
    writer.write_payload_of_element(&mut out, &rows, &vertex_def, &header)?;
    out.flush()
}

/// The body of [`write_ply_mesh`], for any writer.
pub fn write_ply_mesh_to(
    mut out: &mut dyn Write,
    mesh: &TriangleMesh,
    encoding: PlyEncoding,
) -> io::Result<()> {
    let vertex_def = vertex_def(mesh.vertices().len(), false, false);
    let mut face_def = ElementDef::new("face".to_owned());
    face_def.count = mesh.triangles().len();
    add_property(
        &mut face_def,
        "vertex_indices",
        PropertyType::List(ScalarType::UChar, ScalarType::UInt),
    );
    let header = header_of(encoding, vec![vertex_def.clone(), face_def.clone()]);
    let vertex_writer = Writer::<VertexOut>::new();
    vertex_writer.write_header(&mut out, &header)?;
    let rows: Vec<VertexOut> = mesh
        .vertices()
        .iter()
        .map(|&p| VertexOut {
            p,
            n: None,
            c: None,
        })
        .collect();
    vertex_writer.write_payload_of_element(&mut out, &rows, &vertex_def, &header)?;
    let faces: Vec<FaceOut> = mesh.triangles().iter().map(|&t| FaceOut(t)).collect();
    Writer::<FaceOut>::new().write_payload_of_element(&mut out, &faces, &face_def, &header)?;
    out.flush()
}

/// Quantises a `[0, 1]` channel to 8 bits (clamped; NaN becomes 0).
pub(crate) fn color_to_u8(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0).round() as u8
}

struct VertexOut {
    p: Point3<f32>,
    n: Option<Vector3<f32>>,
    c: Option<[u8; 3]>,
}

impl PropertyAccess for VertexOut {
    fn new() -> Self {
        VertexOut {
            p: Point3::origin(),
            n: None,
            c: None,
        }
    }

    fn get_float(&self, name: &str) -> Option<f32> {
        match name {
            "x" => Some(self.p.x),
            "y" => Some(self.p.y),
            "z" => Some(self.p.z),
            "nx" => self.n.map(|n| n.x),
            "ny" => self.n.map(|n| n.y),
            "nz" => self.n.map(|n| n.z),
            _ => None,
        }
    }

    fn get_uchar(&self, name: &str) -> Option<u8> {
        match name {
            "red" => self.c.map(|c| c[0]),
            "green" => self.c.map(|c| c[1]),
            "blue" => self.c.map(|c| c[2]),
            _ => None,
        }
    }
}

struct FaceOut([u32; 3]);

impl PropertyAccess for FaceOut {
    fn new() -> Self {
        FaceOut([0; 3])
    }

    fn get_list_uint(&self, name: &str) -> Option<&[u32]> {
        (name == "vertex_indices").then_some(&self.0[..])
    }
}

fn add_property(def: &mut ElementDef, name: &str, data_type: PropertyType) {
    def.properties.insert(
        name.to_owned(),
        PropertyDef::new(name.to_owned(), data_type),
    );
}

fn vertex_def(count: usize, normals: bool, colors: bool) -> ElementDef {
    let mut def = ElementDef::new("vertex".to_owned());
    def.count = count;
    let float = || PropertyType::Scalar(ScalarType::Float);
    for n in ["x", "y", "z"] {
        add_property(&mut def, n, float());
    }
    if normals {
        for n in ["nx", "ny", "nz"] {
            add_property(&mut def, n, float());
        }
    }
    if colors {
        for n in ["red", "green", "blue"] {
            add_property(&mut def, n, PropertyType::Scalar(ScalarType::UChar));
        }
    }
    def
}

fn header_of(encoding: PlyEncoding, elements: Vec<ElementDef>) -> plyrs::Header {
    let mut header = plyrs::Header::new();
    header.encoding = match encoding {
        PlyEncoding::Ascii => plyrs::Encoding::Ascii,
        PlyEncoding::BinaryLittleEndian => plyrs::Encoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian => plyrs::Encoding::BinaryBigEndian,
    };
    header.comments.push("written by transsc-cloud".to_owned());
    for e in elements {
        header.elements.insert(e.name.clone(), e);
    }
    header
}
