//! Shared helpers for the engine's test suites.
#![allow(dead_code)]

use std::sync::OnceLock;

use rand::{Rng, SeedableRng};
use sheepdog_engine::{BackendKind, Device};

/// The device of a backend, created once per test binary. A GPU test that
/// finds no adapter fails here, loudly.
pub fn device(kind: BackendKind) -> Device {
    static GPU: OnceLock<Device> = OnceLock::new();
    match kind {
        BackendKind::Cpu => Device::Cpu,
        _ => GPU
            .get_or_init(|| match Device::new(BackendKind::Gpu) {
                Ok(d) => d,
                Err(e) => panic!("GPU backend test needs an adapter (lavapipe in CI): {e}"),
            })
            .clone(),
    }
}

pub fn random(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n).map(|_| rng.gen_range(-1.0f32..1.0)).collect()
}

#[allow(unused_imports)]
pub use sheepdog_engine::metrics::{max_abs, rel_l2};

