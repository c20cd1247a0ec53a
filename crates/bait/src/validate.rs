//! Validation of configuration values: the error that names the offending field by its
//! dotted TOML path, and the range checks every component's config uses (the other crates'
//! configs use them too, so every error shows its numbers alike). A leaf module: it imports
//! nothing of the crate.

use std::fmt;

/// A configuration value that is out of range; `field` is its dotted TOML path.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// Dotted path of the offending field, e.g. `filter.n_phi`.
    pub field: String,
    /// What is wrong with it.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid value for `{}`: {}", self.field, self.message)
    }
}

impl std::error::Error for ConfigError {}

/// A number as a configuration error shows it: in scientific notation where the decimal form
/// would be long (a magnitude of 10¹⁶ or more, or below 10⁻⁴), as it is written otherwise.
pub(crate) struct ShownNumber(pub(crate) f64);

impl fmt::Display for ShownNumber {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.0.abs();
        if a.is_finite() && a != 0.0 && !(1e-4..1e16).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

/// The range checks of one struct's fields, whose errors name a field by its dotted path under
/// the struct's prefix (the model's configs and those of the other crates share it, so every
/// configuration error reads alike).
pub struct Checker<'a> {
    prefix: &'a str,
}

impl<'a> Checker<'a> {
    /// Checks of the fields of the table at the dotted path `prefix` (`""`: the document's top
    /// level).
    pub fn new(prefix: &'a str) -> Self {
        Self { prefix }
    }

    /// The error for field `name` (its dotted path under the prefix).
    pub fn err(&self, name: &str, message: impl Into<String>) -> ConfigError {
        ConfigError {
            field: if self.prefix.is_empty() {
                name.to_string()
            } else {
                format!("{}.{}", self.prefix, name)
            },
            message: message.into(),
        }
    }

    /// A finite number.
    pub fn finite(&self, name: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(self.err(name, format!("must be a finite number, got {}", ShownNumber(v))))
        }
    }

    /// A finite number strictly greater than zero.
    pub fn positive(&self, name: &str, v: f64) -> Result<(), ConfigError> {
        self.finite(name, v)?;
        if v > 0.0 {
            Ok(())
        } else {
            Err(self.err(name, format!("must be > 0, got {}", ShownNumber(v))))
        }
    }

    /// A finite number greater than or equal to zero.
    pub fn non_negative(&self, name: &str, v: f64) -> Result<(), ConfigError> {
        self.finite(name, v)?;
        if v >= 0.0 {
            Ok(())
        } else {
            Err(self.err(name, format!("must be >= 0, got {}", ShownNumber(v))))
        }
    }

    /// A finite number greater than or equal to `min`.
    pub fn not_below(&self, name: &str, v: f64, min: f64) -> Result<(), ConfigError> {
        self.finite(name, v)?;
        if v >= min {
            Ok(())
        } else {
            Err(self.err(
                name,
                format!("must be >= {}, got {}", ShownNumber(min), ShownNumber(v)),
            ))
        }
    }

    /// A finite number in the closed interval `[lo, hi]`.
    pub fn in_range(&self, name: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
        self.in_closed(name, v, lo, hi, || {
            format!("[{}, {}]", ShownNumber(lo), ShownNumber(hi))
        })
    }

    /// A finite number in `[lo, hi]`, whose bounds are the fields `lo_name` and `hi_name` of
    /// the same table: the error names them beside their values, since either of the three
    /// fields may be the one to change.
    pub fn in_fields_range(
        &self,
        name: &str,
        v: f64,
        (lo_name, lo): (&str, f64),
        (hi_name, hi): (&str, f64),
    ) -> Result<(), ConfigError> {
        self.in_closed(name, v, lo, hi, || {
            format!(
                "[`{lo_name}`, `{hi_name}`] = [{}, {}]",
                ShownNumber(lo),
                ShownNumber(hi)
            )
        })
    }

    /// A finite number in `[lo, hi]`; the error says it must lie in `bounds()`.
    fn in_closed(
        &self,
        name: &str,
        v: f64,
        lo: f64,
        hi: f64,
        bounds: impl FnOnce() -> String,
    ) -> Result<(), ConfigError> {
        self.finite(name, v)?;
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(self.err(name, format!("must lie in {}, got {}", bounds(), ShownNumber(v))))
        }
    }

    /// A finite number in the half-open interval `(lo, hi]`.
    pub fn in_open_closed(&self, name: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
        self.finite(name, v)?;
        if v > lo && v <= hi {
            Ok(())
        } else {
            Err(self.err(
                name,
                format!(
                    "must lie in ({}, {}], got {}",
                    ShownNumber(lo),
                    ShownNumber(hi),
                    ShownNumber(v)
                ),
            ))
        }
    }

    /// A count of at least `min`.
    pub fn at_least<T: PartialOrd + fmt::Display>(
        &self,
        name: &str,
        v: T,
        min: T,
    ) -> Result<(), ConfigError> {
        if v >= min {
            Ok(())
        } else {
            Err(self.err(name, format!("must be at least {min}, got {v}")))
        }
    }

    /// A count in `lo..=hi`.
    pub fn count_in<T: PartialOrd + fmt::Display>(
        &self,
        name: &str,
        v: T,
        lo: T,
        hi: T,
    ) -> Result<(), ConfigError> {
        if v >= lo && v <= hi {
            Ok(())
        } else {
            Err(self.err(name, format!("must be in {lo}..={hi}, got {v}")))
        }
    }

    /// `lo < hi` for a pair of fields.
    pub fn ordered(&self, lo_name: &str, lo: f64, hi_name: &str, hi: f64) -> Result<(), ConfigError> {
        if lo < hi {
            Ok(())
        } else {
            Err(self.err(
                hi_name,
                format!(
                    "must be greater than `{lo_name}` ({}), got {}",
                    ShownNumber(lo),
                    ShownNumber(hi)
                ),
            ))
        }
    }

    /// A non-empty list of finite numbers.
    pub fn finite_list(&self, name: &str, v: &[f64]) -> Result<(), ConfigError> {
        if v.is_empty() {
            return Err(self.err(name, "must not be empty"));
        }
        for (i, x) in v.iter().enumerate() {
            if !x.is_finite() {
                return Err(self.err(
                    &format!("{name}[{i}]"),
                    format!("must be finite, got {}", ShownNumber(*x)),
                ));
            }
        }
        Ok(())
    }

    /// Every element of the list `name` in [lo, hi] ([`Checker::in_range`]); the error names
    /// the element (`name[i]`).
    pub fn in_range_each(&self, name: &str, v: &[f64], lo: f64, hi: f64) -> Result<(), ConfigError> {
        for (i, x) in v.iter().enumerate() {
            self.in_range(&format!("{name}[{i}]"), *x, lo, hi)?;
        }
        Ok(())
    }

    /// `a · b` (`what`, a product of two counts such as N_φ·N_z) at most `max`, checked without
    /// overflowing: the product sizes arrays, so an unbounded one would overflow their length.
    pub fn product_at_most(
        &self,
        name: &str,
        what: &str,
        a: usize,
        b: usize,
        max: usize,
    ) -> Result<(), ConfigError> {
        self.require(
            name,
            a.checked_mul(b).is_some_and(|n| n <= max),
            &format!("{what} must be at most {max}"),
        )
    }

    /// An arbitrary condition.
    pub fn require(&self, name: &str, ok: bool, message: &str) -> Result<(), ConfigError> {
        if ok {
            Ok(())
        } else {
            Err(self.err(name, message))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_huge_or_tiny_value_is_shown_in_scientific_notation_and_others_as_written() {
        let c = Checker::new("filter");
        let huge = c.in_open_closed("rho", 1e308, 0.0, 1.0).unwrap_err();
        assert_eq!(
            huge.to_string(),
            "invalid value for `filter.rho`: must lie in (0, 1], got 1e308"
        );
        let tiny = c.positive("sigma", -2.5e-300).unwrap_err();
        assert_eq!(tiny.message, "must be > 0, got -2.5e-300");
        let plain = c.in_range("alpha", 1.25, 0.0, 1.0).unwrap_err();
        assert_eq!(plain.message, "must lie in [0, 1], got 1.25");
        let below = c.not_below("scale", 1e-300, 1e-3).unwrap_err();
        assert_eq!(below.message, "must be >= 0.001, got 1e-300");
        assert!(c.not_below("scale", 1e-3, 1e-3).is_ok());
        assert!(c.not_below("scale", f64::INFINITY, 1e-3).is_err());
        let zero = c.positive("dt", 0.0).unwrap_err();
        assert_eq!(zero.message, "must be > 0, got 0");
        let not_finite = c.finite_list("grid", &[0.5, f64::NAN]).unwrap_err();
        assert_eq!(
            (not_finite.field.as_str(), not_finite.message.as_str()),
            ("filter.grid[1]", "must be finite, got NaN")
        );
        let ordered = c.ordered("lo", 3e20, "hi", 1e20).unwrap_err();
        assert_eq!(ordered.message, "must be greater than `lo` (3e20), got 1e20");
    }
}
