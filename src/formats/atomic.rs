//! Atomic output: write beside the target under a temporary name, then rename into place.
//!
//! A crash at any moment leaves either the old target (or nothing) or the complete new one, never
//! a half-written dataset. Temporary names are `.<name>.sift-tmp-<pid>-<n>`; leftovers of a dead
//! process are removed by the next write to the same target. Replacing an existing target uses
//! `renameat2(RENAME_EXCHANGE)`, so even a replaced directory is swapped in one step.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use rustix::fs::{CWD, RenameFlags, renameat_with};

use super::Overwrite;
use crate::error::{Result, SiftError};

static COUNTER: AtomicUsize = AtomicUsize::new(0);

const TMP_MARKER: &str = ".sift-tmp-";

fn file_name(target: &Path) -> Result<String> {
    target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| SiftError::InvalidArgument(format!("{}: not a file name", target.display())))
}

fn parent(target: &Path) -> PathBuf {
    match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// A fresh temporary path beside `target`.
pub fn temp_path(target: &Path) -> Result<PathBuf> {
    let name = file_name(target)?;
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    Ok(parent(target).join(format!(".{name}{TMP_MARKER}{}-{n}", std::process::id())))
}

fn process_alive(pid: u32) -> bool {
    Path::new("/proc").join(pid.to_string()).exists()
}

/// Removes temporary siblings of `target` left by processes that no longer run.
pub fn clean_stale(target: &Path) -> Result<usize> {
    let name = file_name(target)?;
    let prefix = format!(".{name}{TMP_MARKER}");
    let dir = parent(target);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(0);
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let entry_name = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = entry_name.strip_prefix(&prefix) else {
            continue;
        };
        let pid: Option<u32> = rest.split('-').next().and_then(|p| p.parse().ok());
        if pid.is_some_and(|p| p != std::process::id() && !process_alive(p)) {
            let path = entry.path();
            let result = if path.is_dir() {
                std::fs::remove_dir_all(&path)
            } else {
                std::fs::remove_file(&path)
            };
            if result.is_ok() {
                removed += 1;
            }
        }
    }
    Ok(removed)
}

fn exists(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok()
}

fn remove_any(path: &Path) {
    // Best effort: used on the error path and for the replaced old version.
    let _ = if path.is_dir() {
        std::fs::remove_dir_all(path)
    } else {
        std::fs::remove_file(path)
    };
}

fn sync_dir(dir: &Path) -> Result<()> {
    let f = File::open(dir).map_err(|e| SiftError::io(dir, "opening", e))?;
    f.sync_all().map_err(|e| SiftError::io(dir, "syncing", e))
}

/// Moves `tmp` to `target`; with [`Overwrite::Replace`] an existing target is swapped out
/// atomically and then deleted.
fn commit(tmp: &Path, target: &Path, overwrite: Overwrite) -> Result<()> {
    let io = |e: rustix::io::Errno, action| SiftError::io(target, action, e.into());
    if exists(target) {
        if overwrite == Overwrite::Refuse {
            return Err(SiftError::Exists {
                path: target.to_path_buf(),
            });
        }
        renameat_with(CWD, tmp, CWD, target, RenameFlags::EXCHANGE)
            .map_err(|e| io(e, "replacing"))?;
        // `tmp` now holds the old version.
        remove_any(tmp);
    } else {
        renameat_with(CWD, tmp, CWD, target, RenameFlags::NOREPLACE).map_err(|e| {
            if e == rustix::io::Errno::EXIST {
                SiftError::Exists {
                    path: target.to_path_buf(),
                }
            } else {
                io(e, "renaming into place")
            }
        })?;
    }
    sync_dir(&parent(target))
}

fn prepare(target: &Path, overwrite: Overwrite) -> Result<PathBuf> {
    if overwrite == Overwrite::Refuse && exists(target) {
        return Err(SiftError::Exists {
            path: target.to_path_buf(),
        });
    }
    let dir = parent(target);
    if !dir.is_dir() {
        return Err(SiftError::NotFound { path: dir });
    }
    clean_stale(target)?;
    temp_path(target)
}

/// Below this many free bytes after a failed write, the failure is put down to a full disk.
const FULL_BELOW_BYTES: u64 = 4 << 20;

/// A write that failed on a (nearly) full file system says so: LMDB reports a full disk as an
/// I/O error, HDF5 and zip writers in their own words. The temporary is already gone, so the
/// free space measured is what the user has.
fn explain_full(target: &Path, error: SiftError) -> SiftError {
    if matches!(error, SiftError::Exists { .. } | SiftError::Cancelled) {
        return error;
    }
    let dir = parent(target);
    match rustix::fs::statvfs(&dir) {
        Ok(st) if st.f_bavail.saturating_mul(st.f_frsize) < FULL_BELOW_BYTES => SiftError::Write {
            path: target.to_path_buf(),
            message: format!(
                "no space left on the device ({} bytes free in {}): {error}",
                st.f_bavail.saturating_mul(st.f_frsize),
                dir.display()
            ),
        },
        _ => error,
    }
}

/// Creates a temporary directory, lets `fill` write into it, and renames it to `target`.
pub fn write_dir(
    target: &Path,
    overwrite: Overwrite,
    fill: impl FnOnce(&Path) -> Result<()>,
) -> Result<()> {
    let tmp = prepare(target, overwrite)?;
    std::fs::create_dir(&tmp).map_err(|e| SiftError::io(&tmp, "creating", e))?;
    let result = fill(&tmp)
        .and_then(|()| sync_dir(&tmp))
        .and_then(|()| commit(&tmp, target, overwrite));
    if result.is_err() {
        remove_any(&tmp);
    }
    result.map_err(|e| explain_full(target, e))
}

/// Lets `fill` create a file at a temporary path (for writers that open their own files, such
/// as the Rerun SDK's file sink), syncs it and renames it to `target`.
pub fn write_path(
    target: &Path,
    overwrite: Overwrite,
    fill: impl FnOnce(&Path) -> Result<()>,
) -> Result<()> {
    let tmp = prepare(target, overwrite)?;
    let result = fill(&tmp)
        .and_then(|()| {
            File::open(&tmp)
                .and_then(|f| f.sync_all())
                .map_err(|e| SiftError::io(&tmp, "syncing", e))
        })
        .and_then(|()| commit(&tmp, target, overwrite));
    if result.is_err() {
        remove_any(&tmp);
    }
    result.map_err(|e| explain_full(target, e))
}

/// Creates a temporary file, lets `fill` write it, syncs it and renames it to `target`.
pub fn write_file(
    target: &Path,
    overwrite: Overwrite,
    fill: impl FnOnce(&mut File) -> Result<()>,
) -> Result<()> {
    let tmp = prepare(target, overwrite)?;
    let result = (|| {
        let mut file = File::create_new(&tmp).map_err(|e| SiftError::io(&tmp, "creating", e))?;
        fill(&mut file)?;
        file.sync_all()
            .map_err(|e| SiftError::io(&tmp, "syncing", e))?;
        drop(file);
        commit(&tmp, target, overwrite)
    })();
    if result.is_err() {
        remove_any(&tmp);
    }
    result.map_err(|e| explain_full(target, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.zarr");
        let err = write_dir(&target, Overwrite::Refuse, |tmp| {
            std::fs::write(tmp.join("partial"), b"x").unwrap();
            Err(SiftError::Cancelled)
        });
        assert!(matches!(err, Err(SiftError::Cancelled)));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn refuse_and_replace() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("a.txt");
        write_file(&target, Overwrite::Refuse, |f| {
            use std::io::Write;
            f.write_all(b"one").map_err(|e| SiftError::io("a", "w", e))
        })
        .unwrap();
        let again = write_file(&target, Overwrite::Refuse, |_| Ok(()));
        assert!(matches!(again, Err(SiftError::Exists { .. })));
        assert_eq!(std::fs::read(&target).unwrap(), b"one");
        write_file(&target, Overwrite::Replace, |f| {
            use std::io::Write;
            f.write_all(b"two").map_err(|e| SiftError::io("a", "w", e))
        })
        .unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn replace_a_directory() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("d");
        std::fs::create_dir(&target).unwrap();
        std::fs::write(target.join("old"), b"o").unwrap();
        write_dir(&target, Overwrite::Replace, |tmp| {
            std::fs::write(tmp.join("new"), b"n").map_err(|e| SiftError::io(tmp, "w", e))
        })
        .unwrap();
        assert!(target.join("new").exists() && !target.join("old").exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn stale_temporaries_of_dead_processes_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("x.zarr");
        // PID 2^22 + 1 is above Linux's pid_max default, so no process has it.
        let stale = dir.path().join(format!(".x.zarr{TMP_MARKER}4194305-0"));
        std::fs::create_dir(&stale).unwrap();
        assert_eq!(clean_stale(&target).unwrap(), 1);
        assert!(!stale.exists());
    }
}
