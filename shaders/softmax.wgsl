// Softmax over the channel axis at every (n, pixel); max-subtracted for range.

struct Params {
    n: u32, c: u32, hw: u32, _pad: u32,
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = flat_index(gid, nwg);
    if i >= p.n * p.hw {
        return;
    }
    let base = (i / p.hw) * p.c * p.hw + i % p.hw;
    var m = -3.4028235e38;
    for (var c = 0u; c < p.c; c++) {
        m = max(m, input[base + c * p.hw]);
    }
    var sum = 0.0;
    for (var c = 0u; c < p.c; c++) {
        let e = exp(input[base + c * p.hw] - m);
        output[base + c * p.hw] = e;
        sum += e;
    }
    for (var c = 0u; c < p.c; c++) {
        output[base + c * p.hw] /= sum;
    }
}
