// Experiment (not committed): one conv layer's throughput on the GPU backend.
use std::sync::Arc;
use std::time::Instant;
use sheepdog_engine::{Activation, BackendKind, Conv2d, Device, Graph, Op, Shape};

fn cpu_secs() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap();
    let rest = &s[s.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
}

fn main() {
    let dev = Device::new(BackendKind::Gpu).unwrap();
    for (ic, oc, hw, k, s) in [(64, 64, 80, 3, 1), (64, 80, 80, 3, 1), (192, 128, 40, 1, 1), (16, 32, 320, 3, 2), (128, 128, 20, 3, 1)] {
        let mut g = Graph::new();
        let x = g.input(Shape::new(1, ic, hw, hw));
        let p = k / 2;
        let conv = Conv2d { weight: Arc::new(vec![0.01; oc * ic * k * k]), bias: Some(Arc::new(vec![0.0; oc])), out_channels: oc, kernel: (k, k), stride: (s, s), padding: (p, p, p, p), dilation: (1, 1), groups: 1, activation: Activation::Silu };
        let y = g.push(Op::Conv2d(conv), &[x], "conv").unwrap();
        g.mark_output(y);
        let flops = g.conv_flops();
        let mut c = dev.compile(&g).unwrap();
        let input = vec![0.5f32; ic * hw * hw];
        c.run(&[bytemuck::cast_slice(&input)]).unwrap();
        let runs = 5;
        let (c0, t0) = (cpu_secs(), Instant::now());
        for _ in 0..runs { c.run(&[bytemuck::cast_slice(&input)]).unwrap(); }
        let (cpu, wall) = ((cpu_secs() - c0) / runs as f64, t0.elapsed().as_secs_f64() / runs as f64);
        println!("{ic:>4}->{oc:<4} {hw}x{hw} k{k} s{s}: {:7.1} ms wall {:6.2} GFLOP/s, {:6.2} GFLOP per cpu-s", wall * 1e3, flops / wall / 1e9, flops / cpu / 1e9);
    }
}
