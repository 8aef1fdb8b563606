//! CSV tables of equally long numeric columns.

use std::fmt::Write as _;

/// Renders columns as CSV with a header row; shorter columns end early.
pub fn table(headers: &[&str], columns: &[&[f64]]) -> String {
    let mut out = headers.join(",");
    out.push('\n');
    let rows = columns.iter().map(|c| c.len()).max().unwrap_or(0);
    for r in 0..rows {
        for (i, c) in columns.iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            if let Some(v) = c.get(r) {
                let _ = write!(out, "{v}");
            }
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn header_and_rows() {
        let t = super::table(&["t", "f"], &[&[0.0, 0.5], &[1.0, 2.25]]);
        assert_eq!(t, "t,f\n0,1\n0.5,2.25\n");
    }
}
