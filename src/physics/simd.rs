//! Run-time choice of the vector instructions the CPU kernels are compiled for.

/// `$vis fn $name` calling `$generic` (an `#[inline(always)]` function with the same
/// signature) compiled for AVX-512F, or else AVX2, where the CPU has them (checked at run
/// time), else for the build's baseline target. The kernels' loops over lanes or columns are
/// written so that LLVM vectorizes them for whichever of these it is compiling.
///
/// `=> $generic + $wide / $narrow` passes one more const argument after the function's own:
/// `$wide` to the AVX-512 build (32 vector registers of 8 f64), `$narrow` to the others (AVX2
/// has 16 of 4), for a kernel whose best shape differs between them.
macro_rules! by_cpu_features {
    (
        $(#[$meta:meta])*
        $vis:vis fn $name:ident $(<$(const $c:ident: $ct:ty),+>)?
            ($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty => $generic:ident
            $(+ $wide:tt / $narrow:tt)?
    ) => {
        $(#[$meta])*
        $vis fn $name $(<$(const $c: $ct),+>)? ($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                unsafe fn avx512 $(<$(const $c: $ct),+>)? ($($arg: $ty),*) -> $ret {
                    $generic::<$($($c,)+)? $($wide)?>($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                unsafe fn avx2 $(<$(const $c: $ct),+>)? ($($arg: $ty),*) -> $ret {
                    $generic::<$($($c,)+)? $($narrow)?>($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU supports AVX-512F (checked just above).
                    return unsafe { avx512 $(::<$($c),+>)? ($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU supports AVX2 (checked just above).
                    return unsafe { avx2 $(::<$($c),+>)? ($($arg),*) };
                }
            }
            $generic::<$($($c,)+)? $($narrow)?>($($arg),*)
        }
    };
}

pub(crate) use by_cpu_features;
