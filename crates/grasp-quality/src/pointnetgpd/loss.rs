//! Softmax and the softmax cross-entropy loss over class logits, with its gradient: PyTorch's
//! `F.nll_loss(F.log_softmax(x), target)` with the default mean over the batch, natural log.
//!
//! The nn crate has no classification loss (its networks regress point sets), so it lives
//! here. Both are computed with the max-subtracted log-sum-exp, so large logits do not
//! overflow; sums are accumulated in f64.

use super::error::{Result, invalid_input};

fn check_logits(logits: &[f32], classes: usize) -> Result<usize> {
    if classes == 0 || !logits.len().is_multiple_of(classes) {
        return Err(invalid_input(
            "logits",
            format!(
                "{} values do not form rows of {classes} classes",
                logits.len()
            ),
        ));
    }
    Ok(logits.len() / classes)
}

/// `ln Σ exp(row)` and the row's maximum.
fn log_sum_exp(row: &[f32]) -> (f64, f64) {
    let max = row.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v)) as f64;
    let sum: f64 = row.iter().map(|&v| (v as f64 - max).exp()).sum();
    (max + sum.ln(), max)
}

/// Row-wise softmax of `logits [rows, classes]`: each row becomes probabilities summing to 1.
pub fn softmax(logits: &[f32], classes: usize) -> Result<Vec<f32>> {
    check_logits(logits, classes)?;
    let mut out = Vec::with_capacity(logits.len());
    for row in logits.chunks_exact(classes) {
        let (lse, _) = log_sum_exp(row);
        out.extend(row.iter().map(|&v| (v as f64 - lse).exp() as f32));
    }
    Ok(out)
}

/// Mean over rows of `−ln softmax(logits[r])[labels[r]]` for `logits [rows, classes]` and one
/// label per row. If `dlogits` is given, its `rows × classes` values are **overwritten** with
/// the loss's gradient, `(softmax(logits[r]) − onehot(labels[r])) / rows`. Errors on a label
/// not below `classes`, a length mismatch, no rows, or non-finite logits.
pub fn softmax_cross_entropy(
    logits: &[f32],
    labels: &[u8],
    classes: usize,
    dlogits: Option<&mut [f32]>,
) -> Result<f64> {
    let rows = check_logits(logits, classes)?;
    if rows == 0 || labels.len() != rows {
        return Err(invalid_input(
            "labels",
            format!(
                "{} labels for {rows} rows of logits (need one per row, at least one)",
                labels.len()
            ),
        ));
    }
    if let Some(i) = labels.iter().position(|&l| l as usize >= classes) {
        return Err(invalid_input(
            format!("label {i}"),
            format!("class {} is not below the {classes} classes", labels[i]),
        ));
    }
    if let Some(i) = logits.iter().position(|v| !v.is_finite()) {
        return Err(invalid_input(
            "logits",
            format!("logit {} of row {} is not finite", i % classes, i / classes),
        ));
    }
    if let Some(d) = &dlogits
        && d.len() != logits.len()
    {
        return Err(invalid_input(
            "dlogits",
            format!(
                "{} values, expected {} ([rows={rows}, classes={classes}])",
                d.len(),
                logits.len()
            ),
        ));
    }
    let mut total = 0.0f64;
    let inv_rows = 1.0 / rows as f64;
    let mut dlogits = dlogits;
    for (r, (row, &label)) in logits.chunks_exact(classes).zip(labels).enumerate() {
        let (lse, _) = log_sum_exp(row);
        total += lse - row[label as usize] as f64;
        if let Some(d) = dlogits.as_deref_mut() {
            let drow = &mut d[r * classes..(r + 1) * classes];
            for (k, (dv, &v)) in drow.iter_mut().zip(row).enumerate() {
                let p = (v as f64 - lse).exp();
                let target = if k == label as usize { 1.0 } else { 0.0 };
                *dv = ((p - target) * inv_rows) as f32;
            }
        }
    }
    Ok(total * inv_rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pointnetgpd::PointNetGpdError;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn matches_closed_forms() {
        // Two equal logits: ln 2 whatever the label.
        let l = softmax_cross_entropy(&[0.3, 0.3], &[1], 2, None).unwrap();
        assert!((l - 2f64.ln()).abs() < 1e-12);
        // ln(1 + e^{-d}) for a margin d in favour of the label, stable for large margins.
        // The second row's label is 1000 nats behind: no overflow, no infinity.
        let l = softmax_cross_entropy(&[5.0, 1.0, 1000.0, 0.0], &[0, 1], 2, None).unwrap();
        let want = 0.5 * ((1.0 + (-4.0f64).exp()).ln() + 1000.0);
        assert!((l - want).abs() < 1e-9, "{l} vs {want}");
        let p = softmax(&[1000.0, 1000.0, 0.0, 1.0, 2.0, 3.0], 3).unwrap();
        assert!((p[0] - 0.5).abs() < 1e-6 && p[2] < 1e-30);
        let s: f32 = p[3..].iter().sum();
        assert!((s - 1.0).abs() < 1e-6 && p[5] > p[4] && p[4] > p[3]);
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (rows, classes) = (5, 3);
        let logits: Vec<f32> = (0..rows * classes)
            .map(|_| rng.random_range(-3.0f32..3.0))
            .collect();
        let labels: Vec<u8> = (0..rows)
            .map(|_| rng.random_range(0..classes as u8))
            .collect();
        let mut d = vec![f32::NAN; logits.len()];
        softmax_cross_entropy(&logits, &labels, classes, Some(&mut d)).unwrap();
        for i in 0..logits.len() {
            let eps = 1e-2f32;
            let mut up = logits.clone();
            up[i] += eps;
            let mut down = logits.clone();
            down[i] -= eps;
            let numeric = (softmax_cross_entropy(&up, &labels, classes, None).unwrap()
                - softmax_cross_entropy(&down, &labels, classes, None).unwrap())
                / (2.0 * eps as f64);
            assert!(
                (numeric - d[i] as f64).abs() < 1e-4,
                "logit {i}: analytic {}, numeric {numeric}",
                d[i]
            );
        }
        // Each row's gradient sums to zero (softmax minus a one-hot).
        for row in d.chunks_exact(classes) {
            assert!(row.iter().sum::<f32>().abs() < 1e-6);
        }
    }

    #[test]
    fn bad_labels_and_shapes_are_errors() {
        let e = softmax_cross_entropy(&[0.0; 4], &[0, 2], 2, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("label 1") && e.contains("class 2"), "{e}");
        assert!(matches!(
            softmax_cross_entropy(&[0.0; 4], &[0], 2, None),
            Err(PointNetGpdError::InvalidInput { .. })
        ));
        assert!(matches!(
            softmax_cross_entropy(&[0.0; 5], &[0, 0], 2, None),
            Err(PointNetGpdError::InvalidInput { .. })
        ));
        assert!(matches!(
            softmax_cross_entropy(&[], &[], 2, None),
            Err(PointNetGpdError::InvalidInput { .. })
        ));
        assert!(matches!(
            softmax_cross_entropy(&[f32::NAN, 0.0], &[0], 2, None),
            Err(PointNetGpdError::InvalidInput { .. })
        ));
        assert!(matches!(
            softmax_cross_entropy(&[0.0; 4], &[0, 1], 2, Some(&mut [0.0; 3])),
            Err(PointNetGpdError::InvalidInput { .. })
        ));
        assert!(matches!(
            softmax(&[0.0; 3], 2),
            Err(PointNetGpdError::InvalidInput { .. })
        ));
    }
}
