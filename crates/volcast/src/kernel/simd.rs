//! Run-time choice of the SIMD code path.

use crate::options::SimdChoice;
use crate::VolcastError;

/// A kernel code path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum SimdLevel {
    /// Portable single-precision loop, one sample at a time.
    Scalar,
    /// x86-64 AVX2 + FMA: 8 samples at once.
    Avx2,
    /// x86-64 AVX-512F: 16 samples at once.
    Avx512,
}

impl SimdLevel {
    pub fn name(self) -> &'static str {
        match self {
            SimdLevel::Scalar => "scalar",
            SimdLevel::Avx2 => "avx2",
            SimdLevel::Avx512 => "avx512",
        }
    }

    /// Samples evaluated at once.
    pub fn width(self) -> usize {
        match self {
            SimdLevel::Scalar => 1,
            SimdLevel::Avx2 => 8,
            SimdLevel::Avx512 => 16,
        }
    }

    /// Whether this CPU can run the path.
    pub fn is_available(self) -> bool {
        match self {
            SimdLevel::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            SimdLevel::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                    && std::arch::is_x86_feature_detected!("popcnt")
                    && std::arch::is_x86_feature_detected!("bmi1")
            }
            #[cfg(target_arch = "x86_64")]
            SimdLevel::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                    && std::arch::is_x86_feature_detected!("popcnt")
                    && std::arch::is_x86_feature_detected!("bmi1")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
}

/// Every level this CPU runs, slowest first.
pub fn available_levels() -> Vec<SimdLevel> {
    [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512]
        .into_iter()
        .filter(|l| l.is_available())
        .collect()
}

/// The widest level this CPU runs.
pub fn detect_best() -> SimdLevel {
    *available_levels().last().unwrap_or(&SimdLevel::Scalar)
}

/// The level `choice` asks for; an error naming the option when this CPU lacks it.
pub fn resolve(choice: SimdChoice) -> Result<SimdLevel, VolcastError> {
    let want = match choice {
        SimdChoice::Auto => return Ok(detect_best()),
        SimdChoice::Scalar => SimdLevel::Scalar,
        SimdChoice::Avx2 => SimdLevel::Avx2,
        SimdChoice::Avx512 => SimdLevel::Avx512,
    };
    if want.is_available() {
        Ok(want)
    } else {
        Err(VolcastError::InvalidOption(format!(
            "--simd {} is not supported by this CPU (available: {})",
            want.name(),
            available_levels()
                .iter()
                .map(|l| l.name())
                .collect::<Vec<_>>()
                .join(", ")
        )))
    }
}

/// The level to run for `choice` and its name for the stats: an unavailable request
/// falls back to the widest available level below it, and the name says so.
pub(crate) fn choose(choice: SimdChoice) -> (SimdLevel, &'static str) {
    match resolve(choice) {
        Ok(l) => (l, l.name()),
        Err(_) => {
            let got = if choice == SimdChoice::Avx512 && SimdLevel::Avx2.is_available() {
                SimdLevel::Avx2
            } else {
                SimdLevel::Scalar
            };
            let name = match (choice, got) {
                (SimdChoice::Avx512, SimdLevel::Avx2) => "avx2 (avx512 unavailable on this CPU)",
                (SimdChoice::Avx512, _) => "scalar (avx512 unavailable on this CPU)",
                _ => "scalar (avx2 unavailable on this CPU)",
            };
            (got, name)
        }
    }
}
