//! [`PointCloud`]: points in metres with optional per-point normals and colours.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::error::{CloudError, Result};

/// An RGB colour with channels in `[0, 1]` (Open3D's convention).
pub type Color = [f32; 3];

/// A cloud taken apart: points, then optional normals and colours.
pub type CloudParts = (
    Vec<Point3<f32>>,
    Option<Vec<Vector3<f32>>>,
    Option<Vec<Color>>,
);

/// An unordered set of 3D points, in metres, in whatever frame the producer states.
///
/// Normals (unit length where known) and colours are optional; when present they
/// have exactly one entry per point. All constructors check that, so code holding a
/// `PointCloud` may index attributes by point index without further checks.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    points: Vec<Point3<f32>>,
    normals: Option<Vec<Vector3<f32>>>,
    colors: Option<Vec<Color>>,
}

impl PointCloud {
    /// A cloud of bare points.
    pub fn new(points: Vec<Point3<f32>>) -> Self {
        PointCloud {
            points,
            normals: None,
            colors: None,
        }
    }

    /// Builds a cloud from a flat `[x0, y0, z0, x1, ...]` buffer.
    pub fn from_flat(xyz: &[f32]) -> Result<Self> {
        if !xyz.len().is_multiple_of(3) {
            return Err(CloudError::invalid(
                "xyz",
                format!("flat buffer length {} is not a multiple of 3", xyz.len()),
            ));
        }
        Ok(Self::new(
            xyz.chunks_exact(3)
                .map(|c| Point3::new(c[0], c[1], c[2]))
                .collect(),
        ))
    }

    /// Attaches normals; errors unless there is one per point.
    pub fn with_normals(mut self, normals: Vec<Vector3<f32>>) -> Result<Self> {
        check_len("normals", self.points.len(), normals.len())?;
        self.normals = Some(normals);
        Ok(self)
    }

    /// Attaches colours (channels in `[0, 1]`); errors unless there is one per point.
    pub fn with_colors(mut self, colors: Vec<Color>) -> Result<Self> {
        check_len("colors", self.points.len(), colors.len())?;
        self.colors = Some(colors);
        Ok(self)
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The coordinates, metres.
    pub fn points(&self) -> &[Point3<f32>] {
        &self.points
    }

    /// Mutable access to coordinates; the count cannot change through it.
    pub fn points_mut(&mut self) -> &mut [Point3<f32>] {
        &mut self.points
    }

    /// Unit normals, one per point, if the cloud has them.
    pub fn normals(&self) -> Option<&[Vector3<f32>]> {
        self.normals.as_deref()
    }

    /// Mutable access to the normals, if any; the count cannot change through it.
    pub fn normals_mut(&mut self) -> Option<&mut [Vector3<f32>]> {
        self.normals.as_deref_mut()
    }

    /// Colours (channels in `[0, 1]`), one per point, if the cloud has them.
    pub fn colors(&self) -> Option<&[Color]> {
        self.colors.as_deref()
    }

    /// Replaces or removes the normals; errors unless there is one per point.
    pub fn set_normals(&mut self, normals: Option<Vec<Vector3<f32>>>) -> Result<()> {
        if let Some(n) = &normals {
            check_len("normals", self.points.len(), n.len())?;
        }
        self.normals = normals;
        Ok(())
    }

    /// Replaces or removes the colours; errors unless there is one per point.
    pub fn set_colors(&mut self, colors: Option<Vec<Color>>) -> Result<()> {
        if let Some(c) = &colors {
            check_len("colors", self.points.len(), c.len())?;
        }
        self.colors = colors;
        Ok(())
    }

    /// Splits the cloud into its parts.
    pub fn into_parts(self) -> CloudParts {
        (self.points, self.normals, self.colors)
    }

    /// The coordinates as a flat `[x0, y0, z0, x1, ...]` buffer.
    pub fn to_flat(&self) -> Vec<f32> {
        self.points.iter().flat_map(|p| [p.x, p.y, p.z]).collect()
    }

    /// A new cloud holding the points at `indices` (in that order, repeats allowed),
    /// with their attributes. Panics on an out-of-range index, like slice indexing.
    pub fn select(&self, indices: &[usize]) -> PointCloud {
        PointCloud {
            points: indices.iter().map(|&i| self.points[i]).collect(),
            normals: self
                .normals
                .as_ref()
                .map(|n| indices.iter().map(|&i| n[i]).collect()),
            colors: self
                .colors
                .as_ref()
                .map(|c| indices.iter().map(|&i| c[i]).collect()),
        }
    }

    /// Errors on the first NaN or infinite coordinate, normal or colour.
    pub fn check_finite(&self) -> Result<()> {
        check_finite_points(&self.points)?;
        if let Some(n) = &self.normals
            && let Some(index) = n.iter().position(|v| !v.iter().all(|c| c.is_finite()))
        {
            return Err(CloudError::NonFinite {
                what: "normal",
                index,
            });
        }
        if let Some(c) = &self.colors
            && let Some(index) = c.iter().position(|v| !v.iter().all(|c| c.is_finite()))
        {
            return Err(CloudError::NonFinite {
                what: "colour",
                index,
            });
        }
        Ok(())
    }

    /// Drops every point whose coordinates are not all finite (PCL's
    /// `removeNaNFromPointCloud`); returns how many were dropped.
    pub fn remove_non_finite(&mut self) -> usize {
        let keep: Vec<usize> = (0..self.len())
            .filter(|&i| self.points[i].iter().all(|c| c.is_finite()))
            .collect();
        let dropped = self.len() - keep.len();
        if dropped > 0 {
            *self = self.select(&keep);
        }
        dropped
    }

    /// Applies a rigid transform to the points and rotates the normals.
    pub fn transform(&mut self, pose: &Isometry3<f32>) {
        for p in &mut self.points {
            *p = pose * *p;
        }
        if let Some(normals) = &mut self.normals {
            for n in normals {
                *n = pose.rotation * *n;
            }
        }
    }

    /// The same cloud moved by `pose`.
    pub fn transformed(&self, pose: &Isometry3<f32>) -> PointCloud {
        let mut out = self.clone();
        out.transform(pose);
        out
    }

    /// Mean of the points, or `None` for an empty cloud. Accumulates in f64.
    pub fn centroid(&self) -> Option<Point3<f32>> {
        centroid(&self.points)
    }

    /// Axis-aligned bounds `(min, max)`, or `None` for an empty cloud.
    pub fn aabb(&self) -> Option<(Point3<f32>, Point3<f32>)> {
        aabb(&self.points)
    }

    /// Appends another cloud. Attributes survive only if both clouds have them.
    pub fn extend(&mut self, other: &PointCloud) {
        self.normals = match (self.normals.take(), other.normals()) {
            (Some(mut a), Some(b)) => {
                a.extend_from_slice(b);
                Some(a)
            }
            _ => None,
        };
        self.colors = match (self.colors.take(), other.colors()) {
            (Some(mut a), Some(b)) => {
                a.extend_from_slice(b);
                Some(a)
            }
            _ => None,
        };
        self.points.extend_from_slice(other.points());
    }
}

impl From<Vec<Point3<f32>>> for PointCloud {
    fn from(points: Vec<Point3<f32>>) -> Self {
        PointCloud::new(points)
    }
}

fn check_len(attribute: &'static str, expected: usize, found: usize) -> Result<()> {
    if expected == found {
        Ok(())
    } else {
        Err(CloudError::AttributeLength {
            attribute,
            expected,
            found,
        })
    }
}

/// Errors on the first point with a NaN or infinite coordinate.
pub fn check_finite_points(points: &[Point3<f32>]) -> Result<()> {
    match points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        Some(index) => Err(CloudError::NonFinite {
            what: "point",
            index,
        }),
        None => Ok(()),
    }
}

/// Mean of `points` accumulated in f64, or `None` when empty.
pub fn centroid(points: &[Point3<f32>]) -> Option<Point3<f32>> {
    if points.is_empty() {
        return None;
    }
    let mut s = [0f64; 3];
    for p in points {
        for k in 0..3 {
            s[k] += p[k] as f64;
        }
    }
    let n = points.len() as f64;
    Some(Point3::new(
        (s[0] / n) as f32,
        (s[1] / n) as f32,
        (s[2] / n) as f32,
    ))
}

/// Axis-aligned bounds `(min, max)` of `points`, or `None` when empty.
pub fn aabb(points: &[Point3<f32>]) -> Option<(Point3<f32>, Point3<f32>)> {
    let first = *points.first()?;
    Some(
        points
            .iter()
            .fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attributes_must_match_point_count() {
        let c = PointCloud::new(vec![Point3::origin(); 3]);
        let err = c.clone().with_normals(vec![Vector3::z(); 2]).unwrap_err();
        assert!(matches!(
            err,
            CloudError::AttributeLength {
                attribute: "normals",
                expected: 3,
                found: 2
            }
        ));
        assert!(c.with_colors(vec![[0.0; 3]; 3]).is_ok());
    }

    #[test]
    fn flat_round_trip_and_bad_length() {
        let xyz = [1.0, 2.0, 3.0, -4.0, 5.0, 6.5];
        let c = PointCloud::from_flat(&xyz).unwrap();
        assert_eq!(c.len(), 2);
        assert_eq!(c.to_flat(), xyz);
        assert_err!(
            PointCloud::from_flat(&xyz[..4]),
            crate::CloudError::InvalidParameter { .. }
        );
    }

    #[test]
    fn non_finite_is_found_and_removed() {
        let mut c = PointCloud::new(vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(f32::NAN, 0.0, 0.0),
            Point3::new(1.0, f32::INFINITY, 0.0),
            Point3::new(1.0, 1.0, 1.0),
        ]);
        assert!(matches!(
            c.check_finite(),
            Err(CloudError::NonFinite { index: 1, .. })
        ));
        assert_eq!(c.remove_non_finite(), 2);
        assert_eq!(c.len(), 2);
        c.check_finite().unwrap();
    }

    #[test]
    fn transform_moves_points_and_rotates_normals() {
        let pose = Isometry3::new(
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 0.0, std::f32::consts::FRAC_PI_2),
        );
        let c = PointCloud::new(vec![Point3::new(1.0, 0.0, 0.0)])
            .with_normals(vec![Vector3::x()])
            .unwrap();
        let t = c.transformed(&pose);
        assert!((t.points()[0] - Point3::new(1.0, 1.0, 0.0)).norm() < 1e-6);
        assert!((t.normals().unwrap()[0] - Vector3::y()).norm() < 1e-6);
    }

    #[test]
    fn centroid_and_bounds() {
        let c = PointCloud::new(vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(2.0, -2.0, 4.0),
        ]);
        assert_eq!(c.centroid().unwrap(), Point3::new(1.0, -1.0, 2.0));
        let (lo, hi) = c.aabb().unwrap();
        assert_eq!(lo, Point3::new(0.0, -2.0, 0.0));
        assert_eq!(hi, Point3::new(2.0, 0.0, 4.0));
        assert!(PointCloud::default().centroid().is_none());
    }
}
