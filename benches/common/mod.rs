//! Shared by the kernel benches: inputs built in code, and the GPU (or `None`, with a
//! message, when no adapter exists).
#![allow(dead_code)]

use glam::DVec3;
use shrinkwrap::gpu::{AdapterPolicy, GpuKernels};
use shrinkwrap::kernels::Vec4;

/// Element counts of every kernel bench.
pub const SIZES: [usize; 3] = [10_000, 100_000, 1_000_000];

pub fn gpu() -> Option<GpuKernels> {
    match GpuKernels::request(AdapterPolicy::AllowSoftware) {
        Ok(g) => {
            eprintln!("GPU adapter: {} ({:?})", g.info.name, g.info.device_type);
            Some(g)
        }
        Err(e) => {
            eprintln!("no GPU figures: {e}");
            None
        }
    }
}

pub fn to4(p: DVec3) -> Vec4 {
    [p.x as f32, p.y as f32, p.z as f32, 0.0]
}

/// A small deterministic generator (xorshift64*).
pub struct Rng(pub u64);
impl Rng {
    pub fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545F4914F6CDD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn unit(&mut self) -> DVec3 {
        loop {
            let p = DVec3::new(self.next(), self.next(), self.next()) * 2.0 - 1.0;
            if p.length_squared() > 1e-4 && p.length_squared() <= 1.0 {
                return p.normalize();
            }
        }
    }
}
