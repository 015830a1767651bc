//! Run-time selection of the widest vector instructions for the
//! element-wise loops of the learner.
//!
//! The crate is compiled for the baseline x86-64 (SSE2). [`simd_kernel!`]
//! compiles a loop a second and third time with AVX2 and AVX-512 enabled
//! and picks the best version the processor supports, once. The loops are
//! written so that each output element is computed the same way in every
//! version (vertical operations only, no re-associated sums, no fused
//! multiply-add), so all three give bit-identical results.

use std::sync::OnceLock;

/// 4: AVX-512F, 3: AVX2, 0: baseline.
pub fn level() -> u8 {
    static LEVEL: OnceLock<u8> = OnceLock::new();
    *LEVEL.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512vl")
            {
                return 4;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return 3;
            }
        }
        0
    })
}

/// Defines a function whose body is compiled for AVX-512, AVX2 and the
/// baseline, dispatched at run time (see the module docs).
macro_rules! simd_kernel {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $body:block) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn imp($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512vl,avx2")]
                unsafe fn v4($($arg: $ty),*) {
                    imp($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                unsafe fn v3($($arg: $ty),*) {
                    imp($($arg),*)
                }
                match $crate::nn::simd::level() {
                    // SAFETY: level() checked that the processor has these features.
                    4 => return unsafe { v4($($arg),*) },
                    // SAFETY: as above.
                    3 => return unsafe { v3($($arg),*) },
                    _ => {}
                }
            }
            imp($($arg),*)
        }
    };
}

pub(crate) use simd_kernel;
