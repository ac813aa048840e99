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

/// Most bytes an FMU may unpack to (4 GiB, all entries together): an archive that claims
/// or turns out to hold more (a zip bomb) is refused instead of filling the disk.
pub const MAX_UNPACKED_BYTES: u64 = 4 << 30;

/// The path of an archive entry inside the directory: its name's components (`.` and empty
/// ones dropped), each a plain name (no `..`, no root, no backslash), or `None`.
fn entry_path(name: &str) -> Option<PathBuf> {
    if name.starts_with('/') {
        return None;
    }
    let mut p = PathBuf::new();
    for part in name.split('/').filter(|s| !s.is_empty() && *s != ".") {
        let mut comps = Path::new(part).components();
        match (comps.next(), comps.next()) {
            (Some(std::path::Component::Normal(c)), None) if !part.contains('\\') => p.push(c),
            _ => return None,
        }
    }
    (!p.as_os_str().is_empty()).then_some(p)
}

/// Extracts the FMU archive `fmu` into a new temporary directory, entry by entry: names that
/// would leave the directory (`..`, an absolute path), symbolic links, two entries of one
/// name and an entry named [`LOCK_NAME`] are refused, and so is an archive that unpacks to
/// more than [`MAX_UNPACKED_BYTES`] (counted as it is written, not as the archive claims).
/// Files are written 0644 (0755 when the archive marks them executable), directories 0755,
/// whatever modes the archive holds: a read-only directory of an archive would otherwise
/// keep the directory from being removed.
/// A file that is missing or not an FMU archive is the caller's argument
/// ([`crate::Error::InvalidArgument`] named `FMU`: the CLI's exit code 2).
pub fn unpack(fmu: &Path) -> Result<TempDir> {
    unpack_at_most(fmu, MAX_UNPACKED_BYTES)
}

/// [`unpack`] with a limit of `max_bytes` unpacked.
fn unpack_at_most(fmu: &Path, max_bytes: u64) -> Result<TempDir> {
    use std::io::Read;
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
    let mut seen = std::collections::HashSet::new();
    let mut written: u64 = 0;
    for i in 0..archive.len() {
        let mut entry = archive
            .by_index(i)
            .map_err(|e| not_fmu(format!("not an FMU: entry {i} unreadable ({e})")))?;
        let name = entry.name().map(|n| n.into_owned()).unwrap_or_default();
        let rel = entry_path(&name).ok_or_else(|| {
            not_fmu(format!(
                "entry `{name}` names a path outside the FMU's directory"
            ))
        })?;
        if entry.is_symlink() {
            return Err(not_fmu(format!("entry `{name}` is a symbolic link")).into());
        }
        if rel == Path::new(LOCK_NAME) {
            return Err(not_fmu(format!("entry `{name}` is a name the master uses")).into());
        }
        if !seen.insert(rel.clone()) {
            return Err(not_fmu(format!("entry `{name}` is in the archive twice")).into());
        }
        let out = dir.path().join(&rel);
        let io = |e: std::io::Error| {
            anyhow::Error::new(e).context(format!("extracting {} to {}", name, out.display()))
        };
        if entry.is_dir() {
            std::fs::create_dir_all(&out).map_err(io)?;
            continue;
        }
        if let Some(parent) = out.parent() {
            std::fs::create_dir_all(parent).map_err(io)?;
        }
        let room = max_bytes - written;
        if entry.size() > room {
            return Err(not_fmu(format!(
                "unpacks to more than {max_bytes} bytes (entry `{name}`: {} bytes)",
                entry.size()
            ))
            .into());
        }
        let executable = entry.unix_mode().is_some_and(|m| m & 0o111 != 0);
        let mut f = std::fs::File::create(&out).map_err(io)?;
        let n = std::io::copy(&mut (&mut entry).take(room + 1), &mut f)
            .map_err(|e| not_fmu(format!("entry `{name}` cannot be unpacked ({e})")))?;
        if n > room {
            return Err(not_fmu(format!(
                "unpacks to more than {max_bytes} bytes (entry `{name}` holds more than it \
                 declares)"
            ))
            .into());
        }
        written += n;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = if executable { 0o755 } else { 0o644 };
            std::fs::set_permissions(&out, std::fs::Permissions::from_mode(mode)).map_err(io)?;
        }
        #[cfg(not(unix))]
        let _ = executable;
    }
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An archive of `entries` (name, bytes, unix mode) at `path`.
    fn archive(path: &Path, entries: &[(&str, &[u8], u32)]) {
        use std::io::Write;
        let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
        for (name, bytes, mode) in entries {
            let opts = zip::write::SimpleFileOptions::default()
                .compression_method(zip::CompressionMethod::Deflated)
                .unix_permissions(*mode);
            if name.ends_with('/') {
                z.add_directory(*name, opts).unwrap();
            } else {
                z.start_file(*name, opts).unwrap();
                z.write_all(bytes).unwrap();
            }
        }
        z.finish().unwrap();
    }

    /// Unpacking refuses what an FMU never needs and a master must not do: a name outside
    /// the directory, two entries of one name, the master's lock name, more bytes than the
    /// limit (a zip bomb: 1 MB of zeros deflates to about 1 kB); the modes of the archive
    /// are not kept (a read-only directory would keep the directory from being removed).
    #[test]
    fn unpacking_refuses_bad_archives_and_keeps_the_directory_removable() {
        let base = std::env::temp_dir().join(format!("coldspray-unpack-{}", std::process::id()));
        std::fs::create_dir_all(&base).unwrap();
        let fmu = base.join("x.fmu");
        let zeros = vec![0u8; 1 << 20];
        for (entries, why) in [
            (vec![("../evil.txt", &b"x"[..], 0o644)], "outside"),
            (vec![("/abs.txt", &b"x"[..], 0o644)], "outside"),
            (
                vec![("a.txt", &b"x"[..], 0o644), ("./a.txt", &b"y"[..], 0o644)],
                "twice",
            ),
            (vec![(LOCK_NAME, &b""[..], 0o644)], "the master uses"),
            (
                vec![("big.bin", &zeros[..], 0o644)],
                "more than 65536 bytes",
            ),
        ] {
            archive(&fmu, &entries);
            let e = match unpack_at_most(&fmu, 1 << 16) {
                Ok(_) => panic!("{entries:?} unpacked"),
                Err(e) => format!("{e:#}"),
            };
            assert!(e.contains(why), "{entries:?}: {e}");
        }
        // read-only modes in the archive: unpacked writable, and removed on drop
        archive(
            &fmu,
            &[
                ("resources/", &b""[..], 0o555),
                ("resources/data.txt", &b"d"[..], 0o444),
                ("binaries/linux64/m.so", &b"so"[..], 0o755),
            ],
        );
        let dir = unpack_at_most(&fmu, 1 << 16).unwrap();
        let path = dir.path().to_path_buf();
        assert_eq!(
            std::fs::read(path.join("resources/data.txt")).unwrap(),
            b"d"
        );
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = |p: &str| {
                std::fs::metadata(path.join(p))
                    .unwrap()
                    .permissions()
                    .mode()
            };
            assert_eq!(mode("resources/data.txt") & 0o777, 0o644);
            assert_eq!(mode("binaries/linux64/m.so") & 0o777, 0o755);
            assert_ne!(mode("resources") & 0o200, 0, "directory not writable");
        }
        drop(dir);
        assert!(!path.exists(), "the unpacked directory stayed");
        std::fs::remove_dir_all(&base).unwrap();
    }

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
