//! How much memory a remesh run needs, and how much the machine has: a run that cannot fit is
//! refused with [`Error::TooLarge`] before its finest levels are built, instead of being
//! killed for memory after minutes of work.

use crate::{Error, Result};

/// Bytes in a GiB, the unit of `--memory-limit` and of the messages.
pub const GIB: f64 = (1u64 << 30) as f64;

/// Peak resident memory per face of S_m (all levels kept, the report's metrics and the output
/// included), and per face of M (its BVHs, the sphere map, the coverage bookkeeping). Both are
/// below what was measured, so that the estimate refuses only what cannot fit. Peak RSS on
/// the 2-core machine of BENCHMARKS.md (output faces, input faces: peak, estimate): spot.obj
/// at level 7 (1.18M, 5.9k: 712 MB and 743 MB in two sessions, 570 MB) and level 8 (4.72M,
/// 5.9k: 2.56 GB, 2.27 GB); armadillo.obj at level 6 (295k, 86k: 253 MB, 193 MB); horse.ply at level 7 (393k, 97k:
/// 302 MB, 247 MB); scorpion.obj (131k, 100k: 155 MB, 123 MB) and igea.ply (74k, 269k:
/// 226 MB, 197 MB) at level 5.
pub const BYTES_PER_OUTPUT_FACE: f64 = 480.0;

/// See [`BYTES_PER_OUTPUT_FACE`].
pub const BYTES_PER_INPUT_FACE: f64 = 600.0;

/// The estimated peak memory, in bytes, of remeshing an input of `input_faces` faces to
/// `levels` levels over a base of `base_faces` faces.
pub fn estimate(input_faces: usize, base_faces: usize, levels: u32) -> f64 {
    BYTES_PER_OUTPUT_FACE * base_faces as f64 * 4f64.powi(levels as i32)
        + BYTES_PER_INPUT_FACE * input_faces as f64
}

/// Memory this process may still take, in bytes: the kernel's `MemAvailable` plus free swap,
/// or less where a cgroup (a container, a batch scheduler) limits it. `None` where neither
/// can be read (not Linux).
pub fn available() -> Option<u64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok();
    let field = |name: &str| {
        meminfo.as_deref().and_then(|m| {
            m.lines()
                .find_map(|l| l.strip_prefix(name))
                .and_then(|rest| rest.trim().strip_suffix("kB"))
                .and_then(|kb| kb.trim().parse::<u64>().ok())
                .map(|kb| kb * 1024)
        })
    };
    let system = field("MemAvailable:").map(|a| a + field("SwapFree:").unwrap_or(0));
    let cgroup = cgroup_room();
    match (system, cgroup) {
        (Some(s), Some(c)) => Some(s.min(c)),
        (s, c) => s.or(c),
    }
}

/// Room left under this process's cgroup memory limit (v2 `memory.max`, else v1
/// `memory.limit_in_bytes`), if it has one.
fn cgroup_room() -> Option<u64> {
    let read = |p: &str| std::fs::read_to_string(p).ok()?.trim().parse::<u64>().ok();
    // v2: the process's own cgroup, from /proc/self/cgroup ("0::/path").
    let own = std::fs::read_to_string("/proc/self/cgroup").ok();
    let v2 = own
        .as_deref()
        .and_then(|c| c.lines().find_map(|l| l.strip_prefix("0::")))
        .map(|p| format!("/sys/fs/cgroup{}", p.trim_end_matches('/')));
    if let Some(dir) = v2
        && let Some(max) = read(&format!("{dir}/memory.max"))
    {
        let used = read(&format!("{dir}/memory.current")).unwrap_or(0);
        return Some(max.saturating_sub(used));
    }
    let max = read("/sys/fs/cgroup/memory/memory.limit_in_bytes")?;
    // v1 reports "no limit" as a huge number.
    if max >= 1 << 60 {
        return None;
    }
    let used = read("/sys/fs/cgroup/memory/memory.usage_in_bytes").unwrap_or(0);
    Some(max.saturating_sub(used))
}

/// Refuse a run whose estimate exceeds `limit` bytes (or, without one, what [`available`]
/// reports; no check where that is unknown), naming the levels that would fit.
pub fn check(input_faces: usize, base_faces: usize, levels: u32, limit: Option<u64>) -> Result<()> {
    let Some(room) = limit.or_else(available) else {
        return Ok(());
    };
    let needed = estimate(input_faces, base_faces, levels);
    if needed <= room as f64 {
        return Ok(());
    }
    let fits = (0..levels)
        .rev()
        .find(|&l| estimate(input_faces, base_faces, l) <= room as f64);
    Err(Error::TooLarge {
        levels,
        faces: base_faces as u64 * 4u64.pow(levels),
        base_faces,
        needed: needed as u64,
        limit: room,
        given: limit.is_some(),
        fits,
    })
}
