//! The one table model of every report: a header and rows of cells, rendered to the terminal
//! and to markdown by comfy-table, and the number format every table shares.

use comfy_table::Table;
use comfy_table::presets::{ASCII_MARKDOWN, UTF8_FULL_CONDENSED};

/// A table's cells: what every terminal and markdown table of the reports is built as.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TableModel {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl TableModel {
    pub fn new(header: impl IntoIterator<Item = impl Into<String>>) -> TableModel {
        TableModel {
            header: header.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
        }
    }

    pub fn push(&mut self, row: impl IntoIterator<Item = impl Into<String>>) {
        self.rows.push(row.into_iter().map(Into::into).collect());
    }

    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    fn render(&self, preset: &str, cell: impl Fn(&str) -> String) -> String {
        let mut t = Table::new();
        t.load_preset(preset);
        t.set_header(self.header.iter().map(|c| cell(c)));
        for row in &self.rows {
            t.add_row(row.iter().map(|c| cell(c)));
        }
        t.to_string()
    }

    /// With box-drawing lines, for the terminal.
    pub fn terminal(&self) -> String {
        self.render(UTF8_FULL_CONDENSED, str::to_string)
    }

    /// As a GitHub-flavoured markdown table (a `|` in a cell escaped, a line break a space).
    pub fn markdown(&self) -> String {
        self.render(ASCII_MARKDOWN, |c| c.replace('|', "\\|").replace('\n', " "))
    }
}

/// A value in a table: one decimal from 100 up, two below, `-` for none.
pub fn fmt(v: Option<f64>) -> String {
    match v {
        Some(v) if v.abs() >= 100.0 => format!("{v:.1}"),
        Some(v) => format!("{v:.2}"),
        None => "-".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_has_the_cells_and_a_separator_row() {
        // Catches: a markdown table without its separator row (not a table to a renderer), or
        // a `|` inside a cell splitting it.
        let mut t = TableModel::new(["clip", "ADE (128)"]);
        t.push(["a|b", "1.25"]);
        let md = t.markdown();
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(lines.len(), 3, "{md}");
        let cells = |l: &str| -> Vec<String> {
            l.trim()
                .trim_matches('|')
                .split(" | ")
                .map(|c| c.trim().to_string())
                .collect()
        };
        assert_eq!(cells(lines[0]), ["clip", "ADE (128)"]);
        assert!(lines[1].chars().all(|c| "|-: ".contains(c)), "{md}");
        assert_eq!(cells(lines[2]), ["a\\|b", "1.25"]);
    }
}
