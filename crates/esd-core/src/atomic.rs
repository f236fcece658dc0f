//! Output files that appear only when complete: written to a temporary file beside the target,
//! renamed into place on `commit`, removed if dropped uncommitted.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// A file being written to `target` through a temporary sibling.
pub struct AtomicFile {
    target: PathBuf,
    temp: tempfile::NamedTempFile,
}

impl AtomicFile {
    /// Creates the temporary file; fails (as an invalid argument) when the target's folder is not
    /// writable or the target is a folder.
    pub fn create(target: impl AsRef<Path>) -> Result<AtomicFile> {
        let target = target.as_ref().to_path_buf();
        if target.is_dir() {
            return Err(Error::InvalidArgument(format!(
                "{} is a folder, not an output file",
                target.display()
            )));
        }
        let dir = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let name = target
            .file_name()
            .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
        let temp = tempfile::Builder::new()
            .prefix(&format!(".{name}."))
            .suffix(".partial")
            .tempfile_in(&dir)
            .map_err(|e| {
                Error::InvalidArgument(format!("cannot write {}: {e}", target.display()))
            })?;
        Ok(AtomicFile { target, temp })
    }

    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The temporary file, for writers that open the path themselves (Rerun's file sink).
    pub fn temp_path(&self) -> &Path {
        self.temp.path()
    }

    /// A buffered writer over the temporary file.
    pub fn writer(&self) -> Result<BufWriter<File>> {
        let file = self
            .temp
            .as_file()
            .try_clone()
            .map_err(|e| Error::io(self.temp.path(), e))?;
        Ok(BufWriter::with_capacity(1 << 20, file))
    }

    /// Flushes `writer` and renames the temporary file onto the target.
    pub fn commit(self, mut writer: impl Write + Seek) -> Result<PathBuf> {
        writer
            .flush()
            .and_then(|_| writer.seek(SeekFrom::End(0)).map(|_| ()))
            .map_err(|e| Error::io(self.temp.path(), e))?;
        drop(writer);
        self.persist()
    }

    /// Syncs the temporary file (written through [`AtomicFile::temp_path`] or a writer that was
    /// flushed) and renames it onto the target.
    pub fn persist(self) -> Result<PathBuf> {
        let file = self.temp.as_file();
        file.sync_all()
            .map_err(|e| Error::io(self.temp.path(), e))?;
        // Temporary files are created private (0600); the output is an ordinary file.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            file.set_permissions(std::fs::Permissions::from_mode(0o644))
                .map_err(|e| Error::io(self.temp.path(), e))?;
        }
        self.temp
            .persist(&self.target)
            .map_err(|e| Error::io(&self.target, e.error))?;
        Ok(self.target)
    }
}
