//! `trolley config keys [--format text|markdown|toml|json] [--tables all|estimator|vehicle]`:
//! every key of the estimator's and the vehicle's key table with its unit, range, default and
//! doc — and, with `--config FILE`, that file's values. `--format toml` writes the sections as
//! the shipped `deploy/config/*.toml` list them (`.ci/generated-check` keeps those, and the table
//! of `docs/cli.md`, equal to this output).

use crate::context::{Context, ExitCode, SUCCESS};
use trolley_config::TrolleyConfig;
use trolley_fusion::config::keys::{self, Row};

/// Output formats of `trolley config keys`.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// One line per key, aligned.
    Text,
    /// A Markdown table (docs/cli.md).
    Markdown,
    /// The TOML sections with a comment per key (deploy/config/*.toml).
    Toml,
    /// One JSON array of objects.
    Json,
}

/// Which tables to list.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tables {
    /// `[vehicle]` and `[estimator]` with their sub-tables.
    All,
    /// `[estimator]` and its sub-tables.
    Estimator,
    /// `[vehicle]` and `[vehicle.mounts]`.
    Vehicle,
}

/// Arguments of `trolley config keys`.
#[derive(clap::Args, Debug, Clone)]
pub struct KeysArgs {
    /// How to print the table.
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
    /// Which tables.
    #[arg(long, value_enum, default_value = "all")]
    pub tables: Tables,
}

/// The rows of `tables` with `config`'s values.
pub fn rows(config: &TrolleyConfig, tables: Tables) -> Vec<Row> {
    config
        .estimator
        .rows()
        .into_iter()
        .filter(|r| match tables {
            Tables::All => true,
            Tables::Estimator => r.section.starts_with("estimator"),
            Tables::Vehicle => r.section.starts_with("vehicle"),
        })
        .collect()
}

/// The table in `format`.
pub fn render(rows: &[Row], format: Format) -> String {
    match format {
        Format::Markdown => keys::markdown(rows),
        Format::Toml => keys::toml(rows),
        Format::Json => serde_json::to_string_pretty(rows).expect("rows serialise") + "\n",
        Format::Text => {
            let width = rows.iter().map(|r| r.path().len()).max().unwrap_or(0);
            rows.iter()
                .map(|r| {
                    let unit = if r.unit.is_empty() || r.unit == "1" {
                        String::new()
                    } else {
                        format!(" {}", r.unit)
                    };
                    format!("{:width$}  {}{unit}  {}\n", r.path(), r.value, r.doc)
                })
                .collect()
        }
    }
}

/// Prints the table.
pub fn keys(ctx: &Context, a: &KeysArgs) -> anyhow::Result<ExitCode> {
    let config = &ctx.config;

    print!("{}", render(&rows(config, a.tables), a.format));
    Ok(SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_toml_reads_back_as_the_configuration_it_was_made_from() {
        let mut c = TrolleyConfig::default();
        c.estimator.process_noise.accel = 0.3;
        c.estimator.datum.lat_deg = Some(30.5);
        c.estimator.datum.lon_deg = Some(-96.25);
        c.estimator.vehicle.mounts.ins_m = [2.5, 0.4, 1.2];
        c.estimator.vehicle.steering_map = trolley_config::SteeringMapKind::Quadratic;
        let text = render(&rows(&c, Tables::All), Format::Toml);
        let back: TrolleyConfig = trolley_config::parse(&text).unwrap();
        assert_eq!(back, c);
        assert!(back.renamed().is_empty());
        assert!(text.contains("accel = 0.3\n"), "{text}");
        assert!(
            text.contains("(m/s²/√Hz; 0.0001 … 1000; default 1.0)"),
            "{text}"
        );
        assert!(
            text.contains("# alt_m =\n"),
            "an unset key is written commented out"
        );
        // Every key is in the Markdown table once.
        let md = render(&rows(&c, Tables::All), Format::Markdown);
        for r in rows(&c, Tables::All) {
            assert_eq!(
                md.matches(&format!("| `{}` |", r.path())).count(),
                1,
                "{}",
                r.path()
            );
        }
        assert!(
            rows(&c, Tables::Vehicle)
                .iter()
                .all(|r| r.section.starts_with("vehicle"))
        );
    }
}
