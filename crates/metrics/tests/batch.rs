//! Batch APIs: same results as one-at-a-time calls, bit-identical across
//! thread counts, and the first failing pair reported by index.

mod common;

use common::{cube, sphere};
use metrics::batch::{chamfer_batch, emd_batch};
use metrics::emd::AuctionEmd;
use metrics::{MetricsError, chamfer_distance};
use nalgebra::Point3;

type OwnedPair = (Vec<Point3<f32>>, Vec<Point3<f32>>);

fn clouds() -> Vec<OwnedPair> {
    (0..7)
        .map(|k| {
            (
                sphere(120 + 10 * k, k as u64),
                cube(120 + 10 * k, 100 + k as u64),
            )
        })
        .collect()
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn batches_equal_single_calls_for_any_thread_count() {
    let owned = clouds();
    let pairs: Vec<_> = owned
        .iter()
        .map(|(a, b)| (a.as_slice(), b.as_slice()))
        .collect();
    let solver = AuctionEmd::new(1e-3).unwrap();
    let single_cd: Vec<_> = pairs
        .iter()
        .map(|(a, b)| chamfer_distance(a, b).unwrap())
        .collect();
    let single_emd: Vec<_> = pairs
        .iter()
        .map(|(a, b)| solver.solve(a, b).unwrap())
        .collect();
    for threads in [1, 2, 3] {
        assert_eq!(
            in_pool(threads, || chamfer_batch(&pairs)).unwrap(),
            single_cd
        );
        assert_eq!(
            in_pool(threads, || emd_batch(&solver, &pairs)).unwrap(),
            single_emd
        );
    }
}

#[test]
fn batches_report_the_first_failing_pair() {
    let owned = clouds();
    let mut pairs: Vec<_> = owned
        .iter()
        .map(|(a, b)| (a.as_slice(), b.as_slice()))
        .collect();
    let short = cube(3, 9);
    pairs[4].1 = &short;
    pairs[5].0 = &[];
    let err = in_pool(2, || emd_batch(&AuctionEmd::default(), &pairs)).unwrap_err();
    let MetricsError::InPair { index, source } = err else {
        panic!("{err:?}")
    };
    assert_eq!(index, 4);
    assert!(matches!(*source, MetricsError::SizeMismatch { .. }));
    let err = in_pool(2, || chamfer_batch(&pairs)).unwrap_err();
    assert!(
        matches!(err, MetricsError::InPair { index: 5, .. }),
        "{err}"
    );
    assert_eq!(chamfer_batch(&[]).unwrap(), vec![]);
}
