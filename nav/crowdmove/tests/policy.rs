//! The policy: the engine's graph (both backends) against candle on the
//! same weights and inputs; training determinism; the planner adapter.

use std::sync::OnceLock;

use rand::{Rng, SeedableRng};
use sheepdog_crowdmove::inference::EnginePolicy;
use sheepdog_crowdmove::policy::{Policy, BEAMS, STACK};
use sheepdog_crowdmove::train::{train, TrainConfig};
use sheepdog_engine::{BackendKind, Device};

fn device(kind: BackendKind) -> Device {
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

fn inputs(n: usize, seed: u64) -> (Vec<f32>, Vec<f32>) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let scans = (0..n * STACK * BEAMS).map(|_| rng.gen_range(-0.5f32..0.5)).collect();
    let aux = (0..n).flat_map(|_| [rng.gen_range(0.0f32..8.0), rng.gen_range(-3.1f32..3.1), rng.gen_range(0.0f32..1.0), rng.gen_range(-1.0f32..1.0)]).collect();
    (scans, aux)
}

fn engine_matches_candle(kind: BackendKind) {
    let dir = std::env::temp_dir().join(format!("crowdmove-eq-{}-{kind:?}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("policy.safetensors");
    let policy = Policy::init(&mut sheepdog_crowdmove::rng(3)).unwrap();
    // Larger heads than at initialisation so both activations leave their linear range.
    for (name, v) in &policy.vars {
        if name.starts_with("actor") {
            v.set(&(v.as_tensor() * 20.0).unwrap()).unwrap();
        }
    }
    policy.save(&path).unwrap();
    let mut engine = EnginePolicy::load(&path, device(kind)).unwrap();
    for n in [1, 5] {
        let (scans, aux) = inputs(n, 11 + n as u64);
        let (want, ..) = policy.forward_host(&scans, &aux).unwrap();
        let got = engine.infer(&scans, &aux).unwrap();
        assert_eq!(got.len(), n);
        for (g, w) in got.iter().zip(&want) {
            for d in 0..2 {
                assert!((g[d] - w[d]).abs() <= 1e-5, "{kind:?} batch {n}: engine {g:?} candle {w:?}");
            }
        }
        assert!(want.iter().any(|w| w[0] > 0.05 && w[0] < 0.95), "inputs exercise the sigmoid: {want:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn engine_cpu_output_equals_candle() {
    engine_matches_candle(BackendKind::Cpu);
}

#[test]
fn engine_gpu_output_equals_candle() {
    engine_matches_candle(BackendKind::Gpu);
}

fn tiny() -> TrainConfig {
    TrainConfig { steps: 200, envs: 2, horizon: 16, epochs: 1, minibatch: 64, imitation_samples: 150, imitation_rounds: 2, imitation_epochs: 2, seed: 5, ..Default::default() }
}

#[test]
fn training_is_deterministic_per_seed_and_imitation_fits_the_expert() {
    let (a, ra) = train(&tiny(), &mut |_, _, _| {}).unwrap();
    let (b, _) = train(&tiny(), &mut |_, _, _| {}).unwrap();
    for ((na, va), (_, vb)) in a.vars.iter().zip(&b.vars) {
        let x: Vec<f32> = va.as_tensor().flatten_all().unwrap().to_vec1().unwrap();
        let y: Vec<f32> = vb.as_tensor().flatten_all().unwrap().to_vec1().unwrap();
        assert_eq!(x, y, "tensor {na} differs between two runs of one seed");
    }
    let im: Vec<_> = ra.curve.iter().filter(|p| p.phase == "imitation").collect();
    assert_eq!(im.len(), 2);
    assert!(ra.curve.iter().any(|p| p.phase == "ppo"));
    assert!(ra.ppo_samples >= 200);
    // The imitation loss (MSE to the expert's commands) falls below the
    // variance of a constant guess of the labels' range.
    assert!(im[1].loss < 0.1, "{:?}", im[1]);
    let mut other = tiny();
    other.seed = 6;
    let (c, _) = train(&other, &mut |_, _, _| {}).unwrap();
    let w = |p: &Policy| -> Vec<f32> { p.vars[0].1.as_tensor().flatten_all().unwrap().to_vec1().unwrap() };
    assert_ne!(w(&a), w(&c));
}

/// The network and the loss can represent the expert: fitted on 128
/// expert-labelled states it reproduces their labels (an error far below
/// the free-space command's, which ignores the scans).
#[test]
fn imitation_overfits_a_small_set_of_expert_states() {
    use candle_nn::{AdamW, Optimizer, ParamsAdamW};
    use sheepdog_crowdmove::expert::PrivilegedExpert;
    use sheepdog_crowdmove::rollout::Envs;
    use sheepdog_crowdmove::train::{action_error, collect_round, fit_imitation, Dataset, ImitationLoss};
    let mut rng = sheepdog_crowdmove::rng(4);
    let mut full = Dataset::default();
    collect_round(None, &mut Envs::new(4, 1, 4, 40.0), &PrivilegedExpert::default(), 1.0, 1200, &mut rng, &mut full).unwrap();
    // Every 9th state, so that the set holds avoiding ones.
    let data = full.subset(&(0..full.len()).step_by(9).take(128).collect::<Vec<_>>());
    let avoiding = data.avoiding.iter().filter(|x| **x).count();
    assert!(avoiding >= 5, "only {avoiding} avoiding states of 128");
    let policy = Policy::init(&mut sheepdog_crowdmove::rng(2)).unwrap();
    let (before, _) = action_error(&policy, &data).unwrap();
    let mut opt = AdamW::new(policy.trainable(), ParamsAdamW { lr: 1e-3, weight_decay: 0.0, ..Default::default() }).unwrap();
    fit_imitation(&policy, &mut opt, &data, 240, 32, 0.0, ImitationLoss::Mse, &mut rng).unwrap();
    let (all, avoid) = action_error(&policy, &data).unwrap();
    assert!(all < 0.01 && avoid < 0.03, "after fitting: mse {all} (avoiding {avoid}), before {before}");
    assert!(before > 0.1, "the fresh net is not already there: {before}");
}

/// Why the imitation loss is L1: one observation labelled "turn left, go"
/// in 6 of 10 copies and "turn right, stop" in 4 (the expert's two ways
/// past a pedestrian). Squared error fits the mean of the labels, a
/// nearly straight, half-speed command between the two; absolute error
/// fits the median, the majority's command.
#[test]
fn l1_imitation_commits_to_the_majority_command_where_mse_averages() {
    use candle_nn::{AdamW, Optimizer, ParamsAdamW};
    use sheepdog_crowdmove::expert::PrivilegedExpert;
    use sheepdog_crowdmove::rollout::Envs;
    use sheepdog_crowdmove::train::{collect_round, fit_imitation, Dataset, ImitationLoss};
    let mut rng = sheepdog_crowdmove::rng(4);
    let mut one = Dataset::default();
    collect_round(None, &mut Envs::new(1, 1, 4, 40.0), &PrivilegedExpert::default(), 1.0, 1, &mut rng, &mut one).unwrap();
    let mut data = one.subset(&[0; 10]);
    for k in 0..10 {
        let label = if k < 6 { [1.0, 0.9] } else { [0.0, -0.9] };
        data.labels[2 * k..2 * k + 2].copy_from_slice(&label);
    }
    let fit = |loss: ImitationLoss| -> [f32; 2] {
        let policy = Policy::init(&mut sheepdog_crowdmove::rng(2)).unwrap();
        let mut opt = AdamW::new(policy.trainable(), ParamsAdamW { lr: 1e-3, weight_decay: 0.0, ..Default::default() }).unwrap();
        fit_imitation(&policy, &mut opt, &data, 300, 10, 0.0, loss, &mut sheepdog_crowdmove::rng(3)).unwrap();
        policy.forward_host(&data.scans[..STACK * BEAMS], &data.aux[..4]).unwrap().0[0]
    };
    let (mse, l1) = (fit(ImitationLoss::Mse), fit(ImitationLoss::L1));
    // The mean of the labels: speed 0.6, yaw rate 0.18.
    assert!((mse[0] - 0.6).abs() < 0.1 && (mse[1] - 0.18).abs() < 0.1, "mse fit {mse:?}");
    assert!(l1[0] > 0.85 && l1[1] > 0.75, "l1 fit {l1:?}");
}
