//! Which instruction set this build of the kernel uses. `wide` and the
//! compiler pick SIMD at compile time, so this is a compile-time fact.

/// Name of the instruction set the kernel was compiled for, reported by
/// `ivr --version` and in every stats JSON.
pub fn name() -> &'static str {
    if cfg!(all(target_arch = "x86_64", target_feature = "avx512f")) {
        "x86-64-avx512"
    } else if cfg!(all(
        target_arch = "x86_64",
        target_feature = "avx2",
        target_feature = "fma"
    )) {
        "x86-64-v3 (avx2+fma)"
    } else if cfg!(target_arch = "x86_64") {
        "x86-64 (sse2)"
    } else {
        std::env::consts::ARCH
    }
}
