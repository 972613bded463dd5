//! Numeric flags are checked before anything starts: finite and within their range, or bad
//! usage (exit 2) naming the flag — never a panic (`Duration::from_secs_f64(-1)`), a hang or a
//! run that fills a disk.

use std::time::Duration;
use trolley_bus::process::usage;

/// A year, s: the longest duration any flag takes.
pub const YEAR_S: f64 = 365.0 * 86_400.0;

/// A day, s.
pub const DAY_S: f64 = 86_400.0;

/// `flag` = `v` must be a finite number within `lo ..= hi` (`unit` for the message).
pub fn within(flag: &str, v: f64, lo: f64, hi: f64, unit: &str) -> anyhow::Result<f64> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(usage(anyhow::anyhow!(
            "{flag} {v}: must be a number within {lo} … {hi}{}{unit}",
            if unit.is_empty() { "" } else { " " }
        )))
    }
}

/// A duration flag, s: finite, more than 0, at most `max`.
pub fn seconds(flag: &str, v: f64, max: f64) -> anyhow::Result<Duration> {
    if v.is_finite() && v > 0.0 && v <= max {
        Ok(Duration::from_secs_f64(v))
    } else {
        Err(usage(anyhow::anyhow!(
            "{flag} {v}: must be a number of seconds above 0 and at most {max}"
        )))
    }
}

/// A count flag: at least `lo`, at most `hi`.
pub fn count(flag: &str, v: u64, lo: u64, hi: u64) -> anyhow::Result<u64> {
    if (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(usage(anyhow::anyhow!(
            "{flag} {v}: must be within {lo} … {hi}"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hostile_numbers_are_bad_usage_never_a_panic() {
        for v in [f64::NAN, f64::INFINITY, -1.0, 0.0, 1e300, f64::NEG_INFINITY] {
            let e = seconds("--seconds", v, YEAR_S).unwrap_err();
            assert_eq!(trolley_bus::process::exit_code(&e), 2);
            assert!(format!("{e:#}").starts_with("--seconds "), "{e:#}");
        }
        assert_eq!(
            seconds("--seconds", 1.5, DAY_S).unwrap(),
            Duration::from_millis(1500)
        );
        assert!(within("--rate", 100.0, 10.0, 5000.0, "Hz").is_ok());
        assert!(within("--rate", f64::NAN, 10.0, 5000.0, "Hz").is_err());
        assert!(count("--window", 1, 2, 1_000_000).is_err());
    }
}
