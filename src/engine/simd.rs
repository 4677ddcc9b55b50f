//! The run-time SIMD dispatch: a loop compiled a second time for a CPU feature (AVX2), that copy
//! run when the CPU has the feature, the baseline (x86-64, SSE2) copy otherwise. Only the vector
//! width differs between the copies (Rust contracts no multiply-add into an FMA), so both give
//! the same bits.

/// A kernel compiled for a CPU feature, in one of two forms.
///
/// - `compiled_for! { "avx2": fn copy(args) -> ret = kernel }`: `unsafe fn copy(args) -> ret`,
///   `kernel(args)` compiled with the feature enabled (the caller checks that the CPU has it;
///   `kernel` may carry generic arguments, `copy` takes const generic parameters).
/// - `compiled_for! { fn name(args) -> ret = kernel; unsafe fn copy for "avx2" }`: `fn name`,
///   which calls `copy` when the CPU has the feature and `kernel` otherwise, and `copy`, `kernel`
///   compiled for the feature (`name`'s const generic parameters, if any, are passed on to both).
///
/// Attributes (doc comments) go to the function they precede. The kernel should be
/// `#[inline(always)]`, so that each copy compiles it whole.
macro_rules! compiled_for {
    (
        $(#[$attr:meta])*
        $feature:literal: fn $name:ident $(<$(const $g:ident: $gt:ty),+>)?
            ($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? = $kernel:expr
    ) => {
        $(#[$attr])*
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $feature)]
        unsafe fn $name $(<$(const $g: $gt),+>)? ($($arg: $ty),*) $(-> $ret)? {
            $kernel($($arg),*)
        }
    };
    (
        $(#[$attr:meta])*
        $vis:vis fn $name:ident $(<$(const $g:ident: $gt:ty),+>)?
            ($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? = $kernel:ident;
        $(#[$copy_attr:meta])*
        unsafe fn $copy:ident for $feature:tt
    ) => {
        $(#[$attr])*
        $vis fn $name $(<$(const $g: $gt),+>)? ($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!($feature) {
                // SAFETY: the CPU supports the feature (checked just above).
                return unsafe { $copy $(::<$($g),+>)? ($($arg),*) };
            }
            $kernel $(::<$($g),+>)? ($($arg),*)
        }

        $(#[$copy_attr])*
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $feature)]
        unsafe fn $copy $(<$(const $g: $gt),+>)? ($($arg: $ty),*) $(-> $ret)? {
            $kernel $(::<$($g),+>)? ($($arg),*)
        }
    };
}

pub(super) use compiled_for;
