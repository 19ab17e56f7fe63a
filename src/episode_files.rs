//! An episode's files: `steps.csv` and `summary.json`, and the atomic write every result
//! file goes through.
//!
//! Every file is written to a temporary sibling and renamed into place, so a failure
//! half-way never leaves a truncated file where a complete one was.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::episode::EpisodeResult;

/// An I/O error naming the file.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {message}")]
pub struct WriteError {
    pub path: PathBuf,
    pub message: String,
}

/// Writes `bytes` to `path` atomically (temporary file + rename).
///
/// The temporary file's name is unique to this process and call
/// (`NAME.gpomcp-PID-N.tmp`), so two processes writing the same path can never pair one's
/// bytes with the other's rename, and it is removed when any step fails (a full disk
/// leaves nothing behind).
///
/// Only a missing path or a regular file is replaced: the rename would turn a device
/// (`/dev/full`, `/dev/null`), a FIFO, a socket or a directory into a regular file, so
/// those are refused before anything is written. A symbolic link to a regular file is
/// followed (the file it names is replaced, the link stays), as a user who points `--out`
/// at a link expects; a link to anything else, or to nothing, is refused.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let err = |e: &dyn std::fmt::Display| WriteError {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let target = destination(path).map_err(|m| err(&m))?;
    if let Some(dir) = target.parent() {
        std::fs::create_dir_all(dir).map_err(|e| err(&e))?;
    }
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = target.with_file_name(format!(
        "{name}.gpomcp-{}-{}.tmp",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let written = (|| {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        Ok(())
    })()
    .map_err(|e: std::io::Error| e.to_string())
    // Checked again just before the rename: the path may have changed while writing (a
    // link re-pointed elsewhere is refused too, not renamed over its old target).
    .and_then(|()| match destination(path)? {
        now if now == target => Ok(()),
        now => Err(format!(
            "it changed while being written (it now leads to {}); nothing was replaced",
            now.display()
        )),
    })
    .and_then(|()| std::fs::rename(&tmp, &target).map_err(|e| e.to_string()));
    written.map_err(|m| {
        let _ = std::fs::remove_file(&tmp);
        err(&m)
    })
}

/// The path [`write_atomic`] renames its bytes onto for `path`: `path` itself when it is
/// missing or a regular file, the file a symbolic link names when that is a regular file;
/// anything else is an error saying what the path is.
fn destination(path: &Path) -> Result<PathBuf, String> {
    let refuse = |what: String| {
        format!(
            "it is {what}, not a regular file: gpomcp writes a temporary file and renames it \
             into place, which would replace it; give the path of a regular file"
        )
    };
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(path.to_path_buf()),
        Err(e) => Err(e.to_string()),
        Ok(m) if m.file_type().is_file() => Ok(path.to_path_buf()),
        Ok(m) if m.file_type().is_symlink() => match std::fs::metadata(path) {
            Ok(t) if t.is_file() => std::fs::canonicalize(path).map_err(|e| e.to_string()),
            Ok(t) => Err(refuse(format!(
                "a symbolic link to {}",
                kind(t.file_type())
            ))),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(
                "it is a symbolic link to a missing file: only a link to an existing regular \
                 file is followed"
                    .into(),
            ),
            Err(e) => Err(e.to_string()),
        },
        Ok(m) => Err(refuse(kind(m.file_type()).to_string())),
    }
}

/// What a file type is, in words ("a character device").
fn kind(t: std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
        if t.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    if t.is_dir() {
        "a directory"
    } else if t.is_file() {
        "a regular file"
    } else {
        "a special file"
    }
}

/// The per-step table as CSV text.
pub fn steps_csv(result: &EpisodeResult) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in &result.records {
        w.serialize(r).expect("records serialise to CSV");
    }
    w.into_inner().expect("an in-memory CSV writer flushes")
}

/// Writes `DIR/steps.csv` and `DIR/summary.json`.
pub fn write_episode(dir: &Path, result: &EpisodeResult) -> Result<(), WriteError> {
    write_atomic(&dir.join("steps.csv"), &steps_csv(result))?;
    let json = serde_json::to_vec_pretty(&result.summary).expect("summaries serialise");
    write_atomic(&dir.join("summary.json"), &json)
}
