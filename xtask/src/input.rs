//! The checks every command makes on a cloud file it reads: non-finite points dropped and
//! counted (on stderr, and in `--json` where the command has it), and the rest checked to be
//! metres of a plausible extent (`cloud::check_metric_extent`: 1 mm to 100 m), so that a file
//! in millimetres or one point at 3e38 is refused with the file and the value instead of
//! turning into a silently wrong result.

use std::path::Path;

use anyhow::{Context, bail};
use cloud::PointCloud;

/// A cloud file as a command uses it.
pub struct InputCloud {
    pub cloud: PointCloud,
    /// Points dropped for a NaN or infinite coordinate.
    pub non_finite_dropped: usize,
}

/// What to do with a cloud whose extent is not plausible metres.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExtentPolicy {
    /// Refuse it: commands that plan in metres (completion, grasps).
    Refuse,
    /// Say so and go on: `metrics` measures in whatever unit the files share.
    Warn,
}

/// Reads `path` (any cloud format) and checks it; `what` names it in messages (`--input`).
pub fn read_metric_cloud(path: &Path, what: &str) -> anyhow::Result<InputCloud> {
    read_cloud_checked(path, what, ExtentPolicy::Refuse)
}

/// [`read_metric_cloud`] with a choice of what an implausible extent does.
pub fn read_cloud_checked(
    path: &Path,
    what: &str,
    policy: ExtentPolicy,
) -> anyhow::Result<InputCloud> {
    let report = cloud::io::read_point_cloud_reporting(path)
        .with_context(|| format!("reading {what} {}", path.display()))?;
    let (cloud, dropped) = (report.cloud, report.non_finite_dropped);
    if dropped > 0 {
        eprintln!(
            "warning: {}: dropped {dropped} points with a NaN or infinite coordinate ({} kept)",
            path.display(),
            cloud.len()
        );
    }
    if cloud.is_empty() {
        bail!(
            "{what} {} holds no point{}",
            path.display(),
            if dropped > 0 {
                " with finite coordinates"
            } else {
                ""
            }
        );
    }
    match (check_metric(&cloud, path), policy) {
        (Ok(()), _) => {}
        (Err(e), ExtentPolicy::Refuse) => return Err(e),
        (Err(e), ExtentPolicy::Warn) => {
            eprintln!("warning: {e}; the results are in the files' own unit")
        }
    }
    Ok(InputCloud {
        cloud,
        non_finite_dropped: dropped,
    })
}

/// [`cloud::check_metric_extent`] for a cloud that came from `source` some other way (a bag).
pub fn check_metric(cloud: &PointCloud, source: &Path) -> anyhow::Result<()> {
    cloud::check_metric_extent(cloud, source).map_err(anyhow::Error::from)
}

/// Errors unless every coordinate of `points` is finite: no command writes a NaN or an
/// infinity and exits 0. `what` names the output.
pub fn ensure_finite(points: &[nalgebra::Point3<f32>], what: &str) -> anyhow::Result<()> {
    if let Some(i) = points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        bail!(
            "{what}: point {i} is not finite ({:?}); nothing was written. This is a bug when \
             the input passed its checks: please report it with the input file",
            points[i]
        );
    }
    Ok(())
}

/// A flag's `X,Y,Z` point in metres (`--viewpoint`), for clap's `value_parser`.
pub fn parse_point(s: &str) -> Result<[f32; 3], String> {
    parse_finite_numbers(s, "X,Y,Z", " in metres", "three")
}

/// A flag's `A,B,C,D` plane A·x + B·y + C·z + D = 0 (`--table`), for clap's `value_parser`.
pub fn parse_plane(s: &str) -> Result<[f32; 4], String> {
    parse_finite_numbers(s, "A,B,C,D", " (the plane A·x + B·y + C·z + D = 0)", "four")
}

/// `N` comma-separated finite numbers; the errors name the expected `fields` (`"X,Y,Z"`),
/// with `hint` after them when a number does not parse and `count` when there are not `N`.
fn parse_finite_numbers<const N: usize>(
    s: &str,
    fields: &str,
    hint: &str,
    count: &str,
) -> Result<[f32; N], String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|t| t.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("expected {fields}{hint}: {e}"))?;
    match <[f32; N]>::try_from(v) {
        Ok(a) if a.iter().all(|c| c.is_finite()) => Ok(a),
        _ => Err(format!(
            "expected {count} finite numbers {fields}, found {s:?}"
        )),
    }
}
