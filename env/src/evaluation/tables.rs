//! The summaries as CSV, Markdown and a terminal table of the key columns.

use serde::ser::SerializeMap;
use serde::Serialize;

use super::summary::summary_columns;
use super::DriverSummary;

/// The summaries as CSV (header [`summary_columns`]; empty cells for undefined values).
pub fn summaries_csv(rows: &[DriverSummary]) -> String {
    csv_table(&summary_columns(), rows.iter().map(DriverSummary::values))
}

/// A summary as JSON shows it: the [`DriverSummary`]'s fields, then its prediction RMSE per phase and
/// horizon under the CSV's column names (`null` where undefined), so that every column of the tables is
/// there, in the tables' order.
#[derive(Serialize)]
pub struct SummaryJson<'a> {
    #[serde(flatten)]
    summary: &'a DriverSummary,
    #[serde(flatten)]
    phases: PhaseColumns,
}

/// The per-phase RMSE entries, as a map in table order.
struct PhaseColumns(Vec<(String, f64)>);

impl Serialize for PhaseColumns {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (name, rmse) in &self.0 {
            map.serialize_entry(name, &rmse.is_finite().then_some(*rmse))?;
        }
        map.end()
    }
}

impl<'a> SummaryJson<'a> {
    /// `summary` as JSON shows it.
    pub fn of(summary: &'a DriverSummary) -> Self {
        Self { summary, phases: PhaseColumns(summary.prediction_rmse_by_phase().collect()) }
    }
}

/// `rows` as [`SummaryJson`] values (serialise them with any serde format).
pub fn summaries_json(rows: &[DriverSummary]) -> Vec<SummaryJson<'_>> {
    rows.iter().map(SummaryJson::of).collect()
}

/// The summaries as a Markdown table ("-" for undefined values).
pub fn summaries_markdown(rows: &[DriverSummary]) -> String {
    let dashed = |r: &DriverSummary| -> Vec<String> {
        r.values().into_iter().map(|v| if v.is_empty() { "-".into() } else { v }).collect()
    };
    markdown_table(&summary_columns(), rows.iter().map(dashed))
}

/// `rows` of cells under `header` as CSV lines (cells written as they are).
pub fn csv_table<H: AsRef<str>, R: AsRef<[String]>>(header: &[H], rows: impl IntoIterator<Item = R>) -> String {
    let mut out = names(header).join(",") + "\n";
    for cells in rows {
        out += &cells.as_ref().join(",");
        out.push('\n');
    }
    out
}

/// `rows` of cells under `header` as a Markdown table.
pub fn markdown_table<H: AsRef<str>, R: AsRef<[String]>>(header: &[H], rows: impl IntoIterator<Item = R>) -> String {
    let mut out = format!("| {} |\n|{}\n", names(header).join(" | "), " --- |".repeat(header.len()));
    for cells in rows {
        out += &format!("| {} |\n", cells.as_ref().join(" | "));
    }
    out
}

fn names<H: AsRef<str>>(header: &[H]) -> Vec<&str> {
    header.iter().map(AsRef::as_ref).collect()
}

/// `value` with `decimals` decimals, or "-" where it is undefined (NaN or infinite): a table's number cell.
pub fn fixed_or_dash(value: f64, decimals: usize) -> String {
    if value.is_finite() {
        format!("{value:.decimals$}")
    } else {
        "-".to_owned()
    }
}

/// The key columns of the summaries as an aligned plain-text table for a terminal (at most ~120
/// characters wide for driver names of up to 16 characters); the full table is
/// [`summaries_markdown`] / [`summaries_csv`]. Undefined values show as `-`.
pub fn summaries_terminal(rows: &[DriverSummary]) -> String {
    let number = fixed_or_dash;
    let header = [
        "driver",
        "episodes",
        "collisions",
        "off-road",
        "min ellipse",
        "min dist m",
        "speed m/s",
        "jerk",
        "p99 us",
        "rmse 1s m",
    ];
    let table: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                r.driver.clone(),
                r.episodes.to_string(),
                number(r.collision_rate, 4),
                number(r.off_road_rate, 4),
                number(r.worst_min_ellipse_value, 3),
                number(r.worst_min_distance_m, 2),
                number(r.mean_speed_m_s, 2),
                number(r.mean_abs_jerk, 3),
                number(r.p99_solve_time_us, 0),
                number(r.prediction_rmse_1s_m, 3),
            ]
        })
        .collect();
    aligned_table(&header, &table, 1, "  ")
}

/// `rows` under `header` in aligned columns for a terminal: the first `left_columns` left-aligned (names),
/// the rest right-aligned (numbers), `separator` between columns, trailing blanks trimmed.
pub fn aligned_table(header: &[&str], rows: &[Vec<String>], left_columns: usize, separator: &str) -> String {
    let widths: Vec<usize> = (0..header.len())
        .map(|c| rows.iter().map(|row| row[c].len()).chain([header[c].len()]).max().unwrap_or(0))
        .collect();
    let line = |cells: Vec<&str>| -> String {
        let padded: Vec<String> = cells
            .iter()
            .enumerate()
            .map(|(c, cell)| {
                if c < left_columns {
                    format!("{cell:<w$}", w = widths[c])
                } else {
                    format!("{cell:>w$}", w = widths[c])
                }
            })
            .collect();
        padded.join(separator).trim_end().to_owned() + "\n"
    };
    let mut out = line(header.to_vec());
    for row in rows {
        out += &line(row.iter().map(String::as_str).collect());
    }
    out
}
