//! A fresh decoder's first layer: latent columns as PyTorch initialises the concatenated
//! layer, seed columns as it initialises a layer over the seeds alone (the PyTorch
//! reference's `W_s`), so a new surface starts spread over its seed square, not at a point.

mod common;

use completion::{EncoderKind, SeedKind, TransSc};
use nn::Par;

#[test]
fn seed_columns_span_the_seed_fan_and_latent_columns_the_whole_fan() {
    let cfg = common::tiny(EncoderKind::PointNet, SeedKind::Flat, 40);
    let latent = cfg.encoder_widths.latent;
    let (sd, w0) = (2usize, cfg.decoder.widths[0]);
    let m = TransSc::new(cfg, 3, Par::Seq).unwrap();
    for k in 0..2 {
        let p = m.store.param(&format!("decoder.{k}.conv1.weight")).unwrap();
        let w = m.store.value(p).unwrap();
        assert_eq!(w.len(), w0 * (latent + sd));
        let (mut lat, mut seed) = (0.0f32, 0.0f32);
        for row in w.chunks_exact(latent + sd) {
            lat = row[..latent].iter().fold(lat, |a, v| a.max(v.abs()));
            seed = row[latent..].iter().fold(seed, |a, v| a.max(v.abs()));
        }
        let (b_lat, b_seed) = (
            1.0 / ((latent + sd) as f32).sqrt(),
            1.0 / (sd as f32).sqrt(),
        );
        // Uniform draws: the largest of hundreds (latent) or 32 (seed) lies near the bound.
        assert!(
            lat <= b_lat && lat > 0.9 * b_lat,
            "latent columns: max {lat}, bound {b_lat}"
        );
        assert!(
            seed <= b_seed && seed > 0.7 * b_seed,
            "seed columns: max {seed}, bound {b_seed}"
        );
    }
}
