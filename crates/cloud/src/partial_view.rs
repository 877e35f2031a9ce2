//! A simulated single-view depth scan: a CPU z-buffer renderer for triangle
//! meshes and the partial point cloud a depth camera would return.
//!
//! Conventions are those of [`crate::camera`]: OpenCV camera frame (+z forward,
//! x right, y down), depth = camera-frame z in metres, pixel centres at integer
//! coordinates, poses `world_from_camera`. The sensor model is deliberately
//! simple (ideal geometry plus seeded Gaussian axial noise); a fuller one
//! (quantisation, edge dropout, missing data on dark or shiny surfaces) belongs
//! to the dataset crate.

use std::f32::consts::TAU;

use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::camera::{PinholeCamera, look_at};
use crate::error::{CloudError, Result};
use crate::mesh::TriangleMesh;
use crate::point_cloud::PointCloud;

/// Geometry closer to the camera than this (metres along +z) is clipped away.
pub const NEAR_PLANE_M: f32 = 1e-3;

/// Axial depth noise of [`random_view_around`]'s views (1σ, metres): about what
/// a Kinect-class structured-light sensor shows at half a metre (Nguyen et al.
/// 2012 measure 1.2 mm there).
pub const DEFAULT_DEPTH_NOISE_STD_M: f32 = 0.001;

/// Elevation range of [`random_view_around`]'s cameras above the horizontal
/// through the object's centre, radians (about 11° to 69°).
pub const VIEW_ELEVATION_RAD: (f32, f32) = (0.2, 1.2);

/// A depth image: row-major, `depth[v * width + u]` is the camera-frame z of the
/// surface seen at pixel `(u, v)` in metres, 0 where nothing was seen.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    width: u32,
    height: u32,
    depth: Vec<f32>,
}

impl DepthImage {
    /// Errors unless `depth` has `width * height` entries, each finite and ≥ 0.
    pub fn new(width: u32, height: u32, depth: Vec<f32>) -> Result<Self> {
        let expected = width as usize * height as usize;
        if depth.len() != expected {
            return Err(CloudError::AttributeLength {
                attribute: "depth",
                expected,
                found: depth.len(),
            });
        }
        if let Some(index) = depth.iter().position(|d| !(d.is_finite() && *d >= 0.0)) {
            return Err(CloudError::NonFinite {
                what: "depth pixel (negative or not finite)",
                index,
            });
        }
        Ok(DepthImage {
            width,
            height,
            depth,
        })
    }

    /// Image width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// All pixels, row-major.
    pub fn depth(&self) -> &[f32] {
        &self.depth
    }

    /// Depth at column `u`, row `v`; `None` outside the image or with no return.
    pub fn get(&self, u: u32, v: u32) -> Option<f32> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let d = self.depth[v as usize * self.width as usize + u as usize];
        (d > 0.0).then_some(d)
    }

    /// Number of pixels with a return.
    pub fn valid_count(&self) -> usize {
        self.depth.iter().filter(|&&d| d > 0.0).count()
    }

    /// Every pixel with a return, back-projected through `camera` and moved into
    /// the world frame, in row-major pixel order.
    pub fn to_point_cloud(
        &self,
        camera: &PinholeCamera,
        world_from_camera: &Isometry3<f32>,
    ) -> PointCloud {
        let w = self.width as usize;
        let points = self
            .depth
            .iter()
            .enumerate()
            .filter(|(_, d)| **d > 0.0)
            .map(|(i, &d)| {
                let (u, v) = ((i % w) as f32, (i / w) as f32);
                world_from_camera * camera.back_project(u, v, d)
            })
            .collect();
        PointCloud::new(points)
    }
}

/// Renders the depth `mesh` (world frame) shows to `camera` at pose
/// `world_from_camera`: for every pixel centre, the nearest surface along its
/// ray. Depth is interpolated perspective-correctly (1/z is affine in the image),
/// both faces of a triangle are drawn, and triangles are clipped at
/// [`NEAR_PLANE_M`]. A pixel centre exactly on a shared edge is covered.
pub fn render_depth(
    mesh: &TriangleMesh,
    camera: &PinholeCamera,
    world_from_camera: &Isometry3<f32>,
) -> Result<DepthImage> {
    camera.validate()?;
    check_pose(world_from_camera)?;
    let camera_from_world = world_from_camera.inverse();
    let in_camera: Vec<Point3<f32>> = mesh
        .vertices()
        .iter()
        .map(|p| camera_from_world * p)
        .collect();
    let width = camera.width as usize;
    let mut depth = vec![f32::INFINITY; width * camera.height as usize];
    for t in mesh.triangles() {
        let corners = t.map(|i| in_camera[i as usize]);
        rasterize_triangle(camera, &corners, |u, v, z| {
            let slot = &mut depth[v * width + u];
            if z < *slot {
                *slot = z;
            }
        });
    }
    let depth = depth
        .into_iter()
        .map(|d| if d.is_finite() { d } else { 0.0 })
        .collect();
    DepthImage::new(camera.width, camera.height, depth)
}

fn check_pose(pose: &Isometry3<f32>) -> Result<()> {
    let finite = pose.translation.vector.iter().all(|c| c.is_finite())
        && pose.rotation.coords.iter().all(|c| c.is_finite());
    if finite {
        Ok(())
    } else {
        Err(CloudError::invalid(
            "world_from_camera",
            "pose is not finite",
        ))
    }
}

/// Sutherland–Hodgman against z ≥ near: a triangle becomes at most a quad.
fn clip_near(tri: &[Point3<f32>; 3]) -> ([Point3<f32>; 4], usize) {
    let mut out = [Point3::origin(); 4];
    let mut n = 0;
    for i in 0..3 {
        let (p, q) = (tri[i], tri[(i + 1) % 3]);
        let (p_in, q_in) = (p.z >= NEAR_PLANE_M, q.z >= NEAR_PLANE_M);
        if p_in {
            out[n] = p;
            n += 1;
        }
        if p_in != q_in {
            let s = (NEAR_PLANE_M - p.z) / (q.z - p.z);
            out[n] = p + (q - p) * s;
            n += 1;
        }
    }
    (out, n)
}

/// Calls `fragment(u, v, z)` for every pixel centre covered by the camera-frame
/// triangle `tri` (metres, OpenCV camera frame), after clipping it at
/// [`NEAR_PLANE_M`]; `z` is the perspective-correct depth along +z at that pixel
/// centre. Both faces are drawn; a pixel centre exactly on a shared edge is
/// covered by both triangles, so meshes render without cracks. The caller owns
/// the depth test and whatever else it records per pixel (labels, normals).
pub fn rasterize_triangle(
    camera: &PinholeCamera,
    tri: &[Point3<f32>; 3],
    mut fragment: impl FnMut(usize, usize, f32),
) {
    let (clipped, n) = clip_near(tri);
    for k in 1..n.saturating_sub(1) {
        rasterize_in_front(
            camera,
            [clipped[0], clipped[k], clipped[k + 1]],
            &mut fragment,
        );
    }
}

/// Draws one triangle lying entirely in front of the near plane.
fn rasterize_in_front(
    cam: &PinholeCamera,
    tri: [Point3<f32>; 3],
    fragment: &mut impl FnMut(usize, usize, f32),
) {
    // Screen positions in f64: edge functions of thin, far triangles lose
    // too much in f32 and leave cracks along shared edges.
    let screen = tri.map(|p| {
        let iz = 1.0 / p.z as f64;
        (
            cam.fx as f64 * p.x as f64 * iz + cam.cx as f64,
            cam.fy as f64 * p.y as f64 * iz + cam.cy as f64,
            iz,
        )
    });
    let [(x0, y0, iz0), (x1, y1, iz1), (x2, y2, iz2)] = screen;
    let area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0);
    if !area.is_finite() || area.abs() < 1e-12 {
        return;
    }
    let (w, h) = (cam.width as f64, cam.height as f64);
    let lo_u = x0.min(x1).min(x2).ceil().max(0.0);
    let hi_u = x0.max(x1).max(x2).floor().min(w - 1.0);
    let lo_v = y0.min(y1).min(y2).ceil().max(0.0);
    let hi_v = y0.max(y1).max(y2).floor().min(h - 1.0);
    if lo_u > hi_u || lo_v > hi_v {
        return;
    }
    // Barycentric coordinates may dip this far below zero and still count
    // as inside, so pixel centres on shared edges are never missed.
    const EDGE_SLACK: f64 = -1e-9;
    let inv_area = 1.0 / area;
    for v in lo_v as usize..=hi_v as usize {
        let py = v as f64;
        for u in lo_u as usize..=hi_u as usize {
            let px = u as f64;
            let b0 = ((x1 - px) * (y2 - py) - (y1 - py) * (x2 - px)) * inv_area;
            let b1 = ((x2 - px) * (y0 - py) - (y2 - py) * (x0 - px)) * inv_area;
            let b2 = 1.0 - b0 - b1;
            if b0 < EDGE_SLACK || b1 < EDGE_SLACK || b2 < EDGE_SLACK {
                continue;
            }
            let z = (1.0 / (b0 * iz0 + b1 * iz1 + b2 * iz2)) as f32;
            fragment(u, v, z);
        }
    }
}

/// One simulated depth-camera shot: intrinsics, where the camera is and what it
/// looks at (world frame, metres; image up is world +z), and the sensor's axial
/// noise with its seed.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewParams {
    /// Intrinsics of the depth camera.
    pub camera: PinholeCamera,
    /// Camera position, world frame, metres.
    pub eye: Point3<f32>,
    /// Point the camera looks at, world frame, metres.
    pub target: Point3<f32>,
    /// Standard deviation of the Gaussian noise added to each pixel's depth, m.
    pub depth_noise_std_m: f32,
    /// Seed of the depth noise.
    pub seed: u64,
}

impl ViewParams {
    /// The camera's pose: [`look_at`] with world +z as up, or world +y when the
    /// camera looks straight up or down.
    pub fn world_from_camera(&self) -> Result<Isometry3<f32>> {
        look_at(&self.eye, &self.target, &Vector3::z())
            .or_else(|_| look_at(&self.eye, &self.target, &Vector3::y()))
    }
}

/// The partial point cloud of `mesh` (world frame) a depth camera returns from
/// `view`: render, add seeded Gaussian noise along each pixel's optical axis
/// (depth), drop pixels pushed behind the camera, back-project into the world
/// frame. Points come in row-major pixel order; same view ⇒ same bytes. An
/// object outside the image gives an empty cloud.
pub fn simulate_partial_view(mesh: &TriangleMesh, view: &ViewParams) -> Result<PointCloud> {
    let sigma = view.depth_noise_std_m;
    if !(sigma.is_finite() && sigma >= 0.0) {
        return Err(CloudError::invalid(
            "depth_noise_std_m",
            format!("{sigma} m is not a standard deviation (finite, ≥ 0)"),
        ));
    }
    let pose = view.world_from_camera()?;
    let image = render_depth(mesh, &view.camera, &pose)?;
    if sigma == 0.0 {
        return Ok(image.to_point_cloud(&view.camera, &pose));
    }
    let noise = Normal::new(0.0f32, sigma)
        .map_err(|e| CloudError::invalid("depth_noise_std_m", e.to_string()))?;
    let mut rng = ChaCha8Rng::seed_from_u64(view.seed);
    let noisy = image
        .depth
        .iter()
        .map(|&d| {
            if d > 0.0 {
                (d + noise.sample(&mut rng)).max(0.0)
            } else {
                0.0
            }
        })
        .collect();
    let noisy = DepthImage::new(image.width, image.height, noisy)?;
    Ok(noisy.to_point_cloud(&view.camera, &pose))
}

/// A YCB-Video camera on a sphere around the centre of `object_aabb`
/// (`(min, max)`, world frame), looking at that centre from a uniformly drawn
/// azimuth, an elevation in [`VIEW_ELEVATION_RAD`] (always above the centre, as
/// a camera above a table) and a distance uniform in `distance_m = (near,
/// far)`, with [`DEFAULT_DEPTH_NOISE_STD_M`] noise seeded from `seed`.
pub fn random_view_around(
    object_aabb: (Point3<f32>, Point3<f32>),
    distance_m: (f32, f32),
    seed: u64,
) -> Result<ViewParams> {
    let (lo, hi) = object_aabb;
    let finite = lo.iter().chain(hi.iter()).all(|c| c.is_finite());
    if !finite || (0..3).any(|i| lo[i] > hi[i]) {
        return Err(CloudError::invalid(
            "object_aabb",
            format!("({lo}, {hi}) is not a finite box with min ≤ max"),
        ));
    }
    let (near, far) = distance_m;
    if !(near.is_finite() && far.is_finite() && near > 0.0 && near <= far) {
        return Err(CloudError::invalid(
            "distance_m",
            format!("({near}, {far}) m is not a range 0 < near ≤ far"),
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let azimuth = TAU * rng.random::<f32>();
    let (e_lo, e_hi) = VIEW_ELEVATION_RAD;
    let elevation = e_lo + (e_hi - e_lo) * rng.random::<f32>();
    let distance = near + (far - near) * rng.random::<f32>();
    let target = nalgebra::center(&lo, &hi);
    let direction = Vector3::new(
        elevation.cos() * azimuth.cos(),
        elevation.cos() * azimuth.sin(),
        elevation.sin(),
    );
    Ok(ViewParams {
        camera: PinholeCamera::ycb_video(),
        eye: target + direction * distance,
        target,
        depth_noise_std_m: DEFAULT_DEPTH_NOISE_STD_M,
        seed: rng.random(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad(corners: [Point3<f32>; 4]) -> TriangleMesh {
        TriangleMesh::new(corners.to_vec(), vec![[0, 1, 2], [0, 2, 3]]).unwrap()
    }

    /// The ray through pixel (u, v) in the camera frame, scaled to unit z.
    fn ray(cam: &PinholeCamera, u: usize, v: usize) -> Vector3<f32> {
        Vector3::new(
            (u as f32 - cam.cx) / cam.fx,
            (v as f32 - cam.cy) / cam.fy,
            1.0,
        )
    }

    #[test]
    fn fronto_parallel_plane_has_its_distance_at_every_pixel() {
        let cam = PinholeCamera::ycb_video();
        let d = 0.73f32;
        let plane = quad([
            Point3::new(-1.0, -1.0, d),
            Point3::new(1.0, -1.0, d),
            Point3::new(1.0, 1.0, d),
            Point3::new(-1.0, 1.0, d),
        ]);
        let image = render_depth(&plane, &cam, &Isometry3::identity()).unwrap();
        assert_eq!(image.valid_count(), 640 * 480);
        for &z in image.depth() {
            assert!((z - d).abs() <= 1e-6 * d, "{z}");
        }
    }

    #[test]
    fn tilted_plane_depth_is_perspective_correct() {
        // Plane n·p = c through z = 0.8 on the axis, tilted 40° about x and 25°
        // about y; the depth at each pixel is where its ray meets the plane.
        // Interpolating z (instead of 1/z) across the big triangles would be off
        // by centimetres.
        let cam = PinholeCamera::ycb_video();
        let n = Vector3::new(0.4f32, -0.6, 1.0).normalize();
        let c = n.z * 0.8;
        let on_plane = |x: f32, y: f32| Point3::new(x, y, (c - n.x * x - n.y * y) / n.z);
        let plane = quad([
            on_plane(-2., -2.),
            on_plane(2., -2.),
            on_plane(2., 2.),
            on_plane(-2., 2.),
        ]);
        let image = render_depth(&plane, &cam, &Isometry3::identity()).unwrap();
        let mut checked = 0;
        for v in 0..480 {
            for u in 0..640 {
                let r = ray(&cam, u, v);
                let expected = c / n.dot(&r);
                let got = image.get(u as u32, v as u32).unwrap();
                assert!(
                    (got - expected).abs() < 2e-6 * expected,
                    "({u},{v}) {got} vs {expected}"
                );
                checked += 1;
            }
        }
        assert_eq!(checked, 640 * 480);
    }

    #[test]
    fn oblique_box_matches_ray_box_intersection() {
        let cam = PinholeCamera::ycb_video();
        let (lo, hi) = (
            Point3::new(-0.05f32, -0.03, 0.0),
            Point3::new(0.05f32, 0.03, 0.12),
        );
        let mesh =
            crate::TriangleMesh::axis_aligned_box(lo, hi, crate::FaceDiagonal::MinMax).unwrap();
        let eye = Point3::new(0.35f32, -0.4, 0.3);
        let pose = look_at(&eye, &Point3::new(0.0, 0.0, 0.06), &Vector3::z()).unwrap();
        let image = render_depth(&mesh, &cam, &pose).unwrap();
        // Slab method in the world frame, depth = camera z of the entry point.
        let reference = |u: usize, v: usize| -> Option<f32> {
            let dir = pose.rotation * ray(&cam, u, v);
            let (mut t0, mut t1) = (0.0f32, f32::INFINITY);
            for i in 0..3 {
                let (a, b) = ((lo[i] - eye[i]) / dir[i], (hi[i] - eye[i]) / dir[i]);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
            (t0 <= t1).then_some(t0)
        };
        let (mut both, mut mismatched) = (0, 0);
        for v in 0..480 {
            for u in 0..640 {
                match (image.get(u as u32, v as u32), reference(u, v)) {
                    (Some(got), Some(expected)) => {
                        assert!(
                            (got - expected).abs() < 1e-5,
                            "({u},{v}) {got} vs {expected}"
                        );
                        both += 1;
                    }
                    (None, None) => {}
                    _ => {
                        // Only a ray grazing the silhouette may disagree.
                        let near_edge =
                            [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)]
                                .iter()
                                .any(|(du, dv)| {
                                    let (nu, nv) = (u as i64 + du, v as i64 + dv);
                                    (0..640).contains(&nu)
                                        && (0..480).contains(&nv)
                                        && reference(nu as usize, nv as usize).is_some()
                                            != reference(u, v).is_some()
                                });
                        assert!(near_edge, "({u},{v}) disagrees away from the silhouette");
                        mismatched += 1;
                    }
                }
            }
        }
        assert!(both > 5000, "{both}");
        assert!(mismatched * 100 < both, "{mismatched} of {both}");
    }

    #[test]
    fn geometry_behind_the_camera_is_clipped_not_smeared() {
        // A floor 0.1 m below the camera (camera y is down) reaching from 5 m
        // behind to 5 m ahead: pixels below the horizon see it at z = 0.1 / y',
        // pixels above it see nothing. Projecting the vertices behind the camera
        // without clipping would paint the upper half too.
        let cam = PinholeCamera::ycb_video();
        let floor = quad([
            Point3::new(-5.0, 0.1, -5.0),
            Point3::new(-5.0, 0.1, 5.0),
            Point3::new(5.0, 0.1, 5.0),
            Point3::new(5.0, 0.1, -5.0),
        ]);
        let image = render_depth(&floor, &cam, &Isometry3::identity()).unwrap();
        for v in 0..480u32 {
            for u in 0..640u32 {
                let r = ray(&cam, u as usize, v as usize);
                let z = 0.1 / r.y;
                let inside = r.y > 0.0 && z <= 5.0 && (z * r.x).abs() <= 5.0;
                match image.get(u, v) {
                    Some(got) => {
                        assert!(inside, "({u},{v}) sees {got} above the horizon");
                        assert!((got - z).abs() < 1e-5 * z, "({u},{v}) {got} vs {z}");
                    }
                    // The far edge at 5 m may miss by a grazing pixel.
                    None => assert!(!inside || z > 4.9, "({u},{v}) misses the floor at {z}"),
                }
            }
        }
        let behind = quad([
            Point3::new(-1.0, -1.0, -0.5),
            Point3::new(1.0, -1.0, -0.5),
            Point3::new(1.0, 1.0, -0.5),
            Point3::new(-1.0, 1.0, -0.5),
        ]);
        assert_eq!(
            render_depth(&behind, &cam, &Isometry3::identity())
                .unwrap()
                .valid_count(),
            0
        );
    }

    #[test]
    fn depth_pixels_back_project_onto_the_surface_in_the_world_frame() {
        let cam = PinholeCamera::ycb_video();
        // The world plane z = 0.02 seen from above at an angle.
        let plane = quad([
            Point3::new(-0.3, -0.3, 0.02),
            Point3::new(0.3, -0.3, 0.02),
            Point3::new(0.3, 0.3, 0.02),
            Point3::new(-0.3, 0.3, 0.02),
        ]);
        let pose = look_at(
            &Point3::new(0.2, -0.5, 0.6),
            &Point3::origin(),
            &Vector3::z(),
        )
        .unwrap();
        let image = render_depth(&plane, &cam, &pose).unwrap();
        let cloud = image.to_point_cloud(&cam, &pose);
        assert_eq!(cloud.len(), image.valid_count());
        assert!(cloud.len() > 10_000);
        for p in cloud.points() {
            assert!((p.z - 0.02).abs() < 1e-5, "{p}");
            assert!(p.x.abs() <= 0.3 + 1e-4 && p.y.abs() <= 0.3 + 1e-4, "{p}");
            // And it projects back to an integer pixel centre.
            let (u, v) = cam.project(&(pose.inverse() * p)).unwrap();
            assert!(
                (u - u.round()).abs() < 1e-2 && (v - v.round()).abs() < 1e-2,
                "({u}, {v})"
            );
        }
    }

    #[test]
    fn bad_images_views_and_cameras_are_errors() {
        assert!(matches!(
            DepthImage::new(2, 2, vec![0.0; 3]),
            Err(CloudError::AttributeLength {
                expected: 4,
                found: 3,
                ..
            })
        ));
        assert!(matches!(
            DepthImage::new(1, 2, vec![0.5, f32::NAN]),
            Err(CloudError::NonFinite { index: 1, .. })
        ));
        assert_err!(
            DepthImage::new(1, 1, vec![-0.5]),
            crate::CloudError::NonFinite { .. }
        );
        let mesh = quad([Point3::origin(); 4]);
        let cam = PinholeCamera {
            width: 100_000,
            ..PinholeCamera::ycb_video()
        };
        assert_err!(
            render_depth(&mesh, &cam, &Isometry3::identity()),
            crate::CloudError::InvalidParameter { .. }
        );
        let aabb = (Point3::new(-0.1, -0.1, 0.0), Point3::new(0.1, 0.1, 0.2));
        assert_err!(
            random_view_around(aabb, (0.9, 0.5), 0),
            crate::CloudError::InvalidParameter { .. }
        );
        assert_err!(
            random_view_around(aabb, (0.0, 0.5), 0),
            crate::CloudError::InvalidParameter { .. }
        );
        assert_err!(
            random_view_around((aabb.1, aabb.0), (0.5, 0.9), 0),
            crate::CloudError::InvalidParameter { .. }
        );
        let mut view = random_view_around(aabb, (0.5, 0.9), 0).unwrap();
        view.depth_noise_std_m = -1.0;
        assert_err!(
            simulate_partial_view(&mesh, &view),
            crate::CloudError::InvalidParameter { .. }
        );
        view.depth_noise_std_m = 0.0;
        view.eye = view.target;
        assert_err!(
            simulate_partial_view(&mesh, &view),
            crate::CloudError::InvalidParameter { .. }
        );
    }
}
