//! Particle snapshots in legacy VTK format (ParaView opens `*.vtk` series directly), written
//! atomically: a file appears under its final name only once complete.

use crate::solver::Solver;
use std::io::Write;
use std::path::Path;

/// Writes `path` through a temporary file and a rename, so that an interrupted run never leaves
/// a truncated file under the final name.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// Writes `path` atomically with a writer closure: the content goes to a new temporary file
/// beside it (`DIR/.NAME.partial-PID-K`: a name of this process's own, created with `create_new`, so no
/// file of the user's and no other writer's file is touched), is flushed and synced, then
/// renamed over `path`. A reader sees either the previous file (or none) or the complete new
/// one. If `write` (or the flush, or the rename) fails, the temporary file is removed, `path`
/// is left untouched and the error is returned.
pub fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let tmp = partial_path(path);
    let f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)?;
    let result = (|| {
        let mut w = std::io::BufWriter::new(f);
        write(&mut w)?;
        let f = w.into_inner().map_err(|e| e.into_error())?;
        f.sync_all()
    })();
    match result.and_then(|()| std::fs::rename(&tmp, path)) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// `DIR/STEM.partial.EXT` beside `path` (`sweep.csv` → `sweep.partial.csv`): where a long
/// command keeps the rows it has finished while it runs, so that a run cut short keeps them
/// without replacing an earlier, complete file under the final name.
pub fn running_path(path: &Path) -> std::path::PathBuf {
    let stem = path.file_stem().unwrap_or_default().to_string_lossy();
    let name = match path.extension() {
        Some(ext) => format!("{stem}.partial.{}", ext.to_string_lossy()),
        None => format!("{stem}.partial"),
    };
    path.with_file_name(name)
}

/// When a file rewritten while a long command runs is due again: at once the first time, then
/// once ten times the last rewrite's duration has passed since it ended, so that rewriting
/// takes at most about a tenth of the time however large the file grows (a sweep of 10⁶
/// points rewriting its CSV after every point wrote O(N²) bytes).
#[derive(Debug, Default)]
pub struct Rewrites {
    /// The last rewrite's end and duration.
    last: Option<(std::time::Instant, std::time::Duration)>,
}

impl Rewrites {
    /// Is a rewrite due now?
    pub fn due(&self) -> bool {
        self.due_at(std::time::Instant::now())
    }

    /// Is a rewrite due at `now`?
    pub fn due_at(&self, now: std::time::Instant) -> bool {
        self.last
            .is_none_or(|(end, cost)| now.saturating_duration_since(end) >= cost.saturating_mul(10))
    }

    /// Runs `write` as a rewrite and records its duration.
    pub fn run<T>(&mut self, write: impl FnOnce() -> T) -> T {
        let t0 = std::time::Instant::now();
        let r = write();
        let end = std::time::Instant::now();
        self.record(end, end - t0);
        r
    }

    /// Records a rewrite that ended at `end` after `cost`.
    pub fn record(&mut self, end: std::time::Instant, cost: std::time::Duration) {
        self.last = Some((end, cost));
    }
}

/// A CSV that a long command (a sweep, a deposition) fills as its parallel items finish:
/// the finished items go to [`running_path`] beside the output, in item order and at most as
/// often as [`Rewrites`] allows, so that a run cut short keeps them without replacing an
/// earlier, complete CSV; at the end the complete text goes to the output
/// ([`RunningCsv::complete`]) or, for a run that failed as a whole, to the partial file
/// ([`RunningCsv::keep`]).
#[derive(Debug)]
pub struct RunningCsv<T> {
    out: std::path::PathBuf,
    partial: std::path::PathBuf,
    /// The items finished so far (index, item) and the rewrites' throttle.
    state: std::sync::Mutex<(Vec<(usize, T)>, Rewrites)>,
    warned: std::sync::atomic::AtomicBool,
}

impl<T: Clone> RunningCsv<T> {
    /// The running CSV of the output `out`.
    pub fn new(out: &Path) -> Self {
        RunningCsv {
            out: out.to_path_buf(),
            partial: running_path(out),
            state: std::sync::Mutex::new((Vec::new(), Rewrites::default())),
            warned: std::sync::atomic::AtomicBool::new(false),
        }
    }

    /// Where the rows go while the command runs.
    pub fn partial(&self) -> &Path {
        &self.partial
    }

    /// Adds item `k` and, when a rewrite is due, writes the items so far (in index order) as
    /// `render` gives them to the partial file. Returns the error of the first write that
    /// fails (later failures say nothing: one warning per run).
    pub fn add(
        &self,
        k: usize,
        item: &T,
        render: impl FnOnce(&[T]) -> String,
    ) -> Option<std::io::Error> {
        let mut guard = self.state.lock().unwrap_or_else(|e| e.into_inner());
        let (done, rewrites) = &mut *guard;
        done.push((k, item.clone()));
        if !rewrites.due() {
            return None;
        }
        let r = rewrites.run(|| {
            done.sort_by_key(|(k, _)| *k);
            let so_far: Vec<T> = done.iter().map(|(_, t)| t.clone()).collect();
            write_atomic(&self.partial, render(&so_far).as_bytes())
        });
        r.err()
            .filter(|_| !self.warned.swap(true, std::sync::atomic::Ordering::Relaxed))
    }

    /// The complete `text` to the output; the partial file is removed.
    pub fn complete(&self, text: &str) -> std::io::Result<()> {
        write_atomic(&self.out, text.as_bytes())?;
        let _ = std::fs::remove_file(&self.partial);
        Ok(())
    }

    /// The complete `text` of a run that failed as a whole to the partial file: an earlier
    /// CSV under the output's name stays as it was.
    pub fn keep(&self, text: &str) -> std::io::Result<()> {
        write_atomic(&self.partial, text.as_bytes())
    }
}

/// `DIR/.NAME.partial-PID-K`: where [`write_atomic_with`] writes before the rename.
fn partial_path(path: &Path) -> std::path::PathBuf {
    temp_beside(path, "")
}

/// `DIR/.NAME.partial-PID-K` + `suffix`: a temporary name beside `path`, unique to this process
/// and call (K counts the calls) and hidden, so that it is no file of the user's and no other
/// writer's. The plots pass ".png" (their backend picks the format from the extension).
pub(crate) fn temp_beside(path: &Path, suffix: &str) -> std::path::PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static CALLS: AtomicU64 = AtomicU64::new(0);
    let k = CALLS.fetch_add(1, Ordering::Relaxed);
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    let tmp = format!(".{name}.partial-{}-{k}{suffix}", std::process::id());
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.join(tmp),
        _ => std::path::PathBuf::from(tmp),
    }
}

/// Checks, before any work, that [`write_atomic`] will be able to write `path`: its directory
/// exists, `path` is not a directory, and a file can be created beside it (a temporary name as
/// [`write_atomic_with`] uses, removed again at once). `what` names the option the path came from, for
/// the error.
pub fn check_writable(what: &str, path: &Path) -> Result<(), crate::Error> {
    let bad = |reason: String| crate::Error::InvalidArgument {
        name: what.to_string(),
        reason,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(bad(format!(
            "{}: the directory {} does not exist",
            path.display(),
            dir.display()
        )));
    }
    if path.is_dir() {
        return Err(bad(format!("{} is a directory", path.display())));
    }
    let tmp = partial_path(path);
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .map_err(|e| bad(format!("{}: cannot write here: {e}", path.display())))?;
    let _ = std::fs::remove_file(&tmp);
    Ok(())
}

/// Checks that no two of a command's output files are the same path (`(flag, path)` pairs):
/// the second write would replace the first (`--output X --png X` left only the plot).
pub fn check_distinct(outputs: &[(&str, &Path)]) -> Result<(), crate::Error> {
    let abs = resolved;
    for (i, (a, pa)) in outputs.iter().enumerate() {
        if let Some((b, _)) = outputs[..i].iter().find(|(_, pb)| abs(pb) == abs(pa)) {
            return Err(crate::Error::InvalidArgument {
                name: a.to_string(),
                reason: format!(
                    "{} is also {b}: give each output its own file",
                    pa.display()
                ),
            });
        }
    }
    Ok(())
}

/// Checks that no output file of a command is one of its input files (`(flag, path)` pairs
/// each): writing it would replace the input (a review found `sweep scene.toml --output
/// scene.toml` turning the scene into a CSV, exit 0).
pub fn check_not_inputs(
    outputs: &[(&str, &Path)],
    inputs: &[(&str, &Path)],
) -> Result<(), crate::Error> {
    for (o, po) in outputs {
        if let Some((i, _)) = inputs.iter().find(|(_, pi)| resolved(pi) == resolved(po)) {
            return Err(crate::Error::InvalidArgument {
                name: o.to_string(),
                reason: format!(
                    "{} is also the {i} input: writing it would replace the input",
                    po.display()
                ),
            });
        }
    }
    Ok(())
}

/// Progress without a terminal: indicatif draws its bar only on one, so a sweep or a
/// deposition run logged to a file (or read by a pipe) said nothing until the end. With the bar
/// hidden, one line per finished item on stderr: "  3/9 points done, 12 s".
pub fn progress_line(pb: &indicatif::ProgressBar, what: &str, t0: std::time::Instant) {
    if pb.is_hidden() {
        eprintln!(
            "  {}/{} {what} done, {:.0} s",
            pb.position(),
            pb.length().unwrap_or(0),
            t0.elapsed().as_secs_f64()
        );
    }
}

/// A path with its directory resolved (`sub/../k.csv` is `k.csv`, a symlinked directory its
/// target) and the file name as given: two spellings of one file compare equal.
fn resolved(p: &Path) -> std::path::PathBuf {
    let dir = match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    match (std::fs::canonicalize(dir), p.file_name()) {
        (Ok(d), Some(name)) => d.join(name),
        _ => std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf()),
    }
}

/// Name of snapshot `k` of an `impact --vtk` run: `particles_NNNN.vtk`.
pub fn frame_name(k: usize) -> String {
    format!("particles_{k:04}.vtk")
}

/// Name of the series file that lists one run's snapshots with their times.
pub const SERIES_NAME: &str = "particles.vtk.series";

/// ParaView's file-series JSON (`{"file-series-version": "1.0", "files": [{"name", "time"}]}`)
/// for snapshots `(file name, simulated time in s)`: opening it gives exactly one run's frames
/// on the simulation's time axis.
pub fn series_json(frames: &[(String, f64)]) -> String {
    let files: Vec<serde_json::Value> = frames
        .iter()
        .map(|(name, t)| serde_json::json!({ "name": name, "time": t }))
        .collect();
    let doc = serde_json::json!({ "file-series-version": "1.0", "files": files });
    serde_json::to_string_pretty(&doc).unwrap_or_default() + "\n"
}

/// Removes the snapshots `particles_NNNN.vtk` with NNNN ≥ `written` from `dir`: frames of an
/// earlier, longer run, which ParaView would otherwise show as the end of this one. Only names
/// that [`frame_name`] gives are touched. Returns how many were removed.
pub fn remove_stale_frames(dir: &Path, written: usize) -> std::io::Result<usize> {
    let mut removed = 0;
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let name = entry.file_name();
        let Some(index) = name
            .to_str()
            .and_then(|n| n.strip_prefix("particles_"))
            .and_then(|n| n.strip_suffix(".vtk"))
            .and_then(|d| d.parse::<usize>().ok())
            .filter(|&k| name.to_str() == Some(frame_name(k).as_str()))
        else {
            continue; // not a name this command writes (`particles_00003.vtk` included)
        };
        if index >= written && entry.file_type()?.is_file() {
            std::fs::remove_file(entry.path())?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// One snapshot of all particles (legacy VTK, ASCII): position (m), velocity (m/s), plastic
/// strain, temperature (K), damage, pressure (Pa), body index. VTK's legacy reader takes no
/// `nan` or `inf`, so a non-finite value (a state at a numerical failure) is written as 0 and
/// the frame gets one more field, `nonfinite` (1 on a particle with such a value, else 0); the
/// second value returned is the count of those particles (0 for a sound state).
pub fn snapshot(solver: &Solver) -> (Vec<u8>, usize) {
    let p = &solver.particles;
    let n = p.len();
    let mut s = String::with_capacity(n * 120);
    let mut bad = vec![false; n];
    // a finite value as written, anything else as 0 with its particle marked
    let mut put = |s: &mut String, i: usize, v: f64, end: char| {
        if v.is_finite() {
            s.push_str(&format!("{v:e}"));
        } else {
            bad[i] = true;
            s.push('0');
        }
        s.push(end);
    };
    s.push_str(
        "# vtk DataFile Version 3.0\ncoldspray particles (SI units)\nASCII\nDATASET POLYDATA\n",
    );
    s.push_str(&format!("POINTS {n} double\n"));
    for (i, x) in p.x.iter().enumerate() {
        put(&mut s, i, x.x, ' ');
        put(&mut s, i, x.y, ' ');
        put(&mut s, i, x.z, '\n');
    }
    s.push_str(&format!("VERTICES {n} {}\n", 2 * n));
    for i in 0..n {
        s.push_str(&format!("1 {i}\n"));
    }
    s.push_str(&format!("POINT_DATA {n}\nVECTORS velocity double\n"));
    for (i, v) in p.v.iter().enumerate() {
        put(&mut s, i, v.x, ' ');
        put(&mut s, i, v.y, ' ');
        put(&mut s, i, v.z, '\n');
    }
    let mut scalar = |name: &str, f: &dyn Fn(usize) -> f64| {
        s.push_str(&format!("SCALARS {name} double 1\nLOOKUP_TABLE default\n"));
        for i in 0..n {
            put(&mut s, i, f(i), '\n');
        }
    };
    let zero = |_: usize| 0.0;
    match &p.effects.plastic_strain {
        Some(e) => scalar("plastic_strain", &|i| e[i]),
        None => scalar("plastic_strain", &zero),
    }
    match &p.effects.temperature {
        Some(t) => scalar("temperature", &|i| t[i]),
        None => scalar("temperature", &|i| {
            solver.bodies[p.body[i] as usize].initial_temperature
        }),
    }
    match &p.effects.damage {
        Some(d) => scalar("damage", &|i| d[i]),
        None => scalar("damage", &zero),
    }
    scalar("pressure", &|i| p.pressure[i]);
    scalar("body", &|i| p.body[i] as f64);
    let count = bad.iter().filter(|&&b| b).count();
    if count > 0 {
        s.push_str("SCALARS nonfinite double 1\nLOOKUP_TABLE default\n");
        for b in &bad {
            s.push_str(if *b { "1\n" } else { "0\n" });
        }
    }
    (s.into_bytes(), count)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two spellings of one file are one output (`sub/../k.csv` and `k.csv`); two names in
    /// one directory are two; the partial file of `sweep.csv` is `sweep.partial.csv`.
    #[test]
    fn outputs_are_compared_by_their_resolved_directory() {
        let dir = std::env::temp_dir().join(format!("coldspray-distinct-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("sub")).unwrap();
        let a = dir.join("sub/../k.csv");
        let b = dir.join("k.csv");
        let e = check_distinct(&[("--output", &a), ("--png", &b)]).unwrap_err();
        assert!(e.to_string().contains("is also --output"), "{e}");
        assert!(check_distinct(&[("--output", &b), ("--png", &dir.join("k.png"))]).is_ok());
        assert_eq!(running_path(&b), dir.join("k.partial.csv"));
        assert_eq!(running_path(Path::new("out")), Path::new("out.partial"));
        std::fs::remove_dir_all(&dir).ok();
    }

    /// A running CSV: the first item finished is written to the partial file at once, the
    /// items in index order; `keep` leaves the output as it was, `complete` writes it and
    /// removes the partial file.
    #[test]
    fn a_running_csv_keeps_the_earlier_output_until_complete() {
        let dir = std::env::temp_dir().join(format!("coldspray-running-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("r.csv");
        std::fs::write(&out, "earlier\n").unwrap();
        let running = RunningCsv::new(&out);
        let render = |v: &[u32]| v.iter().map(|x| format!("{x}\n")).collect::<String>();
        assert!(running.add(2, &20, render).is_none());
        assert_eq!(std::fs::read_to_string(running.partial()).unwrap(), "20\n");
        running.keep(&render(&[10, 20])).unwrap();
        assert_eq!(std::fs::read_to_string(&out).unwrap(), "earlier\n");
        assert_eq!(
            std::fs::read_to_string(running.partial()).unwrap(),
            "10\n20\n"
        );
        running.complete("10\n20\n").unwrap();
        assert_eq!(std::fs::read_to_string(&out).unwrap(), "10\n20\n");
        assert!(!running.partial().exists());
        std::fs::remove_dir_all(&dir).ok();
    }

    /// A rewrite is due at once, then not before ten times its duration has passed since
    /// it ended (instants given, not read off the clock).
    #[test]
    fn rewrites_take_at_most_a_tenth_of_the_time() {
        use std::time::{Duration, Instant};
        let mut r = Rewrites::default();
        let t = Instant::now();
        assert!(r.due_at(t));
        r.record(t, Duration::from_millis(100));
        assert!(!r.due_at(t));
        assert!(!r.due_at(t + Duration::from_millis(999)));
        assert!(r.due_at(t + Duration::from_millis(1000)));
        r.record(t, Duration::ZERO);
        assert!(
            r.due_at(t),
            "a rewrite that took no time is due again at once"
        );
    }

    /// A state holding NaN and ∞ (as at a numerical failure) is written with 0 in their place
    /// and a `nonfinite` field marking their particles, so that VTK's legacy reader, which
    /// takes no `nan`/`inf`, still reads the frame; a sound state has no such field.
    #[test]
    fn non_finite_values_are_marked_not_written() {
        let mut scene = crate::scene::Scene::default_scene();
        scene.numerics.resolution = 4;
        let mut solver = Solver::new(&scene).unwrap();
        let (sound, count) = snapshot(&solver);
        let sound = String::from_utf8(sound).unwrap();
        assert_eq!(count, 0);
        assert!(!sound.contains("nonfinite"));
        solver.particles.v[3].y = f64::NAN;
        solver.particles.x[5].z = f64::INFINITY;
        let (text, count) = snapshot(&solver);
        let text = String::from_utf8(text).unwrap();
        assert_eq!(count, 2);
        let lower = text.to_lowercase();
        assert!(!lower.contains("nan") && !lower.contains("inf"));
        let n = solver.particles.len();
        let flags: Vec<&str> = text
            .split("SCALARS nonfinite double 1\nLOOKUP_TABLE default\n")
            .nth(1)
            .unwrap()
            .lines()
            .collect();
        assert_eq!(flags.len(), n);
        for (i, f) in flags.iter().enumerate() {
            assert_eq!(*f, if i == 3 || i == 5 { "1" } else { "0" }, "particle {i}");
        }
    }
}
