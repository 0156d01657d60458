// Activations shared by the kernels that fuse them (prepended by the engine).
// Codes match engine::graph::Activation::code.
fn activate(x: f32, code: u32, alpha: f32) -> f32 {
    switch code {
        case 1u: { return max(x, 0.0); }
        case 2u: { return select(alpha * x, x, x >= 0.0); }
        case 3u: { return x / (1.0 + exp(-x)); }
        case 4u: { return 1.0 / (1.0 + exp(-x)); }
        // Clamped: some drivers' tanh overflows to NaN for large |x|.
        case 5u: { return tanh(clamp(x, -15.0, 15.0)); }
        default: { return x; }
    }
}

fn activate4(x: vec4<f32>, code: u32, alpha: f32) -> vec4<f32> {
    switch code {
        case 1u: { return max(x, vec4<f32>(0.0)); }
        case 2u: { return select(alpha * x, x, x >= vec4<f32>(0.0)); }
        case 3u: { return x / (vec4<f32>(1.0) + exp(-x)); }
        case 4u: { return vec4<f32>(1.0) / (vec4<f32>(1.0) + exp(-x)); }
        case 5u: { return tanh(clamp(x, vec4<f32>(-15.0), vec4<f32>(15.0))); }
        default: { return x; }
    }
}
