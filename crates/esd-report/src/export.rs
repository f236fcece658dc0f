//! The output options every table command shares (`--json`, `--csv`, `--markdown`) and the one
//! trait each document implements to be written in every format.

use std::path::{Path, PathBuf};

use esd_core::atomic::AtomicFile;

use crate::{Error, Result};

/// A document written in every format: the report of a run, a dataset, a robustness table.
pub trait Export {
    fn json(&self) -> String;
    fn csv(&self) -> String;
    fn markdown(&self) -> String;
    /// The tables printed at the end of a command.
    fn terminal(&self) -> String;
}

/// Where a command writes its document (each format optional).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct OutputOptions {
    pub json: Option<PathBuf>,
    pub csv: Option<PathBuf>,
    pub markdown: Option<PathBuf>,
}

impl OutputOptions {
    pub fn with_json(mut self, path: Option<PathBuf>) -> Self {
        self.json = path;
        self
    }

    pub fn with_csv(mut self, path: Option<PathBuf>) -> Self {
        self.csv = path;
        self
    }

    pub fn with_markdown(mut self, path: Option<PathBuf>) -> Self {
        self.markdown = path;
        self
    }

    fn paths(&self) -> impl Iterator<Item = &Path> {
        [&self.json, &self.csv, &self.markdown]
            .into_iter()
            .filter_map(|p| p.as_deref())
    }

    /// Refuses, before any work, an output that cannot be written (its folder missing or
    /// read-only, the path a folder): otherwise a long run would fail only at its end.
    pub fn check(&self) -> Result<()> {
        for path in self.paths() {
            // dropped uncommitted: the temporary file is removed, nothing is left
            AtomicFile::create(path)?;
        }
        Ok(())
    }

    /// Writes each format asked for (each file whole or not at all), rendering only those.
    pub fn write(&self, doc: &dyn Export) -> Result<()> {
        type Render = fn(&dyn Export) -> String;
        let formats: [(&Option<PathBuf>, Render); 3] = [
            (&self.json, |d| d.json()),
            (&self.csv, |d| d.csv()),
            (&self.markdown, |d| d.markdown()),
        ];
        for (path, render) in formats {
            if let Some(path) = path {
                write_text(path, &render(doc))?;
            }
        }
        Ok(())
    }
}

/// Writes `text` to `path` atomically.
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    let file = AtomicFile::create(path)?;
    let mut w = file.writer()?;
    std::io::Write::write_all(&mut w, text.as_bytes()).map_err(|e| Error::io(path, e))?;
    file.commit(w)?;
    Ok(())
}
