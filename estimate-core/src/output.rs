//! Atomic file output: write to a temporary file beside the target, then rename it into place.
//!
//! DESIGN.md: "Outputs are written to a temporary file and renamed into place: a failed run leaves
//! no half file." [`write_atomic`] is the one function every writer in `estimate` goes through
//! (trajectories, covariance side files, g2o results, plots).

use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Why an atomic write failed. The target file, if it existed, is untouched in every case.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The target path has no file name (`/`, `..`, an empty path).
    #[error("cannot write `{path}`: the path has no file name")]
    NoFileName {
        /// The path as given.
        path: PathBuf,
    },
    /// Creating, writing, syncing or renaming the temporary file failed.
    #[error("cannot write `{path}` ({stage}): {source}")]
    Io {
        /// The target path.
        path: PathBuf,
        /// What was being done: "create", "write", "sync" or "rename".
        stage: &'static str,
        /// The underlying error.
        #[source]
        source: io::Error,
    },
}

/// The temporary sibling `.name.tmp-<pid>` of `path` that [`write_atomic`] writes first.
fn temp_path(path: &Path) -> Result<PathBuf, OutputError> {
    let name = path.file_name().ok_or_else(|| OutputError::NoFileName {
        path: path.to_path_buf(),
    })?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".tmp-{}", std::process::id()));
    Ok(path.with_file_name(tmp_name))
}

/// Write a file atomically: `body` writes into a temporary file `.name.tmp-<pid>` in the same
/// directory as `path` (so the rename cannot cross file systems), which is then flushed, synced to
/// disk and renamed over `path`.
///
/// If `body` or any step fails, the temporary file is removed and a file already at `path` keeps
/// its previous content: readers only ever see the old file or the complete new one.
///
/// # Errors
/// [`OutputError::NoFileName`] for a path without a file name, [`OutputError::Io`] (naming the
/// stage) when creating, writing (including an error returned by `body`), syncing or renaming fails.
///
/// # Example
/// ```
/// use std::io::Write;
/// let dir = std::env::temp_dir().join(format!("estimate-doc-{}", std::process::id()));
/// std::fs::create_dir_all(&dir).unwrap();
/// let path = dir.join("hello.txt");
/// estimate_core::write_atomic(&path, |w| writeln!(w, "hello")).unwrap();
/// assert_eq!(std::fs::read_to_string(&path).unwrap(), "hello\n");
/// # std::fs::remove_dir_all(&dir).unwrap();
/// ```
pub fn write_atomic<F>(path: impl AsRef<Path>, body: F) -> Result<(), OutputError>
where
    F: FnOnce(&mut dyn Write) -> io::Result<()>,
{
    let path = path.as_ref();
    let tmp = temp_path(path)?;
    let io_err = |stage: &'static str| {
        let path = path.to_path_buf();
        move |source: io::Error| OutputError::Io {
            path,
            stage,
            source,
        }
    };
    let file = File::create(&tmp).map_err(io_err("create"))?;
    let result = (|| {
        let mut writer = BufWriter::new(file);
        body(&mut writer).map_err(io_err("write"))?;
        writer.flush().map_err(io_err("write"))?;
        let file = writer
            .into_inner()
            .map_err(|e| io_err("write")(e.into_error()))?;
        file.sync_all().map_err(io_err("sync"))?;
        drop(file);
        fs::rename(&tmp, path).map_err(io_err("rename"))
    })();
    if result.is_err() {
        // Best effort: the temporary file may already be gone; the original error is the one
        // worth reporting.
        let _ = fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("estimate-output-{}-{}", name, std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn writes_and_replaces() {
        let dir = scratch("replace");
        let path = dir.join("a.txt");
        write_atomic(&path, |w| w.write_all(b"one")).unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "one");
        write_atomic(&path, |w| w.write_all(b"two")).unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "two");
        // Only the target is left in the directory.
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 1);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn failing_writer_leaves_previous_content_and_no_temp_file() {
        let dir = scratch("fail");
        let path = dir.join("keep.txt");
        fs::write(&path, "previous content").unwrap();
        let err = write_atomic(&path, |w| {
            w.write_all(b"half a fi")?;
            Err(io::Error::other("simulated failure"))
        })
        .unwrap_err();
        assert!(
            matches!(err, OutputError::Io { stage: "write", .. }),
            "{err}"
        );
        assert_eq!(fs::read_to_string(&path).unwrap(), "previous content");
        let names: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("keep.txt")]);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn failing_writer_creates_nothing_when_target_absent() {
        let dir = scratch("absent");
        let path = dir.join("new.txt");
        assert!(write_atomic(&path, |_| Err(io::Error::other("no"))).is_err());
        assert!(!path.exists());
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 0);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn missing_directory_is_a_create_error() {
        let dir = scratch("missing");
        let err = write_atomic(dir.join("no/such/dir/x.txt"), |w| w.write_all(b"x")).unwrap_err();
        assert!(matches!(
            err,
            OutputError::Io {
                stage: "create",
                ..
            }
        ));
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn temp_name_is_hidden_sibling() {
        let tmp = temp_path(Path::new("/a/b/out.tum")).unwrap();
        assert_eq!(
            tmp,
            PathBuf::from(format!("/a/b/.out.tum.tmp-{}", std::process::id()))
        );
        assert!(temp_path(Path::new("/")).is_err());
    }
}
