//! Reading input files with a size limit and without blocking.
//!
//! Every crate of the workspace that reads a user's file (vehicle and settings TOML, weight
//! files, the examples' CSV) reads it through [`read_bounded`] or [`read_text_bounded`], so
//! that no input path can hang the reader or exhaust memory:
//!
//! - only regular files are read: a directory, a FIFO (which blocks on open until a writer
//!   appears), a socket or a device such as `/dev/zero` (which never ends) is refused from
//!   its metadata, before anything is opened;
//! - at most `limit` bytes are read: a larger file is refused from its size, and a file that
//!   grows while it is read (or reports a size of 0, as `/proc` files do) is cut at
//!   `limit + 1` bytes and refused;
//! - text must be UTF-8.
//!
//! The failure never depends on timing: what is refused is refused on the first try.
//!
//! ```
//! use control_core::files::{read_text_bounded, FileError};
//! let dir = std::env::temp_dir().join(format!("cc-files-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let path = dir.join("a.toml");
//! std::fs::write(&path, "mass = 1.0\n").unwrap();
//! assert_eq!(read_text_bounded(&path, 1024).unwrap(), "mass = 1.0\n");
//! // Too large for the limit, and a directory, are refused with their cause.
//! assert!(matches!(read_text_bounded(&path, 4), Err(FileError::TooLarge { .. })));
//! assert!(matches!(read_text_bounded(&dir, 1024), Err(FileError::NotRegular { .. })));
//! std::fs::remove_dir_all(&dir).unwrap();
//! ```

use std::io::{BufRead, Read};
use std::path::Path;

/// Why an input file was not read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum FileError {
    /// The path names something other than a regular file (a directory, FIFO, socket or
    /// device): reading it could block or never end.
    #[error("{path}: not a regular file ({kind}); only regular files are read")]
    NotRegular {
        /// The path as given.
        path: String,
        /// What it is instead.
        kind: &'static str,
    },
    /// The file is larger than the reader's limit.
    #[error("{path}: larger than the limit of {limit} bytes ({size})")]
    TooLarge {
        /// The path as given.
        path: String,
        /// The limit in bytes.
        limit: u64,
        /// The size found (at least `limit + 1` when the file grew while read).
        size: u64,
    },
    /// The text is not UTF-8.
    #[error("{path}: not UTF-8 text (invalid byte at offset {offset})")]
    NotUtf8 {
        /// The path as given.
        path: String,
        /// Offset of the first invalid byte.
        offset: usize,
    },
    /// The operating system refused (missing file, permissions, read error).
    #[error("{path}: cannot read: {message}")]
    Io {
        /// The path as given.
        path: String,
        /// The operating system's message.
        message: String,
    },
}

impl FileError {
    /// The problem without the path (for errors that name the path themselves).
    pub fn problem(&self) -> String {
        match self {
            Self::NotRegular { kind, .. } => {
                format!("not a regular file ({kind}); only regular files are read")
            }
            Self::TooLarge { limit, size, .. } => {
                format!("larger than the limit of {limit} bytes ({size})")
            }
            Self::NotUtf8 { offset, .. } => {
                format!("not UTF-8 text (invalid byte at offset {offset})")
            }
            Self::Io { message, .. } => message.clone(),
        }
    }
}

/// What a non-regular file is, for the message.
fn kind_of(meta: &std::fs::Metadata) -> &'static str {
    let t = meta.file_type();
    if t.is_dir() {
        return "a directory";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO";
        }
        if t.is_socket() {
            return "a socket";
        }
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
    }
    "not a regular file"
}

/// Reads the whole of a regular file of at most `limit` bytes.
///
/// # Errors
/// [`FileError::NotRegular`] (checked from the metadata before opening, so a FIFO does not
/// block), [`FileError::TooLarge`], [`FileError::Io`].
pub fn read_bounded(path: &Path, limit: u64) -> Result<Vec<u8>, FileError> {
    let shown = || path.display().to_string();
    let io = |e: std::io::Error| FileError::Io {
        path: shown(),
        message: e.to_string(),
    };
    // Metadata follows symbolic links, so a link to a FIFO is seen as a FIFO.
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(FileError::NotRegular {
            path: shown(),
            kind: kind_of(&meta),
        });
    }
    if meta.len() > limit {
        return Err(FileError::TooLarge {
            path: shown(),
            limit,
            size: meta.len(),
        });
    }
    let file = std::fs::File::open(path).map_err(io)?;
    // The path may have been replaced between the two looks: check what was opened.
    let opened = file.metadata().map_err(io)?;
    if !opened.is_file() {
        return Err(FileError::NotRegular {
            path: shown(),
            kind: kind_of(&opened),
        });
    }
    let mut bytes = Vec::with_capacity(usize::try_from(opened.len().min(limit)).unwrap_or(0));
    // One byte past the limit tells a file that grew (or misreports its size) from one
    // that fits.
    file.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io)?;
    let read = bytes.len() as u64;
    if read > limit {
        return Err(FileError::TooLarge {
            path: shown(),
            limit,
            size: read,
        });
    }
    Ok(bytes)
}

/// Reads a regular UTF-8 text file of at most `limit` bytes (see [`read_bounded`]).
///
/// # Errors
/// Those of [`read_bounded`], and [`FileError::NotUtf8`].
pub fn read_text_bounded(path: &Path, limit: u64) -> Result<String, FileError> {
    let bytes = read_bounded(path, limit)?;
    String::from_utf8(bytes).map_err(|e| FileError::NotUtf8 {
        path: path.display().to_string(),
        offset: e.utf8_error().valid_up_to(),
    })
}

/// Reads one line (up to and including `\n`) of at most `limit` bytes from a stream,
/// appending it to `buf` without the line end; `Ok(false)` at the end of the stream.
///
/// A stream that sends an endless line is refused at `limit` bytes instead of growing the
/// buffer until memory runs out.
///
/// # Errors
/// [`FileError::TooLarge`] for a line over `limit` bytes, [`FileError::NotUtf8`],
/// [`FileError::Io`]; `name` is the stream's name in the message.
///
/// ```
/// use control_core::files::read_line_bounded;
/// let mut input = std::io::Cursor::new("1,2,3\n4,5,6\n");
/// let mut line = String::new();
/// assert!(read_line_bounded(&mut input, &mut line, 64, "stdin")?);
/// assert_eq!(line, "1,2,3");
/// // An endless line is refused at the limit instead of filling memory.
/// let mut endless = std::io::Cursor::new("x".repeat(1000));
/// assert!(read_line_bounded(&mut endless, &mut String::new(), 100, "stdin").is_err());
/// # Ok::<(), control_core::files::FileError>(())
/// ```
pub fn read_line_bounded(
    reader: &mut impl std::io::BufRead,
    buf: &mut String,
    limit: u64,
    name: &str,
) -> Result<bool, FileError> {
    let mut bytes = Vec::new();
    reader
        .take(limit.saturating_add(1))
        .read_until(b'\n', &mut bytes)
        .map_err(|e| FileError::Io {
            path: name.to_string(),
            message: e.to_string(),
        })?;
    if bytes.is_empty() {
        return Ok(false);
    }
    let ended = bytes.last() == Some(&b'\n');
    if ended {
        bytes.pop();
        if bytes.last() == Some(&b'\r') {
            bytes.pop();
        }
    }
    if !ended && bytes.len() as u64 > limit {
        return Err(FileError::TooLarge {
            path: name.to_string(),
            limit,
            size: bytes.len() as u64,
        });
    }
    let text = core::str::from_utf8(&bytes).map_err(|e| FileError::NotUtf8 {
        path: name.to_string(),
        offset: e.valid_up_to(),
    })?;
    buf.push_str(text);
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("cc-files-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_file_at_the_limit_is_read_and_one_byte_more_refused() {
        let dir = temp("limit");
        let p = dir.join("f");
        std::fs::write(&p, b"12345").unwrap();
        assert_eq!(read_bounded(&p, 5).unwrap(), b"12345");
        assert_eq!(
            read_bounded(&p, 4),
            Err(FileError::TooLarge {
                path: p.display().to_string(),
                limit: 4,
                size: 5
            })
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn missing_files_directories_and_bad_text_are_named() {
        let dir = temp("kinds");
        assert!(matches!(
            read_bounded(&dir.join("absent"), 10),
            Err(FileError::Io { .. })
        ));
        assert!(matches!(
            read_bounded(&dir, 10),
            Err(FileError::NotRegular {
                kind: "a directory",
                ..
            })
        ));
        let p = dir.join("bin");
        std::fs::write(&p, [b'a', 0xff, b'b']).unwrap();
        assert!(matches!(
            read_text_bounded(&p, 10),
            Err(FileError::NotUtf8 { offset: 1, .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn devices_that_never_end_and_proc_files_are_bounded() {
        // /dev/zero never ends: refused from its type, nothing is read.
        assert!(matches!(
            read_bounded(Path::new("/dev/zero"), 1 << 20),
            Err(FileError::NotRegular {
                kind: "a character device",
                ..
            })
        ));
        // /proc files report a size of 0 but have content: read, and cut at the limit.
        if Path::new("/proc/self/status").exists() {
            assert!(
                !read_bounded(Path::new("/proc/self/status"), 1 << 20)
                    .unwrap()
                    .is_empty()
            );
            assert!(matches!(
                read_bounded(Path::new("/proc/self/status"), 8),
                Err(FileError::TooLarge { size: 9, .. })
            ));
        }
    }

    #[cfg(unix)]
    #[test]
    fn a_fifo_is_refused_without_blocking() {
        let dir = temp("fifo");
        let p = dir.join("pipe");
        // mkfifo through the shell (std has no mkfifo); skip where it is not available.
        let made = std::process::Command::new("mkfifo")
            .arg(&p)
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        if made {
            // With no writer, opening this FIFO for reading would block forever.
            assert!(matches!(
                read_bounded(&p, 10),
                Err(FileError::NotRegular { kind: "a FIFO", .. })
            ));
            // A symbolic link to it likewise.
            let link = dir.join("link");
            std::os::unix::fs::symlink(&p, &link).unwrap();
            assert!(matches!(
                read_bounded(&link, 10),
                Err(FileError::NotRegular { kind: "a FIFO", .. })
            ));
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_endless_line_is_refused_at_the_limit() {
        // A reader that never ends, all on one line.
        let endless = std::io::repeat(b'x');
        let mut reader = std::io::BufReader::new(endless);
        let mut buf = String::new();
        assert!(matches!(
            read_line_bounded(&mut reader, &mut buf, 1000, "stdin"),
            Err(FileError::TooLarge { size: 1001, .. })
        ));
        // Normal lines, CRLF and a last line without an end.
        let mut r = std::io::Cursor::new(b"1,2\r\n3,4\n5".to_vec());
        let mut lines = Vec::new();
        loop {
            let mut b = String::new();
            if !read_line_bounded(&mut r, &mut b, 10, "t").unwrap() {
                break;
            }
            lines.push(b);
        }
        assert_eq!(lines, ["1,2", "3,4", "5"]);
        // A line of exactly the limit plus its end is accepted.
        let mut r = std::io::Cursor::new(b"abcd\n".to_vec());
        let mut b = String::new();
        assert!(read_line_bounded(&mut r, &mut b, 4, "t").unwrap());
        assert_eq!(b, "abcd");
    }
}
