//! Vertices of an STL file, ASCII or binary, ignoring facet normals.
//!
//! A convex hull needs only the vertices, and real gripper meshes carry
//! broken normals (the Robotiq 2F-85's `*.dae.convex.stl` files, written by
//! Assimp, have `facet normal -nan -nan -nan`), which stricter readers
//! rightly refuse. Vertex coordinates must still be finite. Errors say
//! where: the line of an ASCII file, the byte offset of a binary one.

use std::path::Path;

use parry3d::math::Vector;

/// The triangles' corners of the STL at `path`, three per triangle (in the
/// file's units).
pub fn read_stl_vertices(path: &Path) -> std::result::Result<Vec<Vector>, String> {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    let looks_ascii = bytes.starts_with(b"solid") && {
        // Binary files may start with "solid" too; their size gives them away.
        let n = bytes
            .get(80..84)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
        n.is_none_or(|n| 84 + 50 * n != bytes.len())
    };
    if looks_ascii {
        parse_ascii(&bytes)
    } else {
        parse_binary(&bytes)
    }
}

fn parse_ascii(bytes: &[u8]) -> std::result::Result<Vec<Vector>, String> {
    let text = std::str::from_utf8(bytes).map_err(|e| format!("ASCII STL is not UTF-8: {e}"))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        if words.next() != Some("vertex") {
            continue;
        }
        let mut v = [0.0f32; 3];
        for c in &mut v {
            let w = words
                .next()
                .ok_or_else(|| format!("line {}: `vertex` needs three coordinates", i + 1))?;
            *c = w
                .parse::<f32>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    format!("line {}: expected a finite coordinate, found `{w}`", i + 1)
                })?;
        }
        out.push(Vector::new(v[0], v[1], v[2]));
    }
    if out.len() % 3 != 0 {
        return Err(format!("{} vertices is not three per facet", out.len()));
    }
    Ok(out)
}

fn parse_binary(bytes: &[u8]) -> std::result::Result<Vec<Vector>, String> {
    let count = bytes
        .get(80..84)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
        .ok_or_else(|| format!("binary STL of {} bytes has no 84-byte header", bytes.len()))?;
    let expected = count.checked_mul(50).and_then(|n| n.checked_add(84));
    if expected != Some(bytes.len()) {
        return Err(format!(
            "binary STL header says {count} triangles ({} bytes) but the file has {} bytes",
            expected.map_or("too many".to_string(), |n| n.to_string()),
            bytes.len()
        ));
    }
    let mut out = Vec::with_capacity(3 * count);
    for t in 0..count {
        let base = 84 + 50 * t + 12;
        for k in 0..3 {
            let mut v = [0.0f32; 3];
            for (c, x) in v.iter_mut().enumerate() {
                let at = base + 12 * k + 4 * c;
                let b = &bytes[at..at + 4];
                *x = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                if !x.is_finite() {
                    return Err(format!("byte {at}: vertex coordinate {x} is not finite"));
                }
            }
            out.push(Vector::new(v[0], v[1], v[2]));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_with_nan_normals_and_binary_read_alike() {
        let dir = tempfile::tempdir().unwrap();
        let ascii = dir.path().join("a.stl");
        std::fs::write(
            &ascii,
            "solid x\n facet normal -nan -nan -nan\n outer loop\n vertex 0 0 0\n vertex 1 0 0\n vertex 0 1 0\n endloop\n endfacet\nendsolid x\n",
        )
        .unwrap();
        let a = read_stl_vertices(&ascii).unwrap();
        let mut bin = vec![0u8; 80];
        bin.extend_from_slice(&1u32.to_le_bytes());
        for x in [
            0.0f32, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0,
        ] {
            bin.extend_from_slice(&x.to_le_bytes());
        }
        bin.extend_from_slice(&[0, 0]);
        let binary = dir.path().join("b.stl");
        std::fs::write(&binary, &bin).unwrap();
        assert_eq!(read_stl_vertices(&binary).unwrap(), a);
        assert_eq!(a.len(), 3);

        std::fs::write(&ascii, "solid x\n vertex 0 nan 0\n").unwrap();
        let e = read_stl_vertices(&ascii).unwrap_err();
        assert!(e.contains("line 2"), "{e}");
        std::fs::write(&binary, &bin[..100]).unwrap();
        let e = read_stl_vertices(&binary).unwrap_err();
        assert!(e.contains("100 bytes"), "{e}");
    }
}
