//! Command-line pieces shared by the examples (clap, derive): the same flag means the same
//! thing in every example, `--help` describes them, and an unknown flag is an error.

use std::path::PathBuf;

/// Where an example writes its outputs.
#[derive(clap::Args, Debug, Clone)]
pub struct Output {
    /// Output directory (created if needed).
    #[arg(long, value_name = "DIR", default_value = "target/paper")]
    pub out: PathBuf,
}

/// Worker threads for independent missions (DAgger data generation).
#[derive(clap::Args, Debug, Clone)]
pub struct Threads {
    /// Worker threads for the independent missions of data generation.
    #[arg(long, value_name = "N", default_value_t = 2, value_parser = clap::value_parser!(u16).range(1..=256))]
    pub threads: u16,
}

/// `--shard K/N` for clap: [`dual_loop::shard::Shard::parse`] with its message.
#[allow(dead_code)] // not every example shards
pub fn parse_shard(s: &str) -> Result<dual_loop::shard::Shard, String> {
    dual_loop::shard::Shard::parse(s).map_err(|e| e.to_string())
}

/// The shard a run is: `--shard` if given, else the one of the Slurm array task or
/// Kubernetes Indexed Job pod it runs in (said on stderr), else none.
///
/// # Errors
/// Scheduler variables that are set but unusable.
#[allow(dead_code)]
pub fn shard_or_env(
    example: &str,
    explicit: Option<dual_loop::shard::Shard>,
) -> Result<Option<dual_loop::shard::Shard>, Box<dyn std::error::Error>> {
    if explicit.is_some() {
        return Ok(explicit);
    }
    let s = dual_loop::shard::Shard::from_env()?;
    if let Some(s) = s {
        eprintln!("{example}: shard {s} from the scheduler's environment");
    }
    Ok(s)
}

/// One shard of one DAgger data round (the examples that train): `--round R --shard K/N`.
#[derive(clap::Args, Debug, Clone)]
#[allow(dead_code)]
pub struct DataShard {
    /// The data round: 0 (the teacher drives), 1 or 2 (DAgger: the student drives).
    #[arg(long, value_name = "R", value_parser = clap::value_parser!(u8).range(0..=2))]
    pub round: u8,
    /// Shard K of N of the round's missions; without it, the shard of the Slurm array
    /// task or Kubernetes Indexed Job pod, or else all of them (1/1).
    #[arg(long, value_name = "K/N", value_parser = parse_shard)]
    pub shard: Option<dual_loop::shard::Shard>,
}

#[allow(dead_code)]
impl DataShard {
    /// The shard to run ([`shard_or_env`], else the whole round).
    ///
    /// # Errors
    /// As [`shard_or_env`].
    pub fn resolve(
        &self,
        example: &str,
    ) -> Result<dual_loop::shard::Shard, Box<dyn std::error::Error>> {
        Ok(shard_or_env(example, self.shard)?.unwrap_or(dual_loop::shard::Shard::WHOLE))
    }
}

/// An exclusive claim on an output folder for one run: `DIR/.lock` holds the run's process
/// id, created with `create_new` (atomic), removed when the run ends (ok or not). A second
/// run into the same folder is refused while the first is alive; a lock whose process is
/// gone (a run killed with -9) is taken over. Two runs into one folder used to mix their
/// files while each STATUS said "complete ... from this run".
#[allow(dead_code)] // not every example writes files
pub struct FolderLock {
    path: PathBuf,
}

#[allow(dead_code)]
impl FolderLock {
    /// Takes the lock on `dir` (created if needed).
    ///
    /// # Errors
    /// Another live run holds it, or the folder or lock file cannot be written.
    pub fn take(dir: &std::path::Path) -> Result<Self, Box<dyn std::error::Error>> {
        use std::io::Write as _;
        std::fs::create_dir_all(dir)?;
        let path = dir.join(".lock");
        let me = std::process::id();
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    // A lock without its pid (a full disk) would block every later run:
                    // remove it and say why.
                    if let Err(e) = writeln!(f, "{me}").and_then(|()| f.sync_all()) {
                        drop(f);
                        let _ = std::fs::remove_file(&path);
                        return Err(format!(
                            "{}: cannot write the folder lock: {e}",
                            path.display()
                        )
                        .into());
                    }
                    return Ok(Self { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let holder = control_core::files::read_text_bounded(&path, 64)
                        .ok()
                        .and_then(|t| t.trim().parse::<u32>().ok());
                    // Where /proc exists (Linux) a dead holder is detected; elsewhere the
                    // lock is respected and the message says how to clear it.
                    let alive = match holder {
                        Some(pid) if std::path::Path::new("/proc/self").exists() => {
                            std::path::Path::new(&format!("/proc/{pid}")).exists()
                        }
                        _ => true,
                    };
                    if alive {
                        return Err(format!(
                            "{}: another run (process {}) is writing to this folder; wait for it, \
                             use another --out, or remove {} if no run is active",
                            dir.display(),
                            holder.map_or_else(|| "unknown".to_string(), |p| p.to_string()),
                            path.display()
                        )
                        .into());
                    }
                    std::fs::remove_file(&path)?; // stale: its run is gone
                }
                Err(e) => return Err(e.into()),
            }
        }
        Err(format!("{}: could not take the folder lock", path.display()).into())
    }

    /// Takes the lock on `dir` and refuses when a live run holds a folder nested with it:
    /// an ancestor (the paper run into `out/` while `tracking` writes `out/tracking`) or a
    /// descendant up to two levels down. The own lock is taken first and dropped on a
    /// conflict, so two runs starting together cannot both go ahead.
    ///
    /// # Errors
    /// As [`FolderLock::take`], and a live run on a nested folder.
    pub fn take_nested(dir: &std::path::Path) -> Result<Self, Box<dyn std::error::Error>> {
        let lock = Self::take(dir)?;
        let me = std::process::id();
        for other in nested_folders(dir, usize::MAX)? {
            if let Some(pid) = live_holder(&other.join(".lock")).filter(|p| *p != me) {
                // `lock` is dropped on return: its file is removed.
                return Err(format!(
                    "{}: another run (process {pid}) is writing to {}, which holds or lies \
                     inside this folder; wait for it or use another --out",
                    dir.display(),
                    other.display()
                )
                .into());
            }
        }
        Ok(lock)
    }
}

/// The process holding the lock file `path`, if it is alive (where /proc tells; elsewhere
/// a lock with a pid is taken as alive).
fn live_holder(path: &std::path::Path) -> Option<u32> {
    let pid = control_core::files::read_text_bounded(path, 64)
        .ok()?
        .trim()
        .parse::<u32>()
        .ok()?;
    let alive = !std::path::Path::new("/proc/self").exists()
        || std::path::Path::new(&format!("/proc/{pid}")).exists();
    alive.then_some(pid)
}

/// The folders nested with `dir`: its ancestors up to `up` levels, then its sub-folders
/// down to two levels.
fn nested_folders(dir: &std::path::Path, up: usize) -> std::io::Result<Vec<PathBuf>> {
    let here = std::fs::canonicalize(dir)?;
    let mut folders: Vec<PathBuf> = here
        .ancestors()
        .skip(1)
        .take(up)
        .map(PathBuf::from)
        .collect();
    descendants(&here, 2, &mut folders);
    Ok(folders)
}

/// Sub-folders of `dir` down to `depth` levels (symbolic links not followed).
fn descendants(dir: &std::path::Path, depth: usize, out: &mut Vec<PathBuf>) {
    if depth == 0 {
        return;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        if e.file_type().is_ok_and(|t| t.is_dir()) {
            out.push(e.path());
            descendants(&e.path(), depth - 1, out);
        }
    }
}

/// Adds a line to every other example's STATUS file in the folders nested with `dir`
/// (two levels up and down): this run is about to overwrite files that those status files
/// call theirs (the paper run rewrites `out/tracking/`, whose STATUS-tracking.txt said
/// "from this run"; `tracking` rewrites a sub-folder of the paper run's output).
fn mark_nested_status(
    dir: &std::path::Path,
    example: &str,
    started: u64,
) -> Result<(), Box<dyn std::error::Error>> {
    let folders = nested_folders(dir, 2)?;
    let own = format!("STATUS-{example}.txt");
    for folder in folders {
        let Ok(entries) = std::fs::read_dir(&folder) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if !(name.starts_with("STATUS-") && name.ends_with(".txt")) || name == own {
                continue;
            }
            let Ok(text) = control_core::files::read_text_bounded(&e.path(), 1 << 16) else {
                continue;
            };
            let note = format!(
                "superseded in part: `{example}` started at unix time {started} writing into \
                 {}; files there are no longer from the run described above\n",
                dir.display()
            );
            rov_paper::report::write(&folder, &name, &format!("{text}{note}"))?;
        }
    }
    Ok(())
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Runs an example's work with a status file `STATUS-<example>.txt` in `dir`: "running"
/// while it works, "complete" when it succeeded, "FAILED" with the error when it did not.
/// The outputs of an earlier run stay in `dir` after a failure (they may be all a user
/// has), so the status file says plainly that they are stale rather than deleting them.
/// The file is written atomically (temporary file, then rename).
#[allow(dead_code)] // not every example writes files
pub fn run_marked<T>(
    dir: &std::path::Path,
    example: &str,
    work: impl FnOnce() -> Result<T, Box<dyn std::error::Error>>,
) -> Result<T, Box<dyn std::error::Error>> {
    let name = format!("STATUS-{example}.txt");
    let now = || {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0)
    };
    let started = now();
    let _lock = FolderLock::take_nested(dir)?;
    mark_nested_status(dir, example, started)?;
    rov_paper::report::write(
        dir,
        &name,
        &format!(
            "running: `{example}` (process {}) started at unix time {started} and has not \
             finished; the files of `{example}` here may be from an earlier run (if that \
             process is gone, the run was killed)\n",
            std::process::id()
        ),
    )?;
    match work() {
        Ok(v) => {
            rov_paper::report::write(
                dir,
                &name,
                &format!(
                    "complete: `{example}` ran from unix time {started} to {}; the files \
                     of `{example}` here are from this run\n",
                    now()
                ),
            )?;
            Ok(v)
        }
        Err(e) => {
            let status = format!(
                "FAILED: `{example}` started at unix time {started} and failed at {}: {e}\n\
                 The files of `{example}` in this folder are STALE (from an earlier run, or \
                 partial).\n",
                now()
            );
            // The error is what the user must see; a status file that cannot be written
            // is reported beside it, not instead of it.
            if let Err(w) = rov_paper::report::write(dir, &name, &status) {
                // A full disk: the status cannot be rewritten, and "running" would then
                // outlive the run. Removing the file needs no space; no status file
                // claims nothing.
                let removed = std::fs::remove_file(dir.join(&name)).is_ok();
                eprintln!(
                    "could not mark {} as failed: {w}{}",
                    dir.display(),
                    if removed {
                        format!("; {name} removed (it said \"running\")")
                    } else {
                        String::new()
                    }
                );
            }
            Err(e)
        }
    }
}
