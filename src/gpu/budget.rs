//! How much GPU memory this program may allocate. Every allocation is
//! checked against it before the driver is asked, so that an image size or
//! point count the device cannot hold fails with a message naming the
//! allocation — not with a device loss, and on a CPU device (lavapipe, whose
//! "device memory" is host memory) not with the kernel's OOM killer.

use ash::vk;

/// `DEEPLIGHT_GPU_MEMORY_LIMIT=512MiB` (or `2GiB`, `1.5G`, plain bytes)
/// lowers the budget: to share the GPU, and in tests.
pub const LIMIT_VAR: &str = "DEEPLIGHT_GPU_MEMORY_LIMIT";

/// A CPU device may use this fraction of the host's available memory; the
/// rest is for the program's own host data and the driver (shader JIT).
const CPU_DEVICE_SHARE: f64 = 0.75;

#[derive(Debug, Clone)]
pub struct MemoryBudget {
    pub bytes: u64,
    /// Where the number comes from (shown in the out-of-memory message).
    pub source: String,
}

/// `1234`, `64KiB`, `512MiB`, `2GiB`, `1.5G`, `300M` (K/M/G are binary too:
/// this is memory).
pub fn parse_size(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let value: f64 = number
        .parse()
        .map_err(|_| format!("'{text}': expected a size such as 512MiB, 2GiB or 1000000"))?;
    let factor: f64 = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" | "kib" => 1024.0,
        "m" | "mb" | "mib" => 1024.0 * 1024.0,
        "g" | "gb" | "gib" => 1024.0 * 1024.0 * 1024.0,
        "t" | "tb" | "tib" => 1024.0f64.powi(4),
        other => {
            return Err(format!(
                "'{text}': unknown unit '{other}' (use B, KiB, MiB, GiB or TiB)"
            ))
        }
    };
    let bytes = value * factor;
    if !bytes.is_finite() || bytes < 1.0 {
        return Err(format!("'{text}': must be at least 1 byte"));
    }
    Ok(bytes.min(u64::MAX as f64) as u64)
}

/// `1.5 GiB`, `12.0 MiB`, `512 B`.
pub fn format_bytes(bytes: u64) -> String {
    const UNITS: [&str; 4] = ["KiB", "MiB", "GiB", "TiB"];
    if bytes < 1024 {
        return format!("{bytes} B");
    }
    let mut v = bytes as f64 / 1024.0;
    let mut unit = 0;
    while v >= 1024.0 && unit + 1 < UNITS.len() {
        v /= 1024.0;
        unit += 1;
    }
    format!("{v:.1} {}", UNITS[unit])
}

/// The host's available memory (Linux `MemAvailable`), if known.
fn host_available_bytes() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// [`LIMIT_VAR`], if set: `(bytes, its text)`.
pub(crate) fn limit_from_env() -> Result<Option<(u64, String)>, String> {
    match std::env::var(LIMIT_VAR) {
        Ok(text) => parse_size(&text)
            .map(|bytes| Some((bytes, text.trim().to_string())))
            .map_err(|e| format!("{LIMIT_VAR}={e}")),
        Err(_) => Ok(None),
    }
}

/// The budget of the largest device-local heap: what VK_EXT_memory_budget
/// says is left for this process where the device has it, else the heap's
/// size; for a CPU device at most [`CPU_DEVICE_SHARE`] of the host's
/// available memory; and at most `limit` ([`limit_from_env`]).
pub(crate) fn query(
    instance: &ash::Instance,
    physical_device: vk::PhysicalDevice,
    has_budget_extension: bool,
    is_cpu: bool,
    limit: Option<(u64, String)>,
) -> MemoryBudget {
    let mut budget_props = vk::PhysicalDeviceMemoryBudgetPropertiesEXT::default();
    let mut props2 = vk::PhysicalDeviceMemoryProperties2::default();
    if has_budget_extension {
        props2 = props2.push_next(&mut budget_props);
    }
    unsafe { instance.get_physical_device_memory_properties2(physical_device, &mut props2) };
    let props = props2.memory_properties;
    let heaps = &props.memory_heaps[..props.memory_heap_count as usize];
    let heap = (0..heaps.len())
        .filter(|&i| heaps[i].flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL))
        .max_by_key(|&i| heaps[i].size)
        .or_else(|| (0..heaps.len()).max_by_key(|&i| heaps[i].size));
    let Some(heap) = heap else {
        // Vulkan requires a heap; without one the driver decides.
        return MemoryBudget {
            bytes: u64::MAX,
            source: "no heap reported".into(),
        };
    };
    let (mut bytes, mut source) = if has_budget_extension && budget_props.heap_budget[heap] > 0 {
        (
            budget_props.heap_budget[heap].saturating_sub(budget_props.heap_usage[heap]),
            format!("VK_EXT_memory_budget, heap {heap}"),
        )
    } else {
        (heaps[heap].size, format!("size of heap {heap}"))
    };
    if is_cpu {
        if let Some(host) = host_available_bytes() {
            let share = (host as f64 * CPU_DEVICE_SHARE) as u64;
            if share < bytes {
                bytes = share;
                source = format!(
                    "a CPU device: {:.0}% of the host's {} available",
                    CPU_DEVICE_SHARE * 100.0,
                    format_bytes(host)
                );
            }
        }
    }
    if let Some((limit, text)) = limit {
        if limit < bytes {
            bytes = limit;
            source = format!("{LIMIT_VAR}={text}");
        }
    }
    MemoryBudget { bytes, source }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_units() {
        assert_eq!(parse_size("1000000"), Ok(1_000_000));
        assert_eq!(parse_size("64KiB"), Ok(64 * 1024));
        assert_eq!(parse_size("512MiB"), Ok(512 << 20));
        assert_eq!(parse_size("2GiB"), Ok(2 << 30));
        assert_eq!(parse_size("1.5G"), Ok(3 << 29));
        assert_eq!(parse_size(" 300 mb "), Ok(300 << 20));
        assert!(parse_size("").is_err());
        assert!(parse_size("lots").is_err());
        assert!(parse_size("5 parsecs")
            .unwrap_err()
            .contains("unknown unit"));
        assert!(parse_size("0").is_err());
        assert!(parse_size("1e9").is_err());
    }

    #[test]
    fn bytes_format_readably() {
        assert_eq!(format_bytes(512), "512 B");
        assert_eq!(format_bytes(1536), "1.5 KiB");
        assert_eq!(format_bytes(3 << 30), "3.0 GiB");
    }
}
