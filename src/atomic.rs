//! Every file gyroscan writes appears whole or not at all: it is written to a temporary file
//! beside its path (`.NAME.tmpPID`), flushed, fsynced and renamed onto the path. Several files
//! that belong together ([`Staged`]: a CSV and its manifest, the heatmaps) are renamed one after
//! the other, and if one rename fails the files already replaced are put back. On every failure
//! path the temporary files are removed; nothing is created before the work is done, so an
//! interrupted or refused run leaves no stray file.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::Error;

/// Whether two paths name the same existing file.
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// The temporary file beside `path` that becomes `path`; its name keeps the extension last
/// (`.map.png.tmp123.png`) for writers that pick the format from it (plotters).
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = path.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp{}{ext}", std::process::id()))
}

fn io_error(path: &Path, source: std::io::Error) -> Error {
    Error::Io { what: "cannot write", path: path.to_path_buf(), source }
}

/// Check, before any work, that `path` can be written: a directory that exists and takes a
/// new file, and `path` not a directory. Leaves nothing behind.
pub fn check_writable(path: &Path) -> Result<(), Error> {
    let refuse =
        |why: String| Error::Usage(format!("cannot write output {}: {why}", path.display()));
    if path.is_dir() {
        return Err(refuse("it is a directory".into()));
    }
    let probe = temp_path(path);
    File::create(&probe).map_err(|e| refuse(e.to_string()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Files written to their temporary paths and not yet renamed into place; dropped without
/// [`Staged::commit`], they are removed.
#[derive(Default)]
pub struct Staged {
    /// (final path, temporary path), in the order they were staged.
    files: Vec<(PathBuf, PathBuf)>,
}

impl Staged {
    pub fn new() -> Staged {
        Staged::default()
    }

    /// Write `path`'s contents to its temporary file with `write` (buffered), then flush and
    /// fsync it.
    pub fn write(
        &mut self,
        path: &Path,
        write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
    ) -> Result<(), Error> {
        let tmp = temp_path(path);
        self.files.push((path.to_path_buf(), tmp.clone()));
        let file = File::create(&tmp).map_err(|e| io_error(path, e))?;
        let mut w = BufWriter::new(file);
        write(&mut w).and_then(|_| w.flush()).map_err(|e| io_error(&tmp, e))?;
        w.get_ref().sync_all().map_err(|e| io_error(&tmp, e))
    }

    /// Stage `path` from a file a writer made at the temporary path itself (see
    /// [`Staged::temp_for`]).
    pub fn adopt(&mut self, path: &Path) {
        self.files.push((path.to_path_buf(), temp_path(path)));
    }

    /// The temporary path of `path`, for writers that create their file themselves; staged
    /// by [`Staged::adopt`] before they start, so that it is removed if they fail.
    pub fn temp_for(&mut self, path: &Path) -> PathBuf {
        self.adopt(path);
        temp_path(path)
    }

    /// Rename every staged file into place, in order. If a rename fails, the files already
    /// renamed are put back as they were (the old file, or none) and the error is returned.
    pub fn commit(mut self) -> Result<(), Error> {
        let files = std::mem::take(&mut self.files);
        // (final path, the old file moved aside, if there was one)
        let mut done: Vec<(PathBuf, Option<PathBuf>)> = Vec::new();
        let mut failure = None;
        for (k, (path, tmp)) in files.iter().enumerate() {
            let backup = path.with_file_name(format!(
                ".{}.old{}",
                path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
                std::process::id()
            ));
            let aside = match path.is_file() {
                true => match std::fs::rename(path, &backup) {
                    Ok(()) => Some(backup),
                    Err(e) => {
                        failure = Some((k, io_error(path, e)));
                        break;
                    }
                },
                false => None,
            };
            if let Err(e) = std::fs::rename(tmp, path) {
                if let Some(b) = &aside {
                    let _ = std::fs::rename(b, path);
                }
                failure = Some((k, io_error(path, e)));
                break;
            }
            done.push((path.clone(), aside));
        }
        match failure {
            None => {
                for (_, aside) in done {
                    if let Some(b) = aside {
                        let _ = std::fs::remove_file(b);
                    }
                }
                Ok(())
            }
            Some((k, e)) => {
                for (path, aside) in done.into_iter().rev() {
                    match aside {
                        Some(b) => {
                            let _ = std::fs::rename(b, &path);
                        }
                        None => {
                            let _ = std::fs::remove_file(&path);
                        }
                    }
                }
                for (_, tmp) in &files[k..] {
                    let _ = std::fs::remove_file(tmp);
                }
                Err(e)
            }
        }
    }
}

impl Drop for Staged {
    /// Remove the temporary files of a write that did not commit.
    fn drop(&mut self) {
        for (_, tmp) in &self.files {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

/// Write one file atomically (see the module docs).
pub fn write_file(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), Error> {
    let mut staged = Staged::new();
    staged.write(path, write)?;
    staged.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_failed_write_leaves_the_old_file_and_nothing_else() {
        let d = tempfile::tempdir().unwrap();
        let a = d.path().join("a.csv");
        std::fs::write(&a, "old").unwrap();
        let r = write_file(&a, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("disk full"))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "old");
        assert_eq!(names(d.path()), ["a.csv"]);
        write_file(&a, |w| w.write_all(b"new")).unwrap();
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "new");
        assert_eq!(names(d.path()), ["a.csv"]);
    }

    /// The second of two renames fails (its directory is gone): the first file is put back as
    /// it was, and no temporary or backup file is left.
    #[test]
    fn a_failed_rename_puts_back_the_files_already_replaced() {
        let d = tempfile::tempdir().unwrap();
        let (a, sub) = (d.path().join("a.csv"), d.path().join("sub"));
        std::fs::create_dir(&sub).unwrap();
        std::fs::write(&a, "old").unwrap();
        let b = sub.join("a.json");
        let mut s = Staged::new();
        s.write(&a, |w| w.write_all(b"new csv")).unwrap();
        s.write(&b, |w| w.write_all(b"new json")).unwrap();
        std::fs::remove_dir_all(&sub).unwrap();
        assert!(s.commit().is_err());
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "old");
        assert_eq!(names(d.path()), ["a.csv"]);

        // A new file that did not exist before is removed again.
        let c = d.path().join("c.csv");
        std::fs::create_dir(&sub).unwrap();
        let mut s = Staged::new();
        s.write(&c, |w| w.write_all(b"c")).unwrap();
        s.write(&b, |w| w.write_all(b"b")).unwrap();
        std::fs::remove_dir_all(&sub).unwrap();
        assert!(s.commit().is_err());
        assert_eq!(names(d.path()), ["a.csv"]);
    }

    #[test]
    fn checking_a_path_creates_nothing() {
        let d = tempfile::tempdir().unwrap();
        check_writable(&d.path().join("x.csv")).unwrap();
        assert!(check_writable(d.path()).is_err());
        assert!(check_writable(&d.path().join("no/such/dir/x.csv")).is_err());
        assert!(names(d.path()).is_empty());
    }
}
