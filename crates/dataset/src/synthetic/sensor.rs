//! A structured-light depth sensor model (Kinect/RealSense-class, the kind of
//! camera YCB-Video was recorded with) that turns an ideal render into a
//! depth PNG's values. Applied in this order, each step seeded and consumed in
//! row-major pixel order so the same seed gives the same image:
//!
//! 1. **Shadow**: the projector sits [`SensorModel::baseline_m`] to the camera's
//!    +x. A pixel is dark when the projector's ray to its surface point is
//!    blocked; approximated in image space: a background pixel just to the +u
//!    side of a depth discontinuity (jump > [`SensorModel::edge_threshold_m`])
//!    is invalid for `baseline · f · (1/z_far − 1/z_near)` pixels, the disparity
//!    between the two surfaces.
//! 2. **Grazing dropout**: a pixel whose surface is seen at incidence angle θ
//!    (normal vs ray) is dropped with probability rising linearly from 0 at
//!    [`SensorModel::grazing_start_rad`] to 1 at [`SensorModel::grazing_end_rad`].
//! 3. **Edge / flying pixels**: a foreground pixel on a discontinuity becomes,
//!    with probability [`SensorModel::flying_pixel_probability`], a mixture
//!    `z_fg + s·(z_bg − z_fg)` with `s` uniform in (0, 1), as a sensor
//!    averaging over both surfaces does. Its label stays (label masks are
//!    drawn from geometry, not from depth), which is why pair extraction
//!    removes radius outliers.
//! 4. **Axial noise**: Gaussian, `σ(z) = a + b·(z − z₀)²` with Nguyen, Izadi and
//!    Lovell's (2012) Kinect fit `a = 1.2 mm`, `b = 1.9 mm/m²`, `z₀ = 0.4 m`.
//! 5. **Quantisation**: `round(z · factor_depth)` into u16 (YCB-Video's factor
//!    is 10000, 0.1 mm steps); depths outside `[min_depth_m, max_depth_m]`
//!    become 0 (no measurement), as out-of-range returns of a real sensor.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{DatasetError, Result};
use crate::synthetic::render::RenderedView;
use crate::ycb::GrayImage;

/// Parameters of the sensor model; [`Default`] gives the documented values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorModel {
    /// Noise floor `a`, metres.
    pub axial_noise_base_m: f32,
    /// Quadratic growth `b`, metres per metre².
    pub axial_noise_quadratic_per_m: f32,
    /// Depth of least noise `z₀`, metres.
    pub axial_noise_reference_m: f32,
    /// Incidence angle where dropout starts, radians (default 70°).
    pub grazing_start_rad: f32,
    /// Incidence angle where every pixel drops out, radians (default 85°).
    pub grazing_end_rad: f32,
    /// Depth jump between 4-neighbours that marks a discontinuity, metres.
    pub edge_threshold_m: f32,
    /// Chance that a foreground discontinuity pixel becomes a flying pixel.
    pub flying_pixel_probability: f32,
    /// Camera–projector baseline along camera +x, metres (0 = no shadows).
    pub baseline_m: f32,
    /// Nearest and farthest depth the sensor reports, metres.
    pub min_depth_m: f32,
    /// Farthest depth the sensor reports, metres.
    pub max_depth_m: f32,
    /// PNG value per metre.
    pub factor_depth: f64,
}

impl Default for SensorModel {
    fn default() -> Self {
        SensorModel {
            axial_noise_base_m: 0.0012,
            axial_noise_quadratic_per_m: 0.0019,
            axial_noise_reference_m: 0.4,
            grazing_start_rad: 70f32.to_radians(),
            grazing_end_rad: 85f32.to_radians(),
            edge_threshold_m: 0.02,
            flying_pixel_probability: 0.5,
            baseline_m: 0.075,
            min_depth_m: 0.2,
            max_depth_m: 6.0,
            factor_depth: 10000.0,
        }
    }
}

impl SensorModel {
    /// The ideal sensor: no noise, dropout, flying pixels or shadows; only
    /// quantisation and the depth range.
    pub fn ideal() -> Self {
        SensorModel {
            axial_noise_base_m: 0.0,
            axial_noise_quadratic_per_m: 0.0,
            grazing_start_rad: std::f32::consts::FRAC_PI_2,
            grazing_end_rad: std::f32::consts::FRAC_PI_2,
            flying_pixel_probability: 0.0,
            baseline_m: 0.0,
            ..SensorModel::default()
        }
    }

    /// Axial noise standard deviation at depth `z_m`, metres.
    pub fn axial_noise_std_m(&self, z_m: f32) -> f32 {
        let dz = z_m - self.axial_noise_reference_m;
        self.axial_noise_base_m + self.axial_noise_quadratic_per_m * dz * dz
    }

    fn validate(&self) -> Result<()> {
        let nonneg = [
            ("axial_noise_base_m", self.axial_noise_base_m),
            (
                "axial_noise_quadratic_per_m",
                self.axial_noise_quadratic_per_m,
            ),
            ("edge_threshold_m", self.edge_threshold_m),
            ("baseline_m", self.baseline_m),
            ("min_depth_m", self.min_depth_m),
        ];
        for (name, x) in nonneg {
            if !(x.is_finite() && x >= 0.0) {
                return Err(DatasetError::invalid(
                    name,
                    format!("{x} is not a finite value ≥ 0"),
                ));
            }
        }
        if !(0.0..=1.0).contains(&self.flying_pixel_probability) {
            return Err(DatasetError::invalid(
                "flying_pixel_probability",
                format!("{} is not in [0, 1]", self.flying_pixel_probability),
            ));
        }
        if !(self.grazing_start_rad <= self.grazing_end_rad && self.grazing_start_rad >= 0.0) {
            return Err(DatasetError::invalid(
                "grazing_start_rad",
                "need 0 ≤ grazing_start_rad ≤ grazing_end_rad",
            ));
        }
        if !(self.max_depth_m > self.min_depth_m && self.max_depth_m.is_finite()) {
            return Err(DatasetError::invalid(
                "max_depth_m",
                "must be finite and above min_depth_m",
            ));
        }
        let max_m = u16::MAX as f64 / self.factor_depth;
        if !(self.factor_depth.is_finite()
            && self.factor_depth > 0.0
            && (self.max_depth_m as f64) <= max_m)
        {
            return Err(DatasetError::invalid(
                "factor_depth",
                format!(
                    "{} must be positive with max_depth_m · factor_depth ≤ 65535",
                    self.factor_depth
                ),
            ));
        }
        Ok(())
    }

    /// The depth PNG values a sensor would return for `view`.
    pub fn apply(&self, view: &RenderedView, fx: f32, seed: u64) -> Result<GrayImage<u16>> {
        self.validate()?;
        let (w, h) = (view.width as usize, view.height as usize);
        let n = w * h;
        if view.depth_m.len() != n || view.cos_incidence.len() != n || view.label.len() != n {
            return Err(DatasetError::invalid(
                "view",
                format!(
                    "{}×{} view needs {n} pixels in each buffer",
                    view.width, view.height
                ),
            ));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let ideal = &view.depth_m;
        let mut depth = ideal.clone();
        let jump = |a: f32, b: f32| a > 0.0 && b > 0.0 && (a - b).abs() > self.edge_threshold_m;

        // 1. Shadows cast to +u by surfaces nearer than their +u neighbours.
        if self.baseline_m > 0.0 {
            for v in 0..h {
                let row = &ideal[v * w..(v + 1) * w];
                for u in 0..w.saturating_sub(1) {
                    let (near, far) = (row[u], row[u + 1]);
                    if jump(near, far) && near < far {
                        let disparity = self.baseline_m * fx * (1.0 / near - 1.0 / far);
                        let width = disparity.ceil().max(0.0) as usize;
                        for d in depth[v * w + u + 1..v * w + (u + 1 + width).min(w)].iter_mut() {
                            *d = 0.0;
                        }
                    }
                }
            }
        }

        let cos_start = self.grazing_start_rad.cos();
        let cos_end = self.grazing_end_rad.cos();
        // Pixel i is read from several buffers and its neighbours: an index loop.
        #[allow(clippy::needless_range_loop)]
        for i in 0..w * h {
            let z = depth[i];
            if z <= 0.0 {
                continue;
            }
            // 2. Grazing dropout (the draw happens for every valid pixel so
            // the stream does not depend on which pixels drop).
            let c = view.cos_incidence[i];
            let p_drop = if c <= cos_end {
                1.0
            } else if c >= cos_start {
                0.0
            } else {
                (cos_start - c) / (cos_start - cos_end)
            };
            let r_drop: f32 = rng.random();
            let r_fly: f32 = rng.random();
            let r_mix: f32 = rng.random();
            let n: f32 = StandardNormal.sample(&mut rng);
            if r_drop < p_drop {
                depth[i] = 0.0;
                continue;
            }
            // 3. Flying pixels on the near side of a discontinuity.
            let (u, v) = (i % w, i / w);
            let neighbours = [
                (u > 0).then(|| i - 1),
                (u + 1 < w).then(|| i + 1),
                (v > 0).then(|| i - w),
                (v + 1 < h).then(|| i + w),
            ];
            let farthest = neighbours
                .iter()
                .flatten()
                .map(|&j| ideal[j])
                .filter(|&zb| jump(z, zb) && zb > z)
                .fold(0.0f32, f32::max);
            let mut z_obs = z;
            if farthest > 0.0 && r_fly < self.flying_pixel_probability {
                z_obs = z + r_mix * (farthest - z);
            }
            // 4. Axial noise.
            z_obs += n * self.axial_noise_std_m(z_obs);
            depth[i] = z_obs;
        }

        // 5. Range and quantisation.
        let data = depth
            .iter()
            .map(|&z| {
                if z < self.min_depth_m || z > self.max_depth_m {
                    0
                } else {
                    (z as f64 * self.factor_depth).round() as u16
                }
            })
            .collect();
        Ok(GrayImage {
            width: view.width,
            height: view.height,
            data,
        })
    }
}
