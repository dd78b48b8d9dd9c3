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

/// The CPU vendor string ("GenuineIntel", "AuthenticAMD", ...), or
/// "unknown": the built-in heuristic of the SIMD path's gathers uses it.
pub fn vendor() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        // cpuid leaf 0 exists on every x86-64 CPU.
        let r = core::arch::x86_64::__cpuid(0);
        let mut b = [0u8; 12];
        b[..4].copy_from_slice(&r.ebx.to_le_bytes());
        b[4..8].copy_from_slice(&r.edx.to_le_bytes());
        b[8..].copy_from_slice(&r.ecx.to_le_bytes());
        match &b {
            b"GenuineIntel" => "GenuineIntel",
            b"AuthenticAMD" => "AuthenticAMD",
            b"HygonGenuine" => "HygonGenuine",
            _ => "unknown",
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    "unknown"
}
