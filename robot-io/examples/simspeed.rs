//! Quick timing of the simulator with 100 pedestrians.
use sheepdog_robot_io::sim::{run, RunOptions, Scenario};
use sheepdog_robot_io::sim::peds::CrowdConfig;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let cam_hz: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(10.0);
    let mut s = Scenario { duration_s: 10.0, crowd: CrowdConfig { count: 100, ..Default::default() }, ..Default::default() };
    s.camera.rate_hz = cam_hz;
    let t = std::time::Instant::now();
    let r = run(&s, RunOptions::default()).unwrap();
    eprintln!("cam {cam_hz} Hz: rtf {:.2} wall {:.2}", r.realtime_factor, t.elapsed().as_secs_f64());
}
