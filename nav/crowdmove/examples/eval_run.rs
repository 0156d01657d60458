//! The same evaluation as `sheepdog eval crowdnav` / `sheepdog eval room`
//! (the same library calls, the same JSON), for a build that has only this
//! crate: `cargo run -p sheepdog-crowdmove --example eval_run -- crowdnav
//! EPISODES SEED POLICY OUT.json` or `-- room MINUTES SEED POLICY OUT.json`.
use std::path::PathBuf;

use sheepdog_crowdmove::controller::OrcaController;
use sheepdog_crowdmove::eval::{benchmark, room_run};
use sheepdog_crowdmove::expert::PrivilegedExpert;
use sheepdog_crowdmove::inference::{time_one_inference, CrowdMoveController, EnginePolicy};
use sheepdog_engine::Device;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let usage = "crowdnav|room N SEED POLICY OUT.json";
    let what = a.get(1).expect(usage).clone();
    let n: f64 = a.get(2).and_then(|s| s.parse().ok()).expect(usage);
    let seed: u64 = a.get(3).and_then(|s| s.parse().ok()).expect(usage);
    let policy_path = PathBuf::from(a.get(4).expect(usage));
    let out = PathBuf::from(a.get(5).expect(usage));
    let mut policy = EnginePolicy::load(&policy_path, Device::Cpu).expect("policy");
    let adapter = policy.adapter_name();
    let ms = time_one_inference(&mut policy, 200).expect("timing");
    let mut cm = CrowdMoveController { policy };
    let started = std::time::Instant::now();
    let mut value = if what == "crowdnav" {
        serde_json::to_value(benchmark(n as usize, seed, &mut cm, &|| {})).unwrap()
    } else {
        let ours = room_run(n, 6, seed, &mut cm);
        let orca = room_run(n, 6, seed, &mut OrcaController::baseline());
        let expert = room_run(n, 6, seed, &mut PrivilegedExpert::default());
        let mut v = serde_json::to_value(&ours).unwrap();
        v["orca"] = serde_json::to_value(&orca).unwrap();
        v["privileged_expert"] = serde_json::to_value(&expert).unwrap();
        v["seed"] = serde_json::json!(seed);
        v["pedestrians"] = serde_json::json!(6);
        v
    };
    value["adapter"] = serde_json::json!(adapter);
    value["inference_ms"] = serde_json::json!(ms);
    value["wall_s"] = serde_json::json!(started.elapsed().as_secs_f64());
    value["policy_file"] = serde_json::json!(policy_path.display().to_string());
    let text = serde_json::to_string_pretty(&value).unwrap();
    std::fs::write(&out, &text).expect("writing the report");
    println!("{text}");
}
