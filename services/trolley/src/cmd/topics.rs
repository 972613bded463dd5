//! `trolley topics`: the services that exist, with publisher and subscriber counts.

use crate::context::{Context, ExitCode, SUCCESS};
use trolley_bus::{Bus, Topic};

/// Arguments of `trolley topics`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Print JSON lines instead of a table.
    #[arg(long)]
    json: bool,
    /// Also list topics of the table that do not exist now.
    #[arg(long, short = 'a')]
    all: bool,
}

/// Runs the command.
pub fn run(ctx: &Context, args: &Args) -> anyhow::Result<ExitCode> {
    let config = &ctx.config;

    let domain = config.bus.domain();
    let bus = Bus::open("trolley_topics", &domain)?;
    let existing = bus.list_services()?;
    let exists = |name: &str| existing.iter().any(|(n, _)| n == name);
    if !args.json {
        println!(
            "{:<28} {:<26} {:>10} {:>11}",
            "topic", "type", "publishers", "subscribers"
        );
    }
    for topic in Topic::all() {
        let name = domain.service_name(topic);
        if !exists(&name) && !args.all {
            continue;
        }
        let counts = bus.port_counts(topic);
        if args.json {
            let v = serde_json::json!({
                "topic": name, "type": topic.type_name(), "exists": counts.is_some(),
                "publishers": counts.map(|c| c.0), "subscribers": counts.map(|c| c.1),
            });
            println!("{v}");
        } else {
            let (p, s) = counts.map_or(("-".into(), "-".into()), |(p, s)| {
                (p.to_string(), s.to_string())
            });
            println!("{name:<28} {:<26} {p:>10} {s:>11}", topic.type_name());
        }
    }
    // Services that are not in our table (other tools in the same domain).
    for (name, pattern) in &existing {
        if domain.topic_of(name).is_none() {
            if args.json {
                println!(
                    "{}",
                    serde_json::json!({"topic": name, "pattern": pattern, "foreign": true})
                );
            } else {
                println!("{name:<28} ({pattern})");
            }
        }
    }
    Ok(SUCCESS)
}
