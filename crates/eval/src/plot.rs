//! PNG figures drawn without a font stack: the training loss curve (axes and ticks only; the
//! numbers go into a markdown sidecar) and point-cloud renders (input / output / ground truth
//! side by side). `cloud::raster::RgbImage` and its PNG encoder keep the dependency tree free
//! of system font libraries.

use std::path::Path;

use crate::error::{EvalError, Result};

use cloud::raster::{RgbImage, WHITE};
use nalgebra::Point3;

const LOSS_COLOR: [u8; 3] = [31, 119, 180];
const VAL_COLOR: [u8; 3] = [214, 39, 40];
const LR_COLOR: [u8; 3] = [44, 160, 44];
pub(crate) const AXIS_COLOR: [u8; 3] = [0, 0, 0];

/// Draws `log.jsonl`'s per-step `loss` (blue) and validation `val_emd` (red dots) against the
/// step on a log-scaled axis, and below them its per-step learning rate `lr` (green) on its
/// own, into `png`; writes the axis ranges and tick values to `md`.
pub fn write_loss_curve(log: &Path, png: &Path, md: &Path) -> Result<()> {
    let text = std::fs::read_to_string(log).map_err(|e| EvalError::io(log, e))?;
    let (mut train, mut val, mut lr) = (Vec::new(), Vec::new(), Vec::new());
    for line in text.lines() {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        let Some(step) = v["step"].as_f64() else {
            continue;
        };
        let positive = |key: &str| v[key].as_f64().filter(|l| l.is_finite() && *l > 0.0);
        if let Some(l) = positive("loss") {
            train.push((step, l));
        }
        if let Some(l) = positive("val_emd") {
            val.push((step, l));
        }
        if let Some(l) = positive("lr") {
            lr.push((step, l));
        }
    }
    // Loss and validation EMD share the upper panel; the learning rate, decades apart
    // from them, has the lower one. Both panels share the step axis.
    let (w, margin) = (800usize, 40i64);
    let (upper_h, lower_h) = (420i64, 160i64);
    let h = (margin + upper_h + margin + lower_h + margin) as usize;
    let mut canvas = RgbImage::new(w as u32, h as u32, WHITE);
    let x_max = train
        .iter()
        .chain(&val)
        .chain(&lr)
        .map(|p| p.0)
        .fold(1.0, f64::max);
    let px_w = w as i64 - 2 * margin;
    let upper = Panel::new(margin, upper_h, train.iter().chain(&val), (-3.0, 0.0));
    let lower = Panel::new(2 * margin + upper_h, lower_h, lr.iter(), (-5.0, -2.0));
    for panel in [&upper, &lower] {
        panel.axes(&mut canvas, margin, px_w);
    }
    let to_px = |panel: &Panel, step: f64, value: f64| {
        let x = margin + (step / x_max * px_w as f64).round() as i64;
        (x, panel.y(value))
    };
    for (panel, series, color) in [(&upper, &train, LOSS_COLOR), (&lower, &lr, LR_COLOR)] {
        for pair in series.windows(2) {
            canvas.line(
                to_px(panel, pair[0].0, pair[0].1),
                to_px(panel, pair[1].0, pair[1].1),
                color,
            );
        }
        if let [only] = series.as_slice() {
            let (x, y) = to_px(panel, only.0, only.1);
            canvas.dot(x, y, 2, color);
        }
    }
    for &(s, v) in &val {
        let (x, y) = to_px(&upper, s, v);
        canvas.dot(x, y, 3, VAL_COLOR);
    }
    canvas.write_png(png)?;
    let mut sidecar = format!(
        "# Loss curve ({})\n\n\
         - x axis (both panels): step, 0 to {x_max}; ticks every {}\n\
         - upper panel, y axis: log10 scale, 10^{} to 10^{}; one tick per decade; blue line: \
         training loss per step (normalised units); red dots: validation EMD\n\
         - lower panel, y axis: log10 scale, 10^{} to 10^{}; one tick per decade; green line: \
         learning rate per step\n\n",
        png.file_name()
            .map(|f| f.to_string_lossy())
            .unwrap_or_default(),
        x_max / 10.0,
        upper.lo,
        upper.hi,
        lower.lo,
        lower.hi,
    );
    if let (Some(first), Some(last)) = (train.first(), train.last()) {
        sidecar.push_str(&format!(
            "First step {}: loss {:.6}. Last step {}: loss {:.6}.\n",
            first.0, first.1, last.0, last.1
        ));
    }
    if let (Some(first), Some(last)) = (lr.first(), lr.last()) {
        sidecar.push_str(&format!(
            "Learning rate: {:e} at step {}, {:e} at step {}.\n",
            first.1, first.0, last.1, last.0
        ));
    }
    if let Some(v) = val.last() {
        sidecar.push_str(&format!(
            "Last validation (step {}): EMD {:.6}.\n",
            v.0, v.1
        ));
    }
    if let Some(best) = val.iter().min_by(|a, b| a.1.total_cmp(&b.1)) {
        sidecar.push_str(&format!(
            "Best validation (step {}): EMD {:.6}.\n",
            best.0, best.1
        ));
    }
    crate::table::write_text_atomically(md, &sidecar)
}

/// One panel of [`write_loss_curve`]: `height` pixels from `top`, a log10 axis from
/// decade `lo` to `hi` covering its values.
struct Panel {
    top: i64,
    height: i64,
    lo: f64,
    hi: f64,
}

impl Panel {
    fn new<'a>(
        top: i64,
        height: i64,
        values: impl Iterator<Item = &'a (f64, f64)>,
        empty: (f64, f64),
    ) -> Panel {
        let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.1.log10()), hi.max(p.1.log10()))
        });
        let (lo, hi) = if lo.is_finite() {
            (lo.floor(), hi.ceil().max(lo.floor() + 1.0))
        } else {
            empty
        };
        Panel {
            top,
            height,
            lo,
            hi,
        }
    }

    fn y(&self, value: f64) -> i64 {
        self.top + self.height
            - ((value.log10() - self.lo) / (self.hi - self.lo) * self.height as f64).round() as i64
    }

    /// Axes and ticks: 10 along the step axis, one per decade up the value axis.
    fn axes(&self, canvas: &mut RgbImage, left: i64, width: i64) {
        let bottom = self.top + self.height;
        canvas.line((left, bottom), (left + width, bottom), AXIS_COLOR);
        canvas.line((left, bottom), (left, self.top), AXIS_COLOR);
        for k in 0..=10 {
            let x = left + width * k / 10;
            canvas.line((x, bottom), (x, bottom + 6), AXIS_COLOR);
        }
        let decades = (self.hi - self.lo) as i64;
        for k in 0..=decades {
            let y = bottom - self.height * k / decades.max(1);
            canvas.line((left - 6, y), (left, y), AXIS_COLOR);
        }
    }
}

/// Renders clouds side by side (normalised coordinates, looking along −y with z up), each
/// panel `size` pixels square, one colour per panel.
pub fn render_clouds(path: &Path, clouds: &[&[Point3<f32>]], size: usize) -> Result<()> {
    const COLORS: [[u8; 3]; 3] = [[90, 90, 90], [31, 119, 180], [44, 160, 44]];
    let mut canvas = RgbImage::new((size * clouds.len().max(1)) as u32, size as u32, WHITE);
    let half = size as f32 / 2.0;
    for (k, cloud) in clouds.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        let x0 = (k * size) as f32;
        for p in cloud.iter() {
            // Unit ball → panel, 10 % margin.
            let x = x0 + half + p.x * half * 0.9;
            let y = half - p.z * half * 0.9;
            if x.is_finite() && y.is_finite() {
                canvas.dot(x as i64, y as i64, 1, color);
            }
        }
        if k > 0 {
            let x = (k * size) as i64;
            canvas.line((x, 0), (x, size as i64 - 1), AXIS_COLOR);
        }
    }
    Ok(canvas.write_png(path)?)
}

/// One bar of [`write_bar_chart`]: a value and an optional interval (whisker).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bar {
    /// The bar's height.
    pub value: f64,
    /// The whisker, low and high (`None`: no whisker).
    pub interval: Option<(f64, f64)>,
}

/// Grouped bars with whiskers, y from 0 to `y_max` with a tick every quarter; `values[g][s]`
/// is series `s` of group `g`, drawn in `colors[s]`. A legend row of colour squares (series
/// order) sits above the plot; labels and numbers go into the markdown next to the PNG.
pub fn write_bar_chart(
    path: &Path,
    colors: &[[u8; 3]],
    values: &[Vec<Bar>],
    y_max: f64,
) -> Result<()> {
    const BAR: usize = 12;
    const GAP: usize = 18;
    const LEFT: usize = 40;
    const TOP: usize = 30;
    const PLOT_H: usize = 240;
    let series = colors.len().max(1);
    let width = LEFT + values.len() * (series * BAR + GAP) + GAP;
    let height = TOP + PLOT_H + 20;
    let mut canvas = RgbImage::new(width.max(120) as u32, height as u32, WHITE);
    let y_max = if y_max.is_finite() && y_max > 0.0 {
        y_max
    } else {
        1.0
    };
    let y_of =
        |v: f64| (TOP + PLOT_H) as i64 - ((v / y_max).clamp(0.0, 1.0) * PLOT_H as f64) as i64;
    for (s, &color) in colors.iter().enumerate() {
        let x = (LEFT + s * 16) as i64;
        canvas.fill_rect((x, 8), (x + 10, 18), color);
    }
    let axis_x = LEFT as i64 - 4;
    canvas.line(
        (axis_x, TOP as i64),
        (axis_x, (TOP + PLOT_H) as i64),
        AXIS_COLOR,
    );
    canvas.line(
        (axis_x, (TOP + PLOT_H) as i64),
        (width as i64 - 4, (TOP + PLOT_H) as i64),
        AXIS_COLOR,
    );
    for q in 0..=4 {
        let y = y_of(y_max * q as f64 / 4.0);
        canvas.line((axis_x - 6, y), (axis_x, y), AXIS_COLOR);
        for x in (axis_x..width as i64 - 4).step_by(6) {
            canvas.put(x, y, [210, 210, 210]);
        }
    }
    for (g, bars) in values.iter().enumerate() {
        let x0 = LEFT + GAP / 2 + g * (series * BAR + GAP);
        for (s, bar) in bars.iter().enumerate().take(series) {
            let x = (x0 + s * BAR) as i64;
            let color = colors[s % colors.len()];
            if bar.value.is_finite() {
                canvas.fill_rect((x, y_of(bar.value)), (x + BAR as i64 - 2, y_of(0.0)), color);
            }
            if let Some((lo, hi)) = bar.interval.filter(|(a, b)| a.is_finite() && b.is_finite()) {
                let xm = x + (BAR as i64 - 2) / 2;
                canvas.line((xm, y_of(lo)), (xm, y_of(hi)), AXIS_COLOR);
                canvas.line((xm - 3, y_of(lo)), (xm + 3, y_of(lo)), AXIS_COLOR);
                canvas.line((xm - 3, y_of(hi)), (xm + 3, y_of(hi)), AXIS_COLOR);
            }
        }
    }
    Ok(canvas.write_png(path)?)
}
