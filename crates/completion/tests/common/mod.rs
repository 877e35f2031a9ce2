//! Shared tiny configurations for the integration tests.

#![allow(dead_code)]

use completion::{DecoderConfig, EncoderKind, EncoderWidths, ModelConfig, SeedKind};

/// Widths small enough that finite differences over every tensor take a moment.
pub fn tiny(encoder: EncoderKind, seed: SeedKind, output_points: usize) -> ModelConfig {
    ModelConfig {
        encoder,
        encoder_widths: EncoderWidths {
            point: vec![8, 16],
            latent: 24,
            heads: 2,
            feed_forward: 12,
            dropout: 0.1,
        },
        decoder: DecoderConfig {
            surfaces: 2,
            seed,
            widths: [16, 10, 8],
            output_points,
        },
    }
}
