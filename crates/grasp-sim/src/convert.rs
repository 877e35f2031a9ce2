//! nalgebra ↔ rapier/parry (glam) conversions of poses. Units unchanged
//! (metres both sides).

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d::math::{Pose, Rotation, Vector};

/// A nalgebra pose as a rapier (glam) pose.
pub fn pose_to_rapier(p: &Isometry3<f32>) -> Pose {
    let q = p.rotation.quaternion();
    let t = p.translation.vector;
    Pose::from_parts(
        Vector::new(t.x, t.y, t.z),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w).normalize(),
    )
}

/// A rapier (glam) pose as a nalgebra pose.
pub fn pose_from_rapier(p: &Pose) -> Isometry3<f32> {
    let (t, r) = (p.translation, p.rotation);
    Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::new_normalize(Quaternion::new(r.w, r.x, r.y, r.z)),
    )
}

/// A nalgebra vector as a rapier (glam) vector.
pub fn vec_to_rapier(v: &Vector3<f32>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// A rapier (glam) vector as a nalgebra vector.
pub fn vec_from_rapier(v: Vector) -> Vector3<f32> {
    Vector3::new(v.x, v.y, v.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_round_trip_and_act_alike() {
        let p = Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.4, 0.5, -0.6));
        let back = pose_from_rapier(&pose_to_rapier(&p));
        assert!((back.translation.vector - p.translation.vector).norm() < 1e-6);
        assert!(back.rotation.angle_to(&p.rotation) < 1e-5);
        let x = nalgebra::Point3::new(0.3, 0.2, -0.1);
        let a = p * x;
        let b = pose_to_rapier(&p) * Vector::new(x.x, x.y, x.z);
        assert!((a.coords - vec_from_rapier(b)).norm() < 1e-6);
    }
}
