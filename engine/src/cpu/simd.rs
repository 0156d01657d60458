//! Activations over slices at the machine's SIMD width (AVX2 + FMA, chosen
//! at run time), for the epilogues that every convolution output passes
//! through. The scalar `Activation::apply` calls libm's `expf` once per
//! element; SiLU after each of YOLOv8n's convolutions is about 13 M of them
//! per 640 image. Here `exp` is Cephes' `expf` (range reduction by ln 2 in
//! two parts, degree-6 polynomial): within 2 ulp of libm's over the range
//! where the result is a normal float, so the CPU backend stays a float32
//! reference for the GPU kernels.

use std::sync::OnceLock;

use crate::graph::Activation;

/// Whether the AVX2 + FMA path runs on this CPU (checked once).
pub fn avx2_available() -> bool {
    static AVAILABLE: OnceLock<bool> = OnceLock::new();
    *AVAILABLE.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    })
}

/// `v = act(v)` over the slice.
pub fn activate(v: &mut [f32], act: Activation) {
    match act {
        Activation::None => {}
        Activation::Relu => v.iter_mut().for_each(|x| *x = x.max(0.0)),
        Activation::LeakyRelu(_) => v.iter_mut().for_each(|x| *x = act.apply(*x)),
        Activation::Silu | Activation::Sigmoid => {
            #[cfg(target_arch = "x86_64")]
            if avx2_available() {
                // SAFETY: the features were detected.
                return unsafe { exp_family_avx2(v, act == Activation::Silu) };
            }
            v.iter_mut().for_each(|x| *x = act.apply(*x));
        }
        Activation::Tanh => v.iter_mut().for_each(|x| *x = x.tanh()),
    }
}

/// `out = act(x)`.
pub fn activate_into(x: &[f32], act: Activation, out: &mut [f32]) {
    out.copy_from_slice(x);
    activate(out, act);
}

/// SiLU (`x / (1 + e^-x)`) or sigmoid (`1 / (1 + e^-x)`), eight lanes at a
/// time; the tail through the scalar definition.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn exp_family_avx2(v: &mut [f32], silu: bool) {
    use std::arch::x86_64::*;
    let one = _mm256_set1_ps(1.0);
    let mut chunks = v.chunks_exact_mut(8);
    for c in &mut chunks {
        // SAFETY: the chunk holds 8 floats.
        let x = unsafe { _mm256_loadu_ps(c.as_ptr()) };
        let e = exp_avx2(_mm256_sub_ps(_mm256_setzero_ps(), x));
        let d = _mm256_add_ps(one, e);
        let y = if silu { _mm256_div_ps(x, d) } else { _mm256_div_ps(one, d) };
        // SAFETY: as above.
        unsafe { _mm256_storeu_ps(c.as_mut_ptr(), y) };
    }
    let act = if silu { Activation::Silu } else { Activation::Sigmoid };
    for x in chunks.into_remainder() {
        *x = act.apply(*x);
    }
}

/// Cephes `expf` on eight lanes: `e^x = 2^n * e^r`, `n = round(x / ln 2)`,
/// `r = x - n ln 2` (ln 2 split in two so `r` is exact), `e^r` by its
/// degree-6 minimax polynomial. Inputs are clamped to where `2^n` is a
/// normal float (the result saturates there instead of overflowing).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn exp_avx2(x: std::arch::x86_64::__m256) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    let x = _mm256_min_ps(_mm256_max_ps(x, _mm256_set1_ps(-87.336_55)), _mm256_set1_ps(88.376_26));
    let n = _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(_mm256_mul_ps(x, _mm256_set1_ps(std::f32::consts::LOG2_E)));
    let r = _mm256_fnmadd_ps(n, _mm256_set1_ps(0.693_359_4), x);
    let r = _mm256_fnmadd_ps(n, _mm256_set1_ps(-2.121_944_4e-4), r);
    let mut p = _mm256_set1_ps(1.987_569_1e-4);
    for c in [1.398_199_9e-3, 8.333_452e-3, 4.166_579_6e-2, 0.166_666_65, 0.5] {
        p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(c));
    }
    let r2 = _mm256_mul_ps(r, r);
    let y = _mm256_add_ps(_mm256_fmadd_ps(p, r2, r), _mm256_set1_ps(1.0));
    // 2^n from the exponent bits.
    let bits = _mm256_slli_epi32::<23>(_mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127)));
    _mm256_mul_ps(y, _mm256_castsi256_ps(bits))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the float64 definitions over [-100, 100] (every lane and the
    /// scalar tail): relative error within 4 float32 ulps where the result is
    /// not tiny, absolute within 1e-30 where it is.
    #[test]
    fn silu_and_sigmoid_match_float64() {
        let xs: Vec<f32> = (0..200_003).map(|i| -100.0 + i as f32 * 0.001).collect();
        for act in [Activation::Silu, Activation::Sigmoid] {
            let mut v = xs.clone();
            activate(&mut v, act);
            for (&x, &y) in xs.iter().zip(&v) {
                let x64 = x as f64;
                let s = 1.0 / (1.0 + (-x64).exp());
                let want = if act == Activation::Silu { x64 * s } else { s };
                let err = (y as f64 - want).abs();
                assert!(err <= 4.0 * f32::EPSILON as f64 * want.abs() || err <= 1e-30, "{act:?}({x}) = {y}, want {want}");
            }
        }
    }

    #[test]
    fn other_activations_are_the_scalar_definitions() {
        let xs: Vec<f32> = (0..1001).map(|i| -5.0 + i as f32 * 0.01).collect();
        for act in [Activation::None, Activation::Relu, Activation::LeakyRelu(0.1), Activation::Tanh] {
            let mut v = xs.clone();
            activate(&mut v, act);
            for (&x, &y) in xs.iter().zip(&v) {
                assert_eq!(y, act.apply(x));
            }
        }
    }
}
