//! Hot loops compiled for AVX2 where the CPU has it: [`wide`] runs a
//! [`Kernel`] inside a function built with AVX2 enabled, so that its loops
//! vectorise four `f64` lanes wide instead of SSE2's two.
//!
//! The bits are the same either way: AVX2 brings no fused multiply-add
//! (a separate feature, never enabled here), Rust never contracts a
//! multiply and an add, and every operation is IEEE's, so a point's value
//! does not depend on how many lanes it was computed among
//! (`formula::trig`'s and the aggregative block's tests check it). This
//! is the core's one `unsafe`: the call of the AVX2 copy, after the CPU is
//! checked for AVX2.

/// A hot loop. Its `run` must be `#[inline(always)]`, so that it is built
/// inside [`wide`]'s AVX2 copy (a closure would not be inlined there).
pub trait Kernel {
    /// What the loop returns.
    type Out;
    /// The loop.
    fn run(self) -> Self::Out;
}

/// `k.run()`, compiled for AVX2 when the CPU has it.
#[inline(always)]
#[allow(unsafe_code)]
pub fn wide<K: Kernel>(k: K) -> K::Out {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: `avx2` needs AVX2, which the CPU has (just checked).
        return unsafe { avx2(k) };
    }
    k.run()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn avx2<K: Kernel>(k: K) -> K::Out {
    k.run()
}
