//! Small helpers shared across the crate.

pub mod cancel;
pub mod fields;
pub mod plot;
pub mod rng;
pub mod tensorfile;

use std::path::{Path, PathBuf};

/// Writes a file atomically: `write` fills a temporary file next to `path`,
/// which is then renamed over `path`. On error (or Ctrl-C before the
/// rename) `path` keeps whatever it held before.
pub fn atomic_write(
    path: &Path,
    write: impl FnOnce(&Path) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let tmp = temp_path_for(path);
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        if !dir.is_dir() {
            anyhow::bail!(
                "{}: the output folder {} does not exist",
                path.display(),
                dir.display()
            );
        }
    }
    let result = write(&tmp);
    match result {
        Ok(()) => std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            anyhow::anyhow!(
                "{}: cannot rename the finished file into place: {e}",
                path.display()
            )
        }),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// `dir/.name.tmp-PID.ext`: same folder (so the rename is atomic), same
/// extension (encoders that look at it still work).
pub fn temp_path_for(path: &Path) -> PathBuf {
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let ext = path
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}{ext}", std::process::id()))
}

/// Rec. 709 luminance of linear RGB: the one scalar every light level,
/// light scale and median cut in the crate is measured in.
pub fn luminance(v: glam::Vec3) -> f32 {
    0.2126 * v.x + 0.7152 * v.y + 0.0722 * v.z
}

/// Parses `WIDTHxHEIGHT`, e.g. `256x256`.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("'{s}' is not a size: use WIDTHxHEIGHT, e.g. 256x256"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| format!("'{s}': width '{w}' is not a whole number"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| format!("'{s}': height '{h}' is not a whole number"))?;
    if w == 0 || h == 0 {
        return Err(format!("'{s}': width and height must be at least 1"));
    }
    if w > 8192 || h > 8192 {
        return Err(format!("'{s}': at most 8192x8192"));
    }
    Ok((w, h))
}

/// IEEE half -> single (exact).
pub fn f16_to_f32(h: u16) -> f32 {
    let sign = ((h >> 15) as u32) << 31;
    let exp = ((h >> 10) & 0x1f) as u32;
    let man = (h & 0x3ff) as u32;
    let bits = match (exp, man) {
        (0, 0) => sign,
        (0, m) => {
            // Subnormal: m * 2^-24.
            let v = m as f32 * (1.0 / 16_777_216.0);
            return if sign != 0 { -v } else { v };
        }
        (0x1f, m) => sign | 0x7f80_0000 | (m << 13),
        (e, m) => sign | ((e + 112) << 23) | (m << 13),
    };
    f32::from_bits(bits)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_reject() {
        assert_eq!(parse_size("256x128"), Ok((256, 128)));
        assert!(parse_size("0x0").is_err());
        assert!(parse_size("256").is_err());
        assert!(parse_size("axb").is_err());
        assert!(parse_size("100000x10").is_err());
    }

    #[test]
    fn atomic_write_keeps_old_file_on_error() {
        let dir = std::env::temp_dir().join(format!("deeplight-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.txt");
        std::fs::write(&path, "old").unwrap();
        let r = atomic_write(&path, |tmp| {
            std::fs::write(tmp, "half")?;
            anyhow::bail!("failed midway")
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
        assert!(!temp_path_for(&path).exists());
        atomic_write(&path, |tmp| Ok(std::fs::write(tmp, "new")?)).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
