//! Jobs split over many processes: one shard of a campaign or a data set per process (a
//! Slurm job array task, a Kubernetes Indexed Job pod, or `--shard K/N` by hand), each
//! shard's files written atomically, and a merge that checks every shard is there once
//! and from the same settings.
//!
//! The pieces are small and independent of what is sharded:
//! - [`Shard`]: shard K of N (1-based), parsed from `"K/N"` or read from the scheduler's
//!   environment ([`Shard::from_env`]); [`Shard::range`] gives its items of a job of M, in
//!   contiguous blocks, so that item i is the same item whatever the number of shards.
//! - [`Fingerprint`]: a stable 64-bit hash (FNV-1a) of the settings a job ran with, written
//!   in every shard file, so that a merge refuses shards of different jobs.
//! - [`AtomicFile`]: a file written under a temporary name and renamed into place when
//!   complete, so that a process killed half-way leaves no file a merge would take.
//! - [`check_complete`]: the shards found against the shards expected (missing, duplicate
//!   and mismatched ones named by index).
//!
//! The training data of [`crate::training`] use them
//! ([`crate::training::write_shard_file`], [`crate::training::merge_dataset_shards`]);
//! the project's robustness campaign (`examples/campaign.rs`) too.
//!
//! # Example
//! ```
//! use dual_loop::shard::{Fingerprint, Shard, check_complete};
//! // Shard 2 of 3 of a job of 10 items holds items 3, 4, 5.
//! let shard = Shard::parse("2/3")?;
//! assert_eq!(shard.range(10), 3..6);
//! // The shards of a job cover every item once, whatever their number.
//! let covered: Vec<usize> = (1..=3).flat_map(|k| Shard::new(k, 3).unwrap().range(10)).collect();
//! assert_eq!(covered, (0..10).collect::<Vec<_>>());
//! // A Slurm array task `--array=0-3` with task id 2 is shard 3 of 4.
//! let env = |k: &str| match k {
//!     "SLURM_ARRAY_TASK_ID" => Some("2".to_string()),
//!     "SLURM_ARRAY_TASK_MIN" => Some("0".to_string()),
//!     "SLURM_ARRAY_TASK_MAX" => Some("3".to_string()),
//!     _ => None,
//! };
//! assert_eq!(Shard::from_vars(env)?, Some(Shard::new(3, 4)?));
//! // A merge names what is missing.
//! let fp = Fingerprint::new().str("my campaign").u64(1000).finish();
//! let found = [(Shard::new(1, 3)?, fp), (Shard::new(3, 3)?, fp)];
//! let err = check_complete(&found).unwrap_err();
//! assert!(err.to_string().contains("missing shard 2 of 3"));
//! # Ok::<(), dual_loop::shard::ShardError>(())
//! ```

use std::fmt;
use std::io::Write as _;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// What can go wrong when splitting, writing or merging shards.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ShardError {
    /// A shard given as text is not `K/N` with 1 <= K <= N.
    #[error("shard `{text}`: {reason} (write K/N with 1 <= K <= N, e.g. 3/8)")]
    Malformed {
        /// The text given.
        text: String,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// A shard index outside 1..=count, or a count of zero.
    #[error("shard {index} of {count}: the index must be in 1..={count} and the count at least 1")]
    OutOfRange {
        /// The index given (1-based).
        index: usize,
        /// The count given.
        count: usize,
    },
    /// A scheduler variable is set but cannot be used.
    #[error("environment variable {var} = `{value}`: {reason}")]
    Environment {
        /// The variable.
        var: &'static str,
        /// Its value.
        value: String,
        /// Why it cannot be used.
        reason: String,
    },
    /// Shards of a job are missing from a merge.
    #[error("{}", missing_message(.missing, *.count))]
    Missing {
        /// The missing indices (1-based).
        missing: Vec<usize>,
        /// The job's shard count.
        count: usize,
    },
    /// A shard is present more than once.
    #[error("shard {index} of {count} is present {times} times (in {files})")]
    Duplicate {
        /// The index (1-based).
        index: usize,
        /// The job's shard count.
        count: usize,
        /// How many times.
        times: usize,
        /// The files, where known.
        files: String,
    },
    /// Shards that do not belong to one job (other settings, or another shard count).
    #[error(
        "shard {index} of {count}: {what} is {found}, other shards have {expected}: the shards are not from one job"
    )]
    Mismatch {
        /// The shard (1-based).
        index: usize,
        /// Its count.
        count: usize,
        /// What differs (`settings fingerprint`, `shard count`).
        what: &'static str,
        /// The value the other shards have.
        expected: String,
        /// This shard's value.
        found: String,
    },
    /// No shard at all.
    #[error("no complete shard found in {0}")]
    Empty(String),
    /// A shard file that cannot be read as one (truncated, edited, of another format).
    #[error("shard file {file}: {reason}")]
    Corrupt {
        /// The file.
        file: String,
        /// What is wrong.
        reason: String,
    },
    /// A file could not be written, renamed or read.
    #[error("{path}: {message}")]
    Io {
        /// The file or folder.
        path: String,
        /// The system's message.
        message: String,
    },
}

fn missing_message(missing: &[usize], count: usize) -> String {
    let list: Vec<String> = missing.iter().take(20).map(|i| i.to_string()).collect();
    let more = if missing.len() > 20 {
        format!(" and {} more", missing.len() - 20)
    } else {
        String::new()
    };
    if missing.len() == 1 {
        format!("missing shard {} of {count}", list[0])
    } else {
        format!(
            "missing {} shards of {count}: {}{more}",
            missing.len(),
            list.join(", ")
        )
    }
}

/// Shard `index` of `count` (1-based): one process's part of a job.
///
/// ```
/// use dual_loop::shard::Shard;
/// // Slurm task 3 of an 8-task array over 100 missions.
/// let shard = Shard::new(3, 8)?;
/// assert_eq!(shard.range(100), 25..37);
/// assert_eq!(shard.file_stem(), "shard-0003-of-0008");
/// assert!(Shard::new(9, 8).is_err());
/// # Ok::<(), dual_loop::shard::ShardError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Shard {
    index: usize,
    count: usize,
}

impl Default for Shard {
    /// The whole job (shard 1 of 1).
    fn default() -> Self {
        Self::WHOLE
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = ShardError;
    fn from_str(s: &str) -> Result<Self, ShardError> {
        Self::parse(s)
    }
}

impl Shard {
    /// The whole job in one process (shard 1 of 1).
    pub const WHOLE: Shard = Shard { index: 1, count: 1 };

    /// Shard `index` of `count`, 1-based.
    ///
    /// # Errors
    /// [`ShardError::OutOfRange`] unless 1 <= index <= count.
    pub fn new(index: usize, count: usize) -> Result<Self, ShardError> {
        if count == 0 || index == 0 || index > count {
            return Err(ShardError::OutOfRange { index, count });
        }
        Ok(Self { index, count })
    }

    /// Parses `"K/N"` (spaces around the numbers allowed).
    ///
    /// # Errors
    /// [`ShardError::Malformed`] for text that is not two unsigned integers with
    /// 1 <= K <= N.
    pub fn parse(text: &str) -> Result<Self, ShardError> {
        let bad = |reason| ShardError::Malformed {
            text: text.to_string(),
            reason,
        };
        let (k, n) = text.split_once('/').ok_or_else(|| bad("no `/`"))?;
        let k: usize = k.trim().parse().map_err(|_| bad("K is not an integer"))?;
        let n: usize = n.trim().parse().map_err(|_| bad("N is not an integer"))?;
        if n == 0 {
            return Err(bad("N must be at least 1"));
        }
        if k == 0 || k > n {
            return Err(bad("K must be in 1..=N"));
        }
        Ok(Self { index: k, count: n })
    }

    /// The shard given by the scheduler's environment of this process, if any:
    /// - a Slurm job array task: `SLURM_ARRAY_TASK_ID` with `SLURM_ARRAY_TASK_MIN` and
    ///   `SLURM_ARRAY_TASK_MAX` (and `SLURM_ARRAY_TASK_STEP` if not 1), or with
    ///   `SLURM_ARRAY_TASK_COUNT` for an array that starts at 0; task `MIN` is shard 1;
    /// - a Kubernetes Indexed Job pod: `JOB_COMPLETION_INDEX` (0-based) with the job's
    ///   completions in `JOB_COMPLETIONS` (Kubernetes does not set it; the manifest in
    ///   `docs/deploy/` sets it from the same value as `spec.completions`).
    ///
    /// `Ok(None)` when neither is set.
    ///
    /// # Errors
    /// [`ShardError::Environment`] for a variable that is set but not usable (not an
    /// integer, a task outside its array, an array with gaps, a missing count).
    pub fn from_env() -> Result<Option<Self>, ShardError> {
        Self::from_vars(|k| std::env::var(k).ok())
    }

    /// [`Shard::from_env`] over any variable lookup (for tests and for launchers that pass
    /// the variables otherwise).
    ///
    /// # Errors
    /// As [`Shard::from_env`].
    pub fn from_vars(get: impl Fn(&str) -> Option<String>) -> Result<Option<Self>, ShardError> {
        let int = |var: &'static str| -> Result<Option<usize>, ShardError> {
            match get(var) {
                None => Ok(None),
                Some(v) => {
                    v.trim()
                        .parse::<usize>()
                        .map(Some)
                        .map_err(|_| ShardError::Environment {
                            var,
                            value: v.clone(),
                            reason: "not an unsigned integer".into(),
                        })
                }
            }
        };
        let env_err = |var: &'static str, value: usize, reason: String| ShardError::Environment {
            var,
            value: value.to_string(),
            reason,
        };
        if let Some(id) = int("SLURM_ARRAY_TASK_ID")? {
            let step = int("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1);
            if step == 0 {
                return Err(env_err(
                    "SLURM_ARRAY_TASK_STEP",
                    0,
                    "must be at least 1".into(),
                ));
            }
            let min = int("SLURM_ARRAY_TASK_MIN")?;
            let max = int("SLURM_ARRAY_TASK_MAX")?;
            let count = int("SLURM_ARRAY_TASK_COUNT")?;
            let (min, n) = match (min, max) {
                (Some(min), Some(max)) => {
                    if max < min {
                        return Err(env_err(
                            "SLURM_ARRAY_TASK_MAX",
                            max,
                            format!("below SLURM_ARRAY_TASK_MIN = {min}"),
                        ));
                    }
                    let n = (max - min) / step + 1;
                    // An array with gaps (`--array=1,4,9`) has fewer tasks than its span:
                    // its ids do not number shards 1..N.
                    if let Some(c) = count
                        && c != n
                    {
                        return Err(env_err(
                            "SLURM_ARRAY_TASK_COUNT",
                            c,
                            format!(
                                "the array {min}-{max}:{step} has {n} ids: an array with gaps cannot number its shards (use --array={min}-{}, or --shard K/N)",
                                min + (c - 1) * step
                            ),
                        ));
                    }
                    (min, n)
                }
                (None, None) => match count {
                    Some(c) => (0, c),
                    None => {
                        return Err(env_err(
                            "SLURM_ARRAY_TASK_ID",
                            id,
                            "set without SLURM_ARRAY_TASK_MIN/MAX or SLURM_ARRAY_TASK_COUNT".into(),
                        ));
                    }
                },
                _ => {
                    return Err(env_err(
                        "SLURM_ARRAY_TASK_ID",
                        id,
                        "SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_MAX must be set together".into(),
                    ));
                }
            };
            if id < min || (id - min) % step != 0 || (id - min) / step >= n {
                return Err(env_err(
                    "SLURM_ARRAY_TASK_ID",
                    id,
                    format!("not a task of the array ({n} tasks from {min}, step {step})"),
                ));
            }
            return Ok(Some(Self::new((id - min) / step + 1, n)?));
        }
        if let Some(i) = int("JOB_COMPLETION_INDEX")? {
            let Some(n) = int("JOB_COMPLETIONS")? else {
                return Err(env_err(
                    "JOB_COMPLETION_INDEX",
                    i,
                    "set without JOB_COMPLETIONS (the Indexed Job's spec.completions; set it in the pod's env)".into(),
                ));
            };
            if i >= n {
                return Err(env_err(
                    "JOB_COMPLETION_INDEX",
                    i,
                    format!("not below JOB_COMPLETIONS = {n}"),
                ));
            }
            return Ok(Some(Self::new(i + 1, n)?));
        }
        Ok(None)
    }

    /// The shard's index, 1-based.
    pub fn index(&self) -> usize {
        self.index
    }

    /// The job's shard count.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Whether this is the whole job (1 of 1).
    pub fn is_whole(&self) -> bool {
        self.count == 1
    }

    /// The items of a job of `total` that this shard holds: the K-th of N contiguous
    /// blocks whose sizes differ by at most one, `floor((K-1) M / N) .. floor(K M / N)`.
    /// Shards with more shards than items are empty ranges (a valid, empty shard).
    pub fn range(&self, total: usize) -> Range<usize> {
        // u128: K * M overflows usize only beyond 2^64 / N items, but cost nothing.
        let at = |k: usize| ((k as u128 * total as u128) / self.count as u128) as usize;
        at(self.index - 1)..at(self.index)
    }

    /// This shard's block of `items` ([`Shard::range`] of their count).
    ///
    /// ```
    /// use dual_loop::shard::Shard;
    /// let missions = ["a", "b", "c", "d", "e"];
    /// assert_eq!(Shard::new(1, 2)?.of(&missions), &["a", "b"]);
    /// assert_eq!(Shard::new(2, 2)?.of(&missions), &["c", "d", "e"]);
    /// # Ok::<(), dual_loop::shard::ShardError>(())
    /// ```
    pub fn of<'a, T>(&self, items: &'a [T]) -> &'a [T] {
        &items[self.range(items.len())]
    }

    /// A file-name stem that sorts by index: `shard-0003-of-0008`.
    pub fn file_stem(&self) -> String {
        format!("shard-{:04}-of-{:04}", self.index, self.count)
    }
}

/// A stable 64-bit FNV-1a hash of a job's settings, the same on every machine and run
/// (unlike `std`'s hashers, whose output may change between releases). Not a
/// cryptographic hash: it tells shards of different jobs apart, it does not authenticate.
///
/// ```
/// use dual_loop::shard::Fingerprint;
/// // What a job's data depend on: a seed, a count and some settings' values.
/// let a = Fingerprint::new().u64(2026).u64(2000).f64s(&[0.5, 0.01]).finish();
/// let b = Fingerprint::new().u64(2026).u64(2000).f64s(&[0.5, 0.02]).finish();
/// assert_ne!(a, b);                                    // another setting, another job
/// assert_eq!(a, Fingerprint::new().u64(2026).u64(2000).f64s(&[0.5, 0.01]).finish());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fingerprint(u64);

impl Default for Fingerprint {
    fn default() -> Self {
        Self::new()
    }
}

impl Fingerprint {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;

    /// An empty fingerprint (the FNV offset basis).
    pub fn new() -> Self {
        Self(Self::OFFSET)
    }

    /// Adds bytes.
    #[must_use]
    pub fn bytes(mut self, data: &[u8]) -> Self {
        for b in data {
            self.0 ^= u64::from(*b);
            self.0 = self.0.wrapping_mul(Self::PRIME);
        }
        self
    }

    /// Adds a string, length-prefixed (so that `("ab", "c")` and `("a", "bc")` differ).
    #[must_use]
    pub fn str(self, s: &str) -> Self {
        self.u64(s.len() as u64).bytes(s.as_bytes())
    }

    /// Adds an integer (little-endian bytes).
    #[must_use]
    pub fn u64(self, v: u64) -> Self {
        self.bytes(&v.to_le_bytes())
    }

    /// Adds floats by their bit patterns (exact: 0.1 and 0.1 + 1e-17 differ, -0 and 0
    /// differ, a NaN is its payload).
    #[must_use]
    pub fn f64s(self, values: &[f64]) -> Self {
        values
            .iter()
            .fold(self.u64(values.len() as u64), |h, v| h.u64(v.to_bits()))
    }

    /// Adds a value's `Debug` text: a convenient fingerprint of a settings struct whose
    /// `Debug` prints every field (floats in Rust's round-trip form).
    #[must_use]
    pub fn debug(self, value: &impl fmt::Debug) -> Self {
        self.str(&format!("{value:?}"))
    }

    /// The hash.
    pub fn finish(self) -> u64 {
        self.0
    }
}

/// Shards found in a merge, each with its job's settings fingerprint, checked against one
/// job: every index of 1..=N present once, one shard count, one fingerprint. Returns the
/// shard count.
///
/// # Errors
/// [`ShardError::Empty`] for no shards; [`ShardError::Mismatch`] for shards of another
/// count or fingerprint than the first; [`ShardError::Duplicate`] for an index present
/// twice; [`ShardError::Missing`] with every missing index.
pub fn check_complete(found: &[(Shard, u64)]) -> Result<usize, ShardError> {
    check_complete_in(found, &[], "the given shards")
}

/// [`check_complete`] with the file each shard came from (named in the errors) and the
/// folder searched.
///
/// # Errors
/// As [`check_complete`].
pub fn check_complete_in(
    found: &[(Shard, u64)],
    files: &[String],
    folder: &str,
) -> Result<usize, ShardError> {
    let Some(&(first, fp)) = found.first() else {
        return Err(ShardError::Empty(folder.to_string()));
    };
    let n = first.count;
    for &(s, f) in found {
        if s.count != n {
            return Err(ShardError::Mismatch {
                index: s.index,
                count: s.count,
                what: "shard count",
                expected: n.to_string(),
                found: s.count.to_string(),
            });
        }
        if f != fp {
            return Err(ShardError::Mismatch {
                index: s.index,
                count: s.count,
                what: "settings fingerprint",
                expected: format!("{fp:016x}"),
                found: format!("{f:016x}"),
            });
        }
    }
    let mut seen = vec![Vec::new(); n];
    for (i, &(s, _)) in found.iter().enumerate() {
        seen[s.index - 1].push(i);
    }
    if let Some((k, at)) = seen.iter().enumerate().find(|(_, v)| v.len() > 1) {
        return Err(ShardError::Duplicate {
            index: k + 1,
            count: n,
            times: at.len(),
            files: at
                .iter()
                .map(|&i| {
                    files
                        .get(i)
                        .cloned()
                        .unwrap_or_else(|| format!("entry {i}"))
                })
                .collect::<Vec<_>>()
                .join(", "),
        });
    }
    let missing: Vec<usize> = (1..=n).filter(|k| seen[k - 1].is_empty()).collect();
    if !missing.is_empty() {
        return Err(ShardError::Missing { missing, count: n });
    }
    Ok(n)
}

fn io_err(path: &Path, e: std::io::Error) -> ShardError {
    ShardError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// A file written under a temporary name in its folder (`NAME.tmp-PID`) and renamed to
/// `NAME` by [`AtomicFile::commit`] after its data reached the disk: readers see the whole
/// file or none. Dropped without a commit (an error, a panic) it removes its temporary; a
/// process killed with -9 leaves only the temporary, which no merge takes (and
/// [`remove_stale_temporaries`] clears). Writes are buffered; the file's FNV-1a checksum
/// and length are kept as it is written ([`AtomicFile::checksum`]).
///
/// ```
/// use dual_loop::shard::AtomicFile;
/// let path = std::env::temp_dir().join(format!("atomic-doc-{}.txt", std::process::id()));
/// let mut f = AtomicFile::create(&path)?;
/// f.write(b"all or nothing\n")?;
/// assert!(!path.exists());                                 // nothing visible before the commit
/// f.commit()?;
/// assert_eq!(std::fs::read_to_string(&path)?, "all or nothing\n");
/// std::fs::remove_file(&path)?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct AtomicFile {
    tmp: PathBuf,
    path: PathBuf,
    file: Option<std::io::BufWriter<std::fs::File>>,
    sum: Fingerprint,
    len: u64,
}

impl AtomicFile {
    /// Starts `path` (its folder is created if needed).
    ///
    /// # Errors
    /// [`ShardError::Io`] if the folder or the temporary cannot be created.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, ShardError> {
        let path = path.as_ref().to_path_buf();
        let name = path
            .file_name()
            .ok_or_else(|| ShardError::Io {
                path: path.display().to_string(),
                message: "not a file name".into(),
            })?
            .to_string_lossy()
            .to_string();
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        }
        let tmp = path.with_file_name(format!("{name}.tmp-{}", std::process::id()));
        let file = std::fs::File::create(&tmp).map_err(|e| io_err(&tmp, e))?;
        Ok(Self {
            tmp,
            path,
            file: Some(std::io::BufWriter::new(file)),
            sum: Fingerprint::new(),
            len: 0,
        })
    }

    /// Appends bytes.
    ///
    /// # Errors
    /// [`ShardError::Io`] if the write fails (a full disk).
    pub fn write(&mut self, data: &[u8]) -> Result<(), ShardError> {
        let f = self.file.as_mut().ok_or_else(|| ShardError::Io {
            path: self.path.display().to_string(),
            message: "written after commit".into(),
        })?;
        f.write_all(data).map_err(|e| io_err(&self.tmp, e))?;
        self.sum = self.sum.bytes(data);
        self.len += data.len() as u64;
        Ok(())
    }

    /// FNV-1a checksum and length of what has been written so far.
    pub fn checksum(&self) -> (u64, u64) {
        (self.sum.finish(), self.len)
    }

    /// Flushes, syncs the data to disk and renames the temporary to the final name (and
    /// syncs the folder, so the rename survives a crash). Returns the checksum and length.
    ///
    /// # Errors
    /// [`ShardError::Io`] if the flush, sync or rename fails (the temporary is removed).
    pub fn commit(mut self) -> Result<(u64, u64), ShardError> {
        let f = self.file.take().ok_or_else(|| ShardError::Io {
            path: self.path.display().to_string(),
            message: "committed twice".into(),
        })?;
        let file = f
            .into_inner()
            .map_err(|e| io_err(&self.tmp, e.into_error()))?;
        file.sync_all().map_err(|e| io_err(&self.tmp, e))?;
        drop(file);
        std::fs::rename(&self.tmp, &self.path).map_err(|e| io_err(&self.path, e))?;
        if let Some(dir) = self.path.parent().filter(|d| !d.as_os_str().is_empty())
            && let Ok(d) = std::fs::File::open(dir)
        {
            // Not every platform can sync a folder (Windows): the rename stands either way.
            let _ = d.sync_all();
        }
        Ok(self.checksum())
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Removes temporaries (`NAME.tmp-PID`) in `dir` whose names start with `prefix` and whose
/// process is gone (on Linux, where `/proc` tells; elsewhere only this process's own),
/// left by shards killed half-way. Returns how many were removed.
///
/// # Errors
/// [`ShardError::Io`] if the folder cannot be listed (a missing folder is no error).
pub fn remove_stale_temporaries(dir: &Path, prefix: &str) -> Result<usize, ShardError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(io_err(dir, e)),
    };
    let proc = Path::new("/proc/self").exists();
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().to_string();
        if !name.starts_with(prefix) {
            continue;
        }
        let Some(pid) = name
            .rsplit_once(".tmp-")
            .and_then(|(_, p)| p.parse::<u32>().ok())
        else {
            continue;
        };
        let dead = if pid == std::process::id() {
            false
        } else if proc {
            !Path::new(&format!("/proc/{pid}")).exists()
        } else {
            false
        };
        if dead && std::fs::remove_file(entry.path()).is_ok() {
            removed += 1;
        }
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn vars<'a>(pairs: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            pairs
                .iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn parse_accepts_k_of_n_and_refuses_the_rest() {
        assert_eq!(Shard::parse("3/8").unwrap(), Shard::new(3, 8).unwrap());
        assert_eq!(Shard::parse(" 1 / 1 ").unwrap(), Shard::WHOLE);
        for bad in ["", "3", "0/4", "5/4", "1/0", "a/4", "1/b", "-1/4", "1/2/3"] {
            assert!(
                matches!(Shard::parse(bad), Err(ShardError::Malformed { .. })),
                "{bad} accepted"
            );
        }
        assert!(matches!(
            Shard::new(0, 3),
            Err(ShardError::OutOfRange { .. })
        ));
        assert!(matches!(
            Shard::new(4, 3),
            Err(ShardError::OutOfRange { .. })
        ));
        assert_eq!(Shard::new(3, 8).unwrap().file_stem(), "shard-0003-of-0008");
        assert_eq!(Shard::new(3, 8).unwrap().to_string(), "3/8");
    }

    #[test]
    fn slurm_and_kubernetes_environments() {
        // --array=1-4, task 4: shard 4 of 4.
        let s = Shard::from_vars(vars(&[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]));
        assert_eq!(s.unwrap(), Some(Shard::new(4, 4).unwrap()));
        // --array=10-16:2 (10, 12, 14, 16), task 14: shard 3 of 4.
        let s = Shard::from_vars(vars(&[
            ("SLURM_ARRAY_TASK_ID", "14"),
            ("SLURM_ARRAY_TASK_MIN", "10"),
            ("SLURM_ARRAY_TASK_MAX", "16"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
        ]));
        assert_eq!(s.unwrap(), Some(Shard::new(3, 4).unwrap()));
        // Only a count: ids from 0.
        let s = Shard::from_vars(vars(&[
            ("SLURM_ARRAY_TASK_ID", "0"),
            ("SLURM_ARRAY_TASK_COUNT", "5"),
        ]));
        assert_eq!(s.unwrap(), Some(Shard::new(1, 5).unwrap()));
        // An array with gaps (--array=1,4,9: min 1, max 9, count 3) is refused.
        let s = Shard::from_vars(vars(&[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "9"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ]));
        assert!(
            matches!(
                &s,
                Err(ShardError::Environment {
                    var: "SLURM_ARRAY_TASK_COUNT",
                    ..
                })
            ),
            "{s:?}"
        );
        // Not an integer; a task outside its array; no bounds.
        for pairs in [
            vec![
                ("SLURM_ARRAY_TASK_ID", "x"),
                ("SLURM_ARRAY_TASK_COUNT", "2"),
            ],
            vec![
                ("SLURM_ARRAY_TASK_ID", "7"),
                ("SLURM_ARRAY_TASK_MIN", "1"),
                ("SLURM_ARRAY_TASK_MAX", "4"),
            ],
            vec![("SLURM_ARRAY_TASK_ID", "1")],
            vec![("SLURM_ARRAY_TASK_ID", "1"), ("SLURM_ARRAY_TASK_MIN", "1")],
        ] {
            assert!(
                matches!(
                    Shard::from_vars(vars(&pairs)),
                    Err(ShardError::Environment { .. })
                ),
                "{pairs:?}"
            );
        }
        // Kubernetes Indexed Job: index 0-based.
        let s = Shard::from_vars(vars(&[
            ("JOB_COMPLETION_INDEX", "2"),
            ("JOB_COMPLETIONS", "3"),
        ]));
        assert_eq!(s.unwrap(), Some(Shard::new(3, 3).unwrap()));
        for pairs in [
            vec![("JOB_COMPLETION_INDEX", "3"), ("JOB_COMPLETIONS", "3")],
            vec![("JOB_COMPLETION_INDEX", "0")],
        ] {
            assert!(matches!(
                Shard::from_vars(vars(&pairs)),
                Err(ShardError::Environment { .. })
            ));
        }
        assert_eq!(Shard::from_vars(vars(&[])).unwrap(), None);
    }

    proptest! {
        /// The shards of a job partition it in order, with sizes within one of each other.
        #[test]
        fn ranges_partition_the_job(total in 0usize..5000, n in 1usize..300) {
            let mut next = 0;
            let (mut lo, mut hi) = (usize::MAX, 0);
            for k in 1..=n {
                let r = Shard::new(k, n).unwrap().range(total);
                prop_assert_eq!(r.start, next);
                next = r.end;
                lo = lo.min(r.len());
                hi = hi.max(r.len());
            }
            prop_assert_eq!(next, total);
            prop_assert!(hi - lo <= 1);
        }
    }

    #[test]
    fn fingerprint_is_fnv1a() {
        // FNV-1a 64 test vectors (Fowler, Noll, Vo).
        assert_eq!(Fingerprint::new().finish(), 0xcbf2_9ce4_8422_2325);
        assert_eq!(
            Fingerprint::new().bytes(b"a").finish(),
            0xaf63_dc4c_8601_ec8c
        );
        assert_eq!(
            Fingerprint::new().bytes(b"foobar").finish(),
            0x8594_4171_f739_67e8
        );
        let a = Fingerprint::new().str("ab").str("c").finish();
        let b = Fingerprint::new().str("a").str("bc").finish();
        assert_ne!(a, b);
        assert_ne!(
            Fingerprint::new().f64s(&[0.0]).finish(),
            Fingerprint::new().f64s(&[-0.0]).finish()
        );
    }

    #[test]
    fn complete_missing_duplicate_and_mismatched_shards() {
        let s = |k, n| Shard::new(k, n).unwrap();
        assert_eq!(check_complete(&[(s(2, 2), 7), (s(1, 2), 7)]).unwrap(), 2);
        let e = check_complete(&[(s(1, 5), 7), (s(4, 5), 7)]).unwrap_err();
        assert_eq!(
            e,
            ShardError::Missing {
                missing: vec![2, 3, 5],
                count: 5
            }
        );
        assert_eq!(e.to_string(), "missing 3 shards of 5: 2, 3, 5");
        let e = check_complete_in(
            &[(s(1, 2), 7), (s(1, 2), 7), (s(2, 2), 7)],
            &["a".into(), "b".into(), "c".into()],
            "dir",
        )
        .unwrap_err();
        assert!(
            matches!(&e, ShardError::Duplicate { index: 1, times: 2, files, .. } if files == "a, b"),
            "{e:?}"
        );
        assert!(matches!(
            check_complete(&[(s(1, 2), 7), (s(2, 3), 7)]),
            Err(ShardError::Mismatch {
                what: "shard count",
                ..
            })
        ));
        assert!(matches!(
            check_complete(&[(s(1, 2), 7), (s(2, 2), 8)]),
            Err(ShardError::Mismatch {
                what: "settings fingerprint",
                ..
            })
        ));
        assert!(matches!(check_complete(&[]), Err(ShardError::Empty(_))));
    }

    #[test]
    fn atomic_file_appears_only_when_committed() {
        let dir = std::env::temp_dir().join(format!("dl-shard-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("out.txt");
        let mut f = AtomicFile::create(&path).unwrap();
        f.write(b"foo").unwrap();
        f.write(b"bar").unwrap();
        assert!(!path.exists(), "visible before the commit");
        let (sum, len) = f.commit().unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"foobar");
        assert_eq!((sum, len), (0x8594_4171_f739_67e8, 6));
        // Dropped without a commit: nothing left, not even the temporary.
        let mut g = AtomicFile::create(dir.join("other.txt")).unwrap();
        g.write(b"half").unwrap();
        drop(g);
        let names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .collect();
        assert_eq!(names, vec!["out.txt".to_string()]);
        // A dead process's temporary is stale; this process's own is not.
        std::fs::write(dir.join("out.txt.tmp-4194304999"), b"x").unwrap();
        std::fs::write(
            dir.join(format!("out.txt.tmp-{}", std::process::id())),
            b"x",
        )
        .unwrap();
        if Path::new("/proc/self").exists() {
            assert_eq!(remove_stale_temporaries(&dir, "out.txt").unwrap(), 1);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
