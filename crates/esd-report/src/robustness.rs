//! The robustness table's documents (`robustness --json/--csv/--markdown` and its terminal
//! tables): rows of the paper's metrics, columns of the corruptions in the paper's order (the
//! layout of its Table I), and each corruption's values by severity.

use std::fmt::Write as _;

use esd_core::metrics::{Metric, paper_metrics};
use esd_pipeline::robustness::{Cell, RobustnessTable};

use crate::export::Export;
use crate::table::TableModel;

/// A value of the table: no decimal from 100 up, two below, `-` for none.
fn value(v: Option<f64>) -> String {
    match v {
        Some(v) if v.abs() >= 100.0 => format!("{v:.0}"),
        Some(v) => format!("{v:.2}"),
        None => "-".into(),
    }
}

/// The group of each column (blank but for the corruptions) and the table: rows the paper's
/// metrics, columns clean, each corruption (grouped) and the mean, values averaged over
/// severities.
fn means_over_severities(t: &RobustnessTable) -> (Vec<String>, TableModel) {
    let rows = t.ordered();
    let groups: Vec<String> = ["", ""]
        .into_iter()
        .map(str::to_string)
        .chain(rows.iter().map(|r| r.group.name().to_string()))
        .chain(std::iter::once(String::new()))
        .collect();
    let mut table = TableModel::new(
        ["metric".to_string(), "clean".to_string()]
            .into_iter()
            .chain(rows.iter().map(|r| r.corruption.name().to_string()))
            .chain(std::iter::once("mean".to_string())),
    );
    for m in paper_metrics() {
        table.push(
            [
                m.name().to_string(),
                value(t.clean.metrics.get(m).and_then(|s| s.mean)),
            ]
            .into_iter()
            .chain(
                rows.iter()
                    .map(|r| value(r.mean_over_severities.get(m).copied())),
            )
            .chain(std::iter::once(value(t.mean.get(m).copied()))),
        );
    }
    (groups, table)
}

/// The per-severity means of `metric` of each corruption, and their mean.
fn by_severity(t: &RobustnessTable, metric: Metric) -> TableModel {
    let severities: Vec<u8> = t.corruptions.first().map_or_else(Vec::new, |r| {
        r.per_severity.iter().map(|c| c.severity).collect()
    });
    let mut table = TableModel::new(
        std::iter::once(format!("{} by severity", metric.name()))
            .chain(severities.iter().map(|s| s.to_string()))
            .chain(std::iter::once("mean".to_string())),
    );
    for r in t.ordered() {
        table.push(
            std::iter::once(r.corruption.name().to_string())
                .chain(
                    r.per_severity
                        .iter()
                        .map(|c| value(c.metrics.get(&metric).and_then(|s| s.mean))),
                )
                .chain(std::iter::once(value(
                    r.mean_over_severities.get(&metric).copied(),
                ))),
        );
    }
    table
}

/// The metrics shown by severity.
const BY_SEVERITY: [Metric; 2] = [Metric::Mae, Metric::Ade128];

pub fn terminal(t: &RobustnessTable) -> String {
    let (groups, mut table) = means_over_severities(t);
    for (h, g) in table.header.iter_mut().zip(&groups) {
        if !g.is_empty() {
            *h = format!("{g}\n{h}");
        }
    }
    let mut out = format!(
        "Robustness ({} annotated frames, seed {}): mean over severities per corruption\n{}\n",
        t.frames,
        t.seed,
        table.terminal()
    );
    for metric in BY_SEVERITY {
        let _ = writeln!(out, "{}", by_severity(t, metric).terminal());
    }
    out
}

pub fn markdown(t: &RobustnessTable) -> String {
    let (groups, table) = means_over_severities(t);
    // the groups as the header row, the corruptions' names as the first row under it
    let mut grouped = TableModel::new(groups);
    grouped.rows.push(table.header);
    grouped.rows.extend(table.rows);
    let mut md = format!(
        "# Robustness ({} annotated frames, seed {})\n\nMean over severities per corruption \
         (the layout of the paper's Table I).\n\n{}\n",
        t.frames,
        t.seed,
        grouped.markdown()
    );
    for metric in BY_SEVERITY {
        let _ = writeln!(md, "\n{}", by_severity(t, metric).markdown());
    }
    md
}

/// One row per corruption and severity (clean as severity 0), every paper metric's mean.
pub fn csv(t: &RobustnessTable) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header = vec!["corruption", "group", "severity", "frames"];
    header.extend(paper_metrics().iter().map(|m| m.name()));
    w.write_record(&header).expect("in memory");
    let mut write = |name: &str, group: &str, cell: &Cell| {
        let mut row = vec![
            name.to_string(),
            group.to_string(),
            cell.severity.to_string(),
            cell.frames.to_string(),
        ];
        row.extend(paper_metrics().iter().map(|m| {
            cell.metrics
                .get(m)
                .and_then(|s| s.mean)
                .map_or(String::new(), |v| v.to_string())
        }));
        w.write_record(&row).expect("in memory");
    };
    write("clean", "", &t.clean);
    for r in t.ordered() {
        for cell in &r.per_severity {
            write(r.corruption.name(), r.group.name(), cell);
        }
    }
    String::from_utf8(w.into_inner().expect("in memory")).expect("UTF-8")
}

impl Export for RobustnessTable {
    fn json(&self) -> String {
        self.to_json()
    }

    fn csv(&self) -> String {
        csv(self)
    }

    fn markdown(&self) -> String {
        markdown(self)
    }

    fn terminal(&self) -> String {
        terminal(self)
    }
}
