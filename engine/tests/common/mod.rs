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

/// ||a - b|| / ||b||.
pub fn rel_l2(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len(), "length mismatch");
    let num: f64 = a.iter().zip(b).map(|(x, y)| ((*x - *y) as f64).powi(2)).sum();
    let den: f64 = b.iter().map(|y| (*y as f64).powi(2)).sum();
    (num / den.max(1e-30)).sqrt()
}

pub fn max_abs(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// The shared data folder: `$SHEEPDOG_SHARED`, else `../shared` beside the repository.
pub fn shared() -> std::path::PathBuf {
    std::env::var_os("SHEEPDOG_SHARED")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared"))
}

pub fn shared_file(rel: &str) -> std::path::PathBuf {
    let p = shared().join(rel);
    assert!(p.is_file(), "test data missing: {} (set SHEEPDOG_SHARED)", p.display());
    p
}
