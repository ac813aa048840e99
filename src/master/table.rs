//! CSV in and out: the input table (a time column and one column per FMU input, zero-order
//! hold) and the atomically written result table.

use anyhow::{bail, Context, Result};
use std::path::Path;

/// An input table: `time` (s) first, then one column per input variable, rows in
/// non-decreasing time. Blank lines and lines starting with `#` are ignored.
#[derive(Clone, Debug, PartialEq)]
pub struct InputTable {
    /// Column names after `time`.
    pub columns: Vec<String>,
    /// (time, values) per row.
    pub rows: Vec<(f64, Vec<f64>)>,
}

impl InputTable {
    /// Parses CSV text; `what` names the source in errors.
    pub fn parse(text: &str, what: &str) -> Result<InputTable> {
        // a UTF-8 byte-order mark (spreadsheets write one) is no part of the first name
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let Some((_, header)) = lines.next() else {
            bail!("{what}: empty CSV (expected a header `time,...`)");
        };
        let names = split_header(header).map_err(|e| anyhow::anyhow!("{what}: header: {e}"))?;
        if names.first().map(String::as_str) != Some("time") {
            bail!(
                "{what}: the first column must be `time` (s), found `{}`",
                names[0]
            );
        }
        let columns = names[1..].to_vec();
        if let Some(empty) = columns.iter().position(String::is_empty) {
            bail!("{what}: column {} has an empty name", empty + 2);
        }
        let mut rows: Vec<(f64, Vec<f64>)> = Vec::new();
        for (line_no, line) in lines {
            let cells: Vec<&str> = line.split(',').map(str::trim).collect();
            if cells.len() != names.len() {
                bail!(
                    "{what} line {line_no}: {} cells, the header has {}",
                    cells.len(),
                    names.len()
                );
            }
            let mut values = Vec::with_capacity(cells.len());
            for (cell, name) in cells.iter().zip(&names) {
                let v: f64 = cell.parse().with_context(|| {
                    format!("{what} line {line_no}, column `{name}`: `{cell}` is not a number")
                })?;
                if !v.is_finite() {
                    bail!("{what} line {line_no}, column `{name}`: {v} is not finite");
                }
                values.push(v);
            }
            let t = values.remove(0);
            if let Some((prev, _)) = rows.last() {
                if t < *prev {
                    bail!(
                        "{what} line {line_no}: time {t} s is before the previous row's {prev} s"
                    );
                }
            }
            rows.push((t, values));
        }
        if rows.is_empty() {
            bail!("{what}: no data rows");
        }
        Ok(InputTable { columns, rows })
    }

    /// Reads and parses a CSV file.
    pub fn read(path: &Path) -> Result<InputTable> {
        let text = crate::scene::read_text_file(path)
            .map_err(|e| anyhow::anyhow!("reading input CSV {e}"))?;
        InputTable::parse(&text, &path.display().to_string())
    }

    /// The latest row with time ≤ `t + tol` (zero-order hold); `None` before the first row.
    pub fn row_at(&self, t: f64, tol: f64) -> Option<&[f64]> {
        let n = self.rows.partition_point(|(rt, _)| *rt <= t + tol);
        n.checked_sub(1).map(|i| self.rows[i].1.as_slice())
    }
}

/// Writes `header` and `rows` as CSV to `path` atomically ([`crate::vtk::write_atomic_with`]:
/// a temporary file of its own beside `path`, flushed, then renamed over it; a reader sees the
/// old file or the whole new one). Numbers are written with Rust's shortest round-trip
/// formatting; a header name holding a comma, a quote or a line break (FMI structured names
/// such as `x[1,2]`) is quoted as RFC 4180 has it, so the columns stay aligned.
pub fn write_csv_atomic(path: &Path, header: &[String], rows: &[Vec<f64>]) -> Result<()> {
    let quoted: Vec<String> = header.iter().map(|h| csv_field(h)).collect();
    crate::vtk::write_atomic_with(path, |w| {
        writeln!(w, "{}", quoted.join(","))?;
        for row in rows {
            let cells: Vec<String> = row.iter().map(|v| format!("{v:e}")).collect();
            writeln!(w, "{}", cells.join(","))?;
        }
        Ok(())
    })
    .with_context(|| format!("writing output CSV {}", path.display()))
}

/// The fields of a CSV header line, trimmed, with RFC 4180 quoted fields (`"x[1,2]"`, a quote
/// doubled inside) unquoted, as [`write_csv_atomic`] writes them.
fn split_header(line: &str) -> std::result::Result<Vec<String>, String> {
    let mut fields = Vec::new();
    let mut rest = line;
    loop {
        let trimmed = rest.trim_start();
        let (field, after) = if let Some(quoted) = trimmed.strip_prefix('"') {
            let mut field = String::new();
            let mut chars = quoted.char_indices();
            let end = loop {
                match chars.next() {
                    None => return Err(format!("a quoted name is not closed: {line}")),
                    Some((i, '"')) if quoted[i + 1..].starts_with('"') => {
                        field.push('"');
                        chars.next();
                    }
                    Some((i, '"')) => break i + 1,
                    Some((_, c)) => field.push(c),
                }
            };
            let after = quoted[end..].trim_start();
            if !(after.is_empty() || after.starts_with(',')) {
                return Err(format!("text after a quoted name: {line}"));
            }
            (field, after)
        } else {
            let end = trimmed.find(',').unwrap_or(trimmed.len());
            (trimmed[..end].trim().to_string(), &trimmed[end..])
        };
        fields.push(field);
        match after.strip_prefix(',') {
            Some(next) => rest = next,
            None => return Ok(fields),
        }
    }
}

/// One CSV field: as it is, or in double quotes with its quotes doubled (RFC 4180 §2.6–2.7)
/// when it holds a comma, a quote or a line break.
fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Structured names keep their columns: `x[1,2]` is one quoted field.
    #[test]
    fn output_header_quotes_names_with_commas() {
        assert_eq!(csv_field("y"), "y");
        assert_eq!(csv_field("x[1,2]"), "\"x[1,2]\"");
        assert_eq!(csv_field("a\"b"), "\"a\"\"b\"");
        let path = std::env::temp_dir().join(format!("cs-header-{}.csv", std::process::id()));
        write_csv_atomic(&path, &["time".into(), "x[1,2]".into()], &[vec![0.0, 1.0]]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(text, "time,\"x[1,2]\"\n0e0,1e0\n");
        // and an input table reads such a header back
        let t = InputTable::parse(&text, "out.csv").unwrap();
        assert_eq!(t.columns, vec!["x[1,2]".to_string()]);
        assert_eq!(t.rows, vec![(0.0, vec![1.0])]);
        assert_eq!(
            split_header(" time , \"a\"\"b\" ,c").unwrap(),
            vec!["time", "a\"b", "c"]
        );
        assert!(split_header("time,\"open").is_err());
        assert!(split_header("time,\"a\"b").is_err());
    }

    /// A table saved with a UTF-8 byte-order mark (as spreadsheets save CSV) reads as one
    /// without: the mark is not part of the `time` column's name.
    #[test]
    fn a_byte_order_mark_is_not_part_of_the_header() {
        let t = InputTable::parse("\u{feff}time,u\n0,1\n", "bom.csv").unwrap();
        assert_eq!(t.columns, vec!["u".to_string()]);
        assert_eq!(t.rows, vec![(0.0, vec![1.0])]);
    }

    /// Zero-order hold: the latest row at or before t applies; nothing before the first row.
    #[test]
    fn input_table_holds_the_latest_row() {
        let t = InputTable::parse(
            "# particle stream\ntime,particle_velocity\n1e-9, 500\n\n5e-9,600\n5e-9,650\n",
            "test",
        )
        .unwrap();
        assert_eq!(t.columns, vec!["particle_velocity"]);
        assert_eq!(t.row_at(0.0, 0.0), None);
        assert_eq!(t.row_at(1e-9, 0.0), Some(&[500.0][..]));
        assert_eq!(t.row_at(4.99e-9, 0.0), Some(&[500.0][..]));
        assert_eq!(t.row_at(4.99e-9, 1e-15), Some(&[500.0][..]));
        assert_eq!(t.row_at(4.9999999e-9, 1e-15), Some(&[650.0][..]));
        assert_eq!(t.row_at(5e-9 - 1e-22, 1e-15), Some(&[650.0][..]));
        assert_eq!(t.row_at(1.0, 0.0), Some(&[650.0][..]));
    }

    /// Malformed tables are refused with the line and column.
    #[test]
    fn input_table_errors_name_the_place() {
        let e = InputTable::parse("t,x\n0,1\n", "in.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("first column must be `time`"), "{e}");
        let e = InputTable::parse("time,x\n0,abc\n", "in.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("`x`"), "{e}");
        let e = InputTable::parse("time,x\n1,1\n0,1\n", "in.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("before the previous"), "{e}");
        let e = InputTable::parse("time,x\n1,1,2\n", "in.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("3 cells"), "{e}");
    }

    /// The CSV lands under its final name with every value round-tripping; no temporary file
    /// is left.
    #[test]
    fn csv_is_written_atomically_and_round_trips() {
        let dir = crate::master::archive::TempDir::new("coldspray-csv-test").unwrap();
        let path = dir.path().join("out.csv");
        let rows = vec![vec![0.0, 0.1 + 0.2], vec![1e-9, -123.456e-7]];
        write_csv_atomic(&path, &["time".into(), "v".into()], &rows).unwrap();
        // (beside the directory's own lock file)
        let files: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .filter(|n| n != crate::master::archive::LOCK_NAME)
            .collect();
        assert_eq!(files, ["out.csv"], "{files:?}");
        let back = InputTable::parse(&std::fs::read_to_string(&path).unwrap(), "out").unwrap();
        assert_eq!(back.columns, vec!["v"]);
        assert_eq!(back.rows[0], (0.0, vec![0.1 + 0.2]));
        assert_eq!(back.rows[1], (1e-9, vec![-123.456e-7]));
    }
}
