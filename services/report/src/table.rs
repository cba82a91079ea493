//! A table of text cells, written as GitHub markdown and as CSV (the `csv` crate quotes cells
//! with commas, such as the paper's "(0.0, -8.0)").
//!
//! Cells are already formatted: the report decides the decimals once, so the markdown and the
//! CSV show the same figures and two runs give the same bytes.

use crate::error::ReportError;

/// A titled table: a header row and rows of the same width, plus notes printed below it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Table {
    /// Written as the markdown heading's text (not into the CSV).
    pub title: String,
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
    /// Lines printed under the markdown table (not into the CSV).
    pub notes: Vec<String>,
    /// How many leading columns are aligned left in markdown (labels); the others are figures
    /// and aligned right. 1 by default.
    pub left: usize,
}

impl Table {
    /// An empty table with `header`.
    pub fn new(title: impl Into<String>, header: impl IntoIterator<Item = impl Into<String>>) -> Self {
        Self {
            title: title.into(),
            header: header.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
            notes: Vec::new(),
            left: 1,
        }
    }

    /// Appends a row, padded with empty cells or cut to the header's width, so the table stays
    /// rectangular whatever the caller passes.
    pub fn push(&mut self, row: impl IntoIterator<Item = impl Into<String>>) {
        let mut row: Vec<String> = row.into_iter().map(Into::into).collect();
        row.resize(self.header.len(), String::new());
        self.rows.push(row);
    }

    /// The cell in `row` under the header `column`, if both exist.
    pub fn cell(&self, row: usize, column: &str) -> Option<&str> {
        let c = self.header.iter().position(|h| h == column)?;
        self.rows.get(row)?.get(c).map(String::as_str)
    }

    /// The table as GitHub markdown (no heading): a header row, the alignment row (the first
    /// `left` columns left, the others right, as figures are), the rows, then the notes as a list.
    pub fn markdown(&self) -> String {
        let mut out = String::new();
        let line = |cells: &[String]| {
            let cells: Vec<String> = cells.iter().map(|c| escape(c)).collect();
            format!("| {} |\n", cells.join(" | "))
        };
        out.push_str(&line(&self.header));
        let align: Vec<String> = (0..self.header.len())
            .map(|i| if i < self.left { ":---".to_string() } else { "---:".to_string() })
            .collect();
        out.push_str(&format!("|{}|\n", align.join("|")));
        for row in &self.rows {
            out.push_str(&line(row));
        }
        if !self.notes.is_empty() {
            out.push('\n');
            for n in &self.notes {
                out.push_str(&format!("- {}\n", escape_stars(n)));
            }
        }
        out
    }

    /// The header and rows as CSV (RFC 4180 quoting, `\n` line ends).
    pub fn csv(&self) -> Result<String, ReportError> {
        let mut w = csv::WriterBuilder::new().terminator(csv::Terminator::Any(b'\n')).from_writer(Vec::new());
        let fail = |e: csv::Error| ReportError::Table { table: self.title.clone(), message: e.to_string() };
        w.write_record(&self.header).map_err(fail)?;
        for row in &self.rows {
            w.write_record(row).map_err(fail)?;
        }
        let bytes =
            w.into_inner().map_err(|e| ReportError::Table { table: self.title.clone(), message: e.to_string() })?;
        String::from_utf8(bytes).map_err(|e| ReportError::Table { table: self.title.clone(), message: e.to_string() })
    }
}

/// A markdown cell: `|` escaped, line breaks as spaces, names' stars escaped.
fn escape(cell: &str) -> String {
    escape_stars(&cell.replace('|', "\\|").replace(['\n', '\r'], " "))
}

/// Escapes every `*` that follows a letter or digit (`A*`, `SARL*`): such a star can close an
/// emphasis, so `**Social A* wins**` would render half in italics. Markers of emphasis the
/// report itself writes never follow a letter or digit.
pub fn escape_stars(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut prev: Option<char> = None;
    for c in text.chars() {
        if c == '*' && prev.is_some_and(|p| p.is_alphanumeric()) {
            out.push('\\');
        }
        out.push(c);
        prev = Some(c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_and_csv_show_the_same_cells() {
        let mut t = Table::new("T", ["Metric", "Social A*"]);
        t.push(["Starting position x_0", "(0.0, -8.0)"]);
        t.push(["a|b"]);
        t.notes.push("a note".into());
        let md = t.markdown();
        assert_eq!(
            md,
            "| Metric | Social A\\* |\n|:---|---:|\n| Starting position x_0 | (0.0, -8.0) |\n| a\\|b |  |\n\n- a note\n"
        );
        assert_eq!(escape_stars("**Social A* and SARL*.** *x*"), "**Social A\\* and SARL\\*.** *x\\*");
        let csv = t.csv().unwrap();
        assert_eq!(csv, "Metric,Social A*\nStarting position x_0,\"(0.0, -8.0)\"\na|b,\n");
        assert_eq!(t.cell(0, "Social A*"), Some("(0.0, -8.0)"));
        assert_eq!(t.cell(0, "nope"), None);
        assert_eq!(t.cell(5, "Metric"), None);
    }

    #[test]
    fn rows_are_kept_rectangular() {
        let mut t = Table::new("T", ["a", "b"]);
        t.push(["1", "2", "3"]);
        assert_eq!(t.rows[0], vec!["1", "2"]);
    }
}
