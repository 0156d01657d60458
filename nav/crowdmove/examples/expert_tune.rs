//! Tuning aid (not a benchmark): the privileged expert and ORCA on the
//! circle crossing of a TUNING seed (never the evaluation seed 1000).
//! `cargo run -p sheepdog-crowdmove --example expert_tune -- EPISODES SEED [HUMANS]`
use sheepdog_crowdmove::controller::OrcaController;
use sheepdog_crowdmove::eval::crowdnav;
use sheepdog_crowdmove::expert::PrivilegedExpert;
use sheepdog_crowdmove::scenes::CircleCrossing;
use sheepdog_crowdmove::world::Kinematics;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let episodes: usize = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(100);
    let seed: u64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(7);
    let humans: usize = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(5);
    for kin in [Kinematics::Holonomic] {
        let sc = CircleCrossing { humans, kinematics: kin, ..Default::default() };
        let t = std::time::Instant::now();
        let e = crowdnav(&sc, episodes, seed, &mut PrivilegedExpert::default(), &|| {});
        println!("expert {kin:?} {humans}: {e:?} {:.1}s", t.elapsed().as_secs_f64());
        let o = crowdnav(&sc, episodes, seed, &mut OrcaController::baseline(), &|| {});
        println!("orca   {kin:?} {humans}: {o:?}");
    }
}
