//! A table of summaries and its rendering (Markdown, CSV): how a column's values are shown.

use super::stats::Summary;
use std::fmt::Write as _;

/// How a column's values are shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// A rate in [0, 1], shown in percent with one decimal.
    Success,
    /// A return, one decimal.
    Return,
    /// A count or other quantity, one decimal.
    Count,
    /// A label error (action distance), three decimals.
    Error,
    /// A share in [0, 1] (precision, recall, expert share), in percent with one decimal.
    Share,
    /// A paired difference of success rates, in percentage points with a sign.
    Points,
    /// A ratio (admitted / raw label error), two decimals.
    Ratio,
}

impl Metric {
    /// Formats a value of this metric (success in percent).
    pub fn format(self, v: f64) -> String {
        let v = v + 0.0; // −0.0 prints as 0.0
        match self {
            Metric::Success | Metric::Share => format!("{:.1}", 100.0 * v + 0.0),
            Metric::Points => format!("{:+.1}", (1000.0 * v).round() / 10.0 + 0.0),
            Metric::Return | Metric::Count => format!("{v:.1}"),
            Metric::Error => format!("{v:.3}"),
            Metric::Ratio => format!("{v:.2}"),
        }
    }

    fn unit(self) -> &'static str {
        match self {
            Metric::Success | Metric::Share => "%",
            Metric::Points => " pts",
            _ => "",
        }
    }

    fn scale(self) -> f64 {
        match self {
            Metric::Success | Metric::Share | Metric::Points => 100.0,
            _ => 1.0,
        }
    }
}

/// Formats a summary as `mean [lo, hi] (n=..)`; a published value ([`Summary::published`], n = 0)
/// as its value alone.
pub fn format_cell(s: &Summary, metric: Metric) -> String {
    if s.n == 0 {
        return format!("{}{}", metric.format(s.mean), metric.unit());
    }
    format!(
        "{}{} [{}, {}] (n={})",
        metric.format(s.mean),
        metric.unit(),
        metric.format(s.lo),
        metric.format(s.hi),
        s.n
    )
}

/// One column of a table.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    /// Header text.
    pub name: String,
    /// CSV key (snake case); the CSV has `<key>_mean`, `<key>_lo`, `<key>_hi`, `<key>_n`.
    pub key: String,
    /// How values are shown.
    pub metric: Metric,
}

/// A table of summaries.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// File stem of the CSV (`<id>.csv`).
    pub id: String,
    /// Title shown above the markdown table.
    pub title: String,
    /// Notes shown below it.
    pub notes: Vec<String>,
    /// Header of the row-label column.
    pub row_header: String,
    /// Row labels.
    pub rows: Vec<String>,
    /// Columns.
    pub columns: Vec<Column>,
    /// `cells[row][column]`; `None` where no run exists.
    pub cells: Vec<Vec<Option<Summary>>>,
}

impl Table {
    /// Removes the paper's published values (rows whose cells are all published, and the columns
    /// that hold only published values), for a smoke run's report.
    pub fn drop_published(&mut self) {
        let published = |c: &Option<Summary>| c.as_ref().is_some_and(|s| s.n == 0);
        let keep_rows: Vec<bool> = self
            .cells
            .iter()
            .map(|row| {
                !(row.iter().any(published) && row.iter().all(|c| c.is_none() || published(c)))
            })
            .collect();
        let keep_cols: Vec<bool> = (0..self.columns.len())
            .map(|j| {
                let col: Vec<&Option<Summary>> =
                    self.cells.iter().filter_map(|r| r.get(j)).collect();
                !(col.iter().any(|c| published(c))
                    && col.iter().all(|c| c.is_none() || published(c)))
            })
            .collect();
        let mut i = 0;
        self.rows.retain(|_| {
            i += 1;
            keep_rows[i - 1]
        });
        let mut i = 0;
        self.cells.retain(|_| {
            i += 1;
            keep_rows[i - 1]
        });
        for row in &mut self.cells {
            let mut j = 0;
            row.retain(|_| {
                j += 1;
                keep_cols[j - 1]
            });
        }
        let mut j = 0;
        self.columns.retain(|_| {
            j += 1;
            keep_cols[j - 1]
        });
        self.notes
            .push("Smoke run: the paper's published values are held back.".into());
    }
}

impl Table {
    /// The table in GitHub markdown.
    pub fn to_markdown(&self) -> String {
        let mut s = format!("#### {}\n\n| {} |", self.title, self.row_header);
        for c in &self.columns {
            let _ = write!(s, " {} |", c.name);
        }
        s.push_str("\n|---|");
        for _ in &self.columns {
            s.push_str("---|");
        }
        s.push('\n');
        for (label, row) in self.rows.iter().zip(&self.cells) {
            let _ = write!(s, "| {label} |");
            for (c, cell) in self.columns.iter().zip(row) {
                match cell {
                    Some(v) => {
                        let _ = write!(s, " {} |", format_cell(v, c.metric));
                    }
                    None => s.push_str(" — |"),
                }
            }
            s.push('\n');
        }
        for n in &self.notes {
            let _ = write!(s, "\n{n}\n");
        }
        s
    }

    /// The table as CSV (success in percent; empty fields where no run exists).
    pub fn to_csv(&self) -> String {
        let mut s = csv_field(&self.row_header);
        for c in &self.columns {
            let _ = write!(s, ",{0}_mean,{0}_lo,{0}_hi,{0}_n", c.key);
        }
        s.push('\n');
        for (label, row) in self.rows.iter().zip(&self.cells) {
            s.push_str(&csv_field(label));
            for (c, cell) in self.columns.iter().zip(row) {
                match cell {
                    Some(v) => {
                        let k = c.metric.scale();
                        let _ = write!(s, ",{},{},{},{}", k * v.mean, k * v.lo, k * v.hi, v.n);
                    }
                    None => s.push_str(",,,,0"),
                }
            }
            s.push('\n');
        }
        s
    }
}

impl Table {
    /// The table in long format, one line per cell: `table,row,column,mean,lo,hi,n` (success in
    /// percent; published values have n = 0 and no interval of their own; empty cells are left out).
    pub fn to_long_csv(&self) -> String {
        let mut s = String::from("table,row,column,mean,lo,hi,n\n");
        for (label, row) in self.rows.iter().zip(&self.cells) {
            for (c, cell) in self.columns.iter().zip(row) {
                if let Some(v) = cell {
                    let k = c.metric.scale();
                    let _ = writeln!(
                        s,
                        "{},{},{},{},{},{},{}",
                        csv_field(&self.id),
                        csv_field(label),
                        csv_field(&c.key),
                        k * v.mean,
                        k * v.lo,
                        k * v.hi,
                        v.n
                    );
                }
            }
        }
        s
    }
}

/// Quotes a CSV field when it holds a comma, quote or newline.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}
