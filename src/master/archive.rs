//! Unpacking an FMU (a zip archive) into a temporary directory removed on drop.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// A directory under the system temp dir, deleted (recursively) on drop. While it exists
/// its owner holds an exclusive lock on the file [`LOCK_NAME`] in it, which tells
/// [`remove_stale`] in another process (another PID namespace included) that it is in use.
#[derive(Debug)]
pub struct TempDir {
    path: PathBuf,
    /// The open, locked [`LOCK_NAME`] (the lock is released when the file is closed).
    _lock: std::fs::File,
}

/// The lock file an owned [`TempDir`] holds (a name no FMU archive's root uses).
pub const LOCK_NAME: &str = ".coldspray-master.lock";

impl TempDir {
    /// Creates a fresh, uniquely named directory `PREFIX-PID-N-NANOS`, locked (it is made
    /// under a name with a `.new` suffix, locked, then renamed, so no other process sees it
    /// unlocked). First removes the directories of this prefix that a process left behind
    /// when it was killed before its drop ran ([`remove_stale`]).
    pub fn new(prefix: &str) -> Result<TempDir> {
        Self::new_in(&std::env::temp_dir(), prefix)
    }

    /// As [`TempDir::new`], under `base`.
    pub fn new_in(base: &Path, prefix: &str) -> Result<TempDir> {
        remove_stale(base, prefix);
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        let path = base.join(format!(
            "{prefix}-{}-{}-{nanos}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        let making = path.with_extension("new");
        std::fs::create_dir(&making)
            .with_context(|| format!("creating temporary directory {}", making.display()))?;
        let locked = std::fs::File::create(making.join(LOCK_NAME))
            .and_then(|f| f.lock().map(|()| f))
            .and_then(|f| std::fs::rename(&making, &path).map(|()| f));
        match locked {
            Ok(lock) => Ok(TempDir { path, _lock: lock }),
            Err(e) => {
                let _ = std::fs::remove_dir_all(&making);
                Err(e).with_context(|| format!("creating temporary directory {}", path.display()))
            }
        }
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

/// Removes the directories `PREFIX-PID-N-NANOS` under `dir` that no live master owns (a
/// master killed by a signal never runs its drop, and an unpacked FMU is a few MB): those
/// whose [`LOCK_NAME`] nobody holds (the lock is tried without waiting and held while the
/// directory is removed). A directory without the lock file (made by a build before the
/// lock) is removed only when its PID is not running here (/proc/PID) and it is older than an
/// hour. Only directories named exactly so (three numeric fields), owned by this user, are
/// touched; errors are ignored (another master may be removing the same directory). Outside
/// Linux nothing is removed.
pub fn remove_stale(dir: &Path, prefix: &str) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::fs::MetadataExt;
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        let Ok(me) = std::fs::metadata("/proc/self").map(|m| m.uid()) else {
            return;
        };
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
            let Ok(meta) = std::fs::symlink_metadata(e.path()) else {
                continue;
            };
            if !meta.is_dir() || meta.uid() != me {
                continue;
            }
            match std::fs::File::open(e.path().join(LOCK_NAME)) {
                Ok(lock) => {
                    if lock.try_lock().is_ok() {
                        let _ = std::fs::remove_dir_all(e.path());
                    }
                }
                Err(_) => {
                    let old = meta
                        .modified()
                        .ok()
                        .and_then(|m| m.elapsed().ok())
                        .is_some_and(|age| age.as_secs() > 3600);
                    if old && !Path::new("/proc").join(fields[0]).exists() {
                        let _ = std::fs::remove_dir_all(e.path());
                    }
                }
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (dir, prefix);
}

/// Extracts the FMU archive `fmu` into a new temporary directory.
/// Entry names that would escape the directory are refused by the zip crate.
/// A file that is missing or not a zip archive is the caller's argument
/// ([`crate::Error::InvalidArgument`] named `FMU`: the CLI's exit code 2).
pub fn unpack(fmu: &Path) -> Result<TempDir> {
    let not_fmu = |reason: String| crate::Error::InvalidArgument {
        name: "FMU".into(),
        reason: format!("{}: {reason}", fmu.display()),
    };
    if !fmu.is_file() {
        let why = if fmu.exists() {
            "not a file"
        } else {
            "no such file (build the impact FMU with `bash fmu/build.sh`)"
        };
        return Err(not_fmu(why.into()).into());
    }
    let file =
        std::fs::File::open(fmu).with_context(|| format!("opening FMU {}", fmu.display()))?;
    let mut archive = zip::ZipArchive::new(file)
        .map_err(|e| not_fmu(format!("not an FMU: not a zip archive ({e})")))?;
    let dir = TempDir::new("coldspray-fmu")?;
    archive
        .extract(dir.path())
        .with_context(|| format!("extracting {}", fmu.display()))?;
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A directory a killed master left (nobody holds its lock) is removed by the next one;
    /// a live master's (its lock held, whatever its PID says), other names and files stay; a
    /// lockless directory of an earlier build is removed only when its PID is gone and it is
    /// old.
    #[cfg(target_os = "linux")]
    #[test]
    fn directories_of_killed_masters_are_removed() {
        let base =
            std::env::temp_dir().join(format!("coldspray-stale-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        std::fs::create_dir_all(&base).unwrap();
        // a PID that is not running here: pid_max is at most 2^22
        let dead = (1..4_194_304u32)
            .rev()
            .find(|p| !Path::new("/proc").join(p.to_string()).exists())
            .unwrap();
        // killed: the lock file is there, its holder gone
        let stale = base.join(format!("coldspray-fmu-{dead}-0-123"));
        std::fs::create_dir_all(stale.join("binaries")).unwrap();
        std::fs::write(stale.join("binaries/x.so"), b"x").unwrap();
        std::fs::write(stale.join(LOCK_NAME), b"").unwrap();
        // live, as if in another PID namespace: a "dead" PID, but the lock is held
        let live = TempDir::new_in(&base, "coldspray-fmu").unwrap();
        let alias = base.join(format!("coldspray-fmu-{dead}-9-9"));
        std::fs::rename(live.path(), &alias).unwrap();
        // lockless (an earlier build's), dead PID but new: kept
        let fresh = base.join(format!("coldspray-fmu-{dead}-1-5"));
        std::fs::create_dir(&fresh).unwrap();
        let other = base.join(format!("coldspray-fmu-{dead}-x-1"));
        std::fs::create_dir(&other).unwrap();
        let file = base.join(format!("coldspray-fmu-{dead}-1-1"));
        std::fs::write(&file, b"mine").unwrap();
        remove_stale(&base, "coldspray-fmu");
        assert!(!stale.exists(), "the killed master's directory stayed");
        assert!(alias.exists(), "a locked directory was removed");
        assert!(fresh.exists() && other.exists() && file.exists());
        // the lock goes with its owner: then the directory is stale
        drop(live);
        remove_stale(&base, "coldspray-fmu");
        assert!(!alias.exists(), "an unlocked directory stayed");
        // a new TempDir is made locked under its final name
        let made = TempDir::new_in(&base, "coldspray-fmu").unwrap();
        assert!(made.path().join(LOCK_NAME).exists());
        remove_stale(&base, "coldspray-fmu");
        assert!(made.path().exists());
        drop(made);
        std::fs::remove_dir_all(&base).unwrap();
    }
}
