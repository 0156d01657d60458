//! The longest and mean probe runs of the NDT scorer's open-addressing
//! voxel table (the GPU's: keys relative to the first voxel; the CPU's:
//! absolute keys) on the maps of the bench and of the loop test. A long
//! run costs little on the CPU (each lookup stops at its own end) but on a
//! SIMD adapter a group of lanes waits for its slowest lookup.
//!
//! cargo run -p sheepdog-localization --example ndt_hash_probe

use sheepdog_engine::ndt::ndt_hash;
use sheepdog_localization::synthetic::{accumulate, poses_along, SweepPattern};
use sheepdog_localization::{voxel_grid, NdtMap, NdtMapConfig, PointCloud};
use sheepdog_robot_io::sim::world::{default_campus, World};

fn probes(keys: &[[i32; 3]]) -> (usize, u32, f64) {
    let size = (keys.len() * 2).next_power_of_two().max(16);
    let mask = (size - 1) as u32;
    let mut used = vec![false; size];
    let (mut longest, mut total) = (0u32, 0u64);
    for k in keys {
        let mut h = ndt_hash(*k) & mask;
        let mut p = 0u32;
        while used[h as usize] {
            h = (h + 1) & mask;
            p += 1;
        }
        used[h as usize] = true;
        longest = longest.max(p);
        total += p as u64;
    }
    (size, longest, total as f64 / keys.len().max(1) as f64)
}

fn report(name: &str, map: &NdtMap) {
    for layer in &map.layers {
        let mut keys: Vec<[i32; 3]> = layer.voxels.keys().copied().collect();
        keys.sort_unstable();
        let o = keys[0];
        let rel: Vec<[i32; 3]> = keys.iter().map(|k| [k[0] - o[0], k[1] - o[1], k[2] - o[2]]).collect();
        let (size, cpu_l, cpu_m) = probes(&keys);
        let (_, gpu_l, gpu_m) = probes(&rel);
        println!("{name} {} m: {} voxels, table {size}: CPU keys longest {cpu_l} mean {cpu_m:.2}; GPU (relative) keys longest {gpu_l} mean {gpu_m:.2}", layer.resolution_m, keys.len());
    }
}

fn main() {
    let world = World::new(default_campus());
    let patrol = [[0.0, 0.0], [0.0, 35.0], [0.0, 0.0], [35.0, 0.0], [0.0, 0.0], [0.0, -35.0], [0.0, 0.0], [-35.0, 0.0], [0.0, 0.0]];
    let bench = voxel_grid(&PointCloud::from_points(accumulate(&world, &poses_along(&patrol, 4.0), &SweepPattern::default())), 0.04).unwrap();
    report("bench map", &NdtMap::build(&bench.points, &NdtMapConfig::default()).unwrap());
    let scn = sheepdog_robot_io::sim::Scenario::default();
    let mut path = vec![[scn.start.x, scn.start.y]];
    path.extend(scn.world.patrol.iter().copied());
    let w2 = World::new(scn.world.clone());
    let raw = accumulate(&w2, &poses_along(&path, 2.0), &SweepPattern { azimuth_steps: 900, ..Default::default() });
    let cloud = voxel_grid(&PointCloud::from_points(raw), 0.1).unwrap();
    report("loop-test map", &NdtMap::build(&cloud.points, &NdtMapConfig::default()).unwrap());
}
