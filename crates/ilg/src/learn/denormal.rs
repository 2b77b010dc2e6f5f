//! Flush-to-zero / denormals-are-zero for the duration of a learner update. Tiny Adam moments
//! and gradients otherwise become subnormal floats, which x86 handles in microcode at ~100×
//! the cost (measured: Adam took a third of SAC's time on Pendulum). XLA, the reference
//! implementation's backend, runs with the same flags on CPU.

/// Sets FTZ and DAZ in MXCSR while alive; restores the previous MXCSR when dropped.
pub struct FlushDenormals {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

#[cfg(target_arch = "x86_64")]
const FTZ_DAZ: u32 = (1 << 15) | (1 << 6);

impl FlushDenormals {
    /// Turns on flush-to-zero for this thread.
    #[allow(clippy::new_without_default)]
    pub fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            let mut saved: u32 = 0;
            // SAFETY: stmxcsr/ldmxcsr only read and write the SSE control register of this
            // thread; the value written differs from the saved one in the FTZ and DAZ bits only.
            unsafe {
                std::arch::asm!("stmxcsr [{}]", in(reg) &mut saved, options(nostack));
                let new = saved | FTZ_DAZ;
                std::arch::asm!("ldmxcsr [{}]", in(reg) &new, options(nostack));
            }
            FlushDenormals { saved }
        }
        #[cfg(not(target_arch = "x86_64"))]
        FlushDenormals {}
    }
}

impl Drop for FlushDenormals {
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: restores the value read in `new`.
        unsafe {
            std::arch::asm!("ldmxcsr [{}]", in(reg) &self.saved, options(nostack));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flushes_only_while_alive() {
        let tiny = std::hint::black_box(1e-39f32);
        assert!(tiny * 0.5 > 0.0, "subnormals exist by default");
        {
            let _g = FlushDenormals::new();
            assert_eq!(std::hint::black_box(tiny) * 0.5, 0.0);
        }
        assert!(std::hint::black_box(tiny) * 0.5 > 0.0, "restored");
    }
}
