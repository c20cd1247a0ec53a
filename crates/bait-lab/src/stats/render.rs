//! Plain-text formatting shared by the `Display` impls and the `render_*` table helpers.

/// A p-value for humans: four decimals, or scientific notation below 10⁻⁴.
pub(crate) fn fmt_p(p: f64) -> String {
    if p != 0.0 && p < 1e-4 {
        format!("{p:.2e}")
    } else {
        format!("{p:.4}")
    }
}

/// A degrees-of-freedom value: integral ones without decimals, corrected ones with two.
pub(crate) fn fmt_df(df: f64) -> String {
    if df.fract() == 0.0 {
        format!("{df}")
    } else {
        format!("{df:.2}")
    }
}

/// A fixed-width text table; the first `left` columns are left-aligned, the rest right-aligned.
pub(crate) fn text_table(header: &[&str], rows: &[Vec<String>], left: usize) -> String {
    let mut widths: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for row in rows {
        for (w, cell) in widths.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let line = |cells: &mut dyn Iterator<Item = &str>| {
        let parts: Vec<String> = cells
            .zip(&widths)
            .enumerate()
            .map(|(i, (cell, &w))| {
                if i < left {
                    format!("{cell:<w$}")
                } else {
                    format!("{cell:>w$}")
                }
            })
            .collect();
        parts.join("  ").trim_end().to_owned()
    };
    let mut out = line(&mut header.iter().copied());
    out.push('\n');
    for row in rows {
        out.push_str(&line(&mut row.iter().map(String::as_str)));
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats() {
        assert_eq!(fmt_p(0.04321), "0.0432");
        assert_eq!(fmt_p(1.5e-7), "1.50e-7");
        assert_eq!(fmt_p(0.0), "0.0000");
        assert_eq!(fmt_df(4.0), "4");
        assert_eq!(fmt_df(2.1031), "2.10");
        let t = text_table(&["a", "value"], &[vec!["xyz".into(), "1".into()]], 1);
        assert_eq!(t, "a    value\nxyz      1\n");
    }
}
