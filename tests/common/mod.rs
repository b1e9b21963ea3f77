//! What the GPU test files share: the device (or a loud skip) and seeded random numbers.
#![allow(dead_code)] // each test file uses its own part

use std::io::Write as _;
use std::sync::OnceLock;
use std::time::{SystemTime, UNIX_EPOCH};

use cand_gpu::gpu::{Engine, EngineOptions, GpuError};

/// An engine on the adapter `options` pick. Without one the tests are skipped, loudly, unless
/// `CAND_REQUIRE_GPU=1` (CI), which makes it a failure.
pub fn open_engine(options: &EngineOptions) -> Option<Engine> {
    let required = std::env::var("CAND_REQUIRE_GPU").is_ok_and(|v| v == "1");
    match Engine::new(options) {
        Ok(e) => Some(e),
        Err(e @ (GpuError::NoAdapter | GpuError::AdapterNotFound { .. })) if !required => {
            // Straight to stderr: the test harness captures eprintln!, and this must be seen.
            let _ = writeln!(
                std::io::stderr(),
                "\n!!!!!!!! SKIPPING GPU TESTS: {e}\n!!!!!!!! set CAND_REQUIRE_GPU=1 to make this a failure\n"
            );
            None
        }
        Err(e) => panic!("CAND_REQUIRE_GPU=1 (or a device error) and no usable GPU: {e}"),
    }
}

/// The engine of this test binary, opened once.
pub fn engine() -> Option<&'static Engine> {
    static ENGINE: OnceLock<Option<Engine>> = OnceLock::new();
    ENGINE
        .get_or_init(|| {
            // Keeps the Vulkan loader's XDG_RUNTIME_DIR lines out of the output. Every test
            // that opens a device comes here first, so no other thread is in the loader yet.
            cand_gpu::gpu::quiet_loader();
            open_engine(&EngineOptions::from_env())
        })
        .as_ref()
}

/// SplitMix64.
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    pub fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    /// A whole number in `lo ..= hi`.
    pub fn int(&mut self, lo: i64, hi: i64) -> i64 {
        lo + (self.next() % (hi - lo + 1) as u64) as i64
    }
    /// A whole number below `n`.
    pub fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// A fresh seed each run (printed by the tests on failure), or `CAND_TEST_SEED`.
pub fn seed() -> u64 {
    std::env::var("CAND_TEST_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(1, |d| d.as_nanos() as u64)
        })
}
