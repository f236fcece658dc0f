//! `--json`, `--csv` and `--markdown`: the output options of every command that writes a
//! document (the report of `eval` and `replay`, the table of `robustness`, the dataset of
//! `merge`), as `esd_report::OutputOptions`.

use std::path::PathBuf;

use esd_report::OutputOptions;

#[derive(clap::Args, Debug, Clone, Default)]
pub struct OutputArgs {
    /// Write the command's document as JSON: the report (metrics per frame, per clip and run,
    /// stage times, events), the robustness table or the dataset. `--report` is the same.
    #[arg(long, alias = "report", value_name = "F.json")]
    pub json: Option<PathBuf>,
    /// Write it as CSV: the per-frame metrics, the robustness means per corruption and
    /// severity, or the dataset's summaries in long form.
    #[arg(long, value_name = "F.csv")]
    pub csv: Option<PathBuf>,
    /// Write it as markdown (the summary a recording carries, the table, the dataset).
    #[arg(long, value_name = "F.md")]
    pub markdown: Option<PathBuf>,
}

impl OutputArgs {
    /// The options, each output checked writable before any work (a long run would otherwise
    /// fail only at its end).
    pub fn checked(&self) -> anyhow::Result<OutputOptions> {
        let options = OutputOptions::default()
            .with_json(self.json.clone())
            .with_csv(self.csv.clone())
            .with_markdown(self.markdown.clone());
        options.check()?;
        Ok(options)
    }
}
