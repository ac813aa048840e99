//! Unpacking an FMU (a zip archive) into a temporary directory removed on drop.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// A directory under the system temp dir, deleted (recursively) on drop.
#[derive(Debug)]
pub struct TempDir {
    path: PathBuf,
}

impl TempDir {
    /// Creates a fresh, uniquely named directory `PREFIX-PID-N-NANOS`. First removes the
    /// directories of this prefix that a process left behind when it was killed before its
    /// drop ran ([`remove_stale`]).
    pub fn new(prefix: &str) -> Result<TempDir> {
        remove_stale(&std::env::temp_dir(), prefix);
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        let path = std::env::temp_dir().join(format!(
            "{prefix}-{}-{}-{nanos}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir(&path)
            .with_context(|| format!("creating temporary directory {}", path.display()))?;
        Ok(TempDir { path })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

/// Removes the directories `PREFIX-PID-N-NANOS` under `dir` whose process PID is gone (a
/// master killed by a signal never runs its drop, and an unpacked FMU is a few MB): on Linux
/// a process is alive while /proc/PID exists. Only directories named exactly so (three
/// numeric fields), owned by this user, are touched; errors are ignored (another master may
/// be removing the same directory). Elsewhere nothing is removed.
pub fn remove_stale(dir: &Path, prefix: &str) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::fs::MetadataExt;
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        let me = std::fs::metadata("/proc/self").map(|m| m.uid()).ok();
        for e in entries.flatten() {
            let name = e.file_name();
            let Some(rest) = name
                .to_str()
                .and_then(|n| n.strip_prefix(prefix))
                .and_then(|n| n.strip_prefix('-'))
            else {
                continue;
            };
            let fields: Vec<&str> = rest.split('-').collect();
            if fields.len() != 3
                || fields
                    .iter()
                    .any(|f| f.is_empty() || !f.bytes().all(|b| b.is_ascii_digit()))
            {
                continue;
            }
            if Path::new("/proc").join(fields[0]).exists() {
                continue;
            }
            let Ok(meta) = std::fs::symlink_metadata(e.path()) else {
                continue;
            };
            if meta.is_dir() && Some(meta.uid()) == me {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (dir, prefix);
}

/// Extracts the FMU archive `fmu` into a new temporary directory.
/// Entry names that would escape the directory are refused by the zip crate.
pub fn unpack(fmu: &Path) -> Result<TempDir> {
    let file =
        std::fs::File::open(fmu).with_context(|| format!("opening FMU {}", fmu.display()))?;
    let mut archive = zip::ZipArchive::new(file)
        .with_context(|| format!("{} is not a zip archive", fmu.display()))?;
    let dir = TempDir::new("coldspray-fmu")?;
    archive
        .extract(dir.path())
        .with_context(|| format!("extracting {}", fmu.display()))?;
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A directory a killed master left (its PID gone) is removed by the next one; a live
    /// process's directory, other names and files stay.
    #[cfg(target_os = "linux")]
    #[test]
    fn directories_of_killed_masters_are_removed() {
        let base =
            std::env::temp_dir().join(format!("coldspray-stale-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        std::fs::create_dir_all(&base).unwrap();
        // a PID that is not running: pid_max is at most 2^22
        let dead = (1..4_194_304u32)
            .rev()
            .find(|p| !Path::new("/proc").join(p.to_string()).exists())
            .unwrap();
        let stale = base.join(format!("coldspray-fmu-{dead}-0-123"));
        std::fs::create_dir_all(stale.join("binaries")).unwrap();
        std::fs::write(stale.join("binaries/x.so"), b"x").unwrap();
        let live = base.join(format!("coldspray-fmu-{}-7-1", std::process::id()));
        std::fs::create_dir(&live).unwrap();
        let other = base.join(format!("coldspray-fmu-{dead}-x-1"));
        std::fs::create_dir(&other).unwrap();
        let file = base.join(format!("coldspray-fmu-{dead}-1-1"));
        std::fs::write(&file, b"mine").unwrap();
        remove_stale(&base, "coldspray-fmu");
        assert!(!stale.exists(), "the dead master's directory stayed");
        assert!(live.exists() && other.exists() && file.exists());
        std::fs::remove_dir_all(&base).unwrap();
    }
}
