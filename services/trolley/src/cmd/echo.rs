//! `trolley echo <topic>`: each sample as one JSON line on stdout.

use crate::context::{Context, ExitCode, SUCCESS};
use std::io::Write;
use std::time::{Duration, Instant};
use trolley_bus::process::Shutdown;
use trolley_bus::wait::{self, Input};
use trolley_bus::{Bus, Flow, Topic, TopicVisitor, Wake};
use trolley_msgs::Message;

/// Arguments of `trolley echo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Topic, e.g. `trolley/estimator/pose` (the `trolley/` prefix may be left out).
    topic: Topic,
    /// Stop after this many samples.
    #[arg(long, short = 'n')]
    count: Option<u64>,
    /// Stop after this many seconds.
    #[arg(long)]
    seconds: Option<f64>,
}

/// Runs the command.
pub fn run(ctx: &Context, args: &Args) -> anyhow::Result<ExitCode> {
    let config = &ctx.config;

    let duration = args
        .seconds
        .map(|s| crate::flags::seconds("--seconds", s, crate::flags::YEAR_S))
        .transpose()?;
    let bus = Bus::open("trolley_echo", &config.bus.domain())?;
    let shutdown = Shutdown::install()?;
    args.topic.visit(Echo {
        bus: &bus,
        args,
        duration,
        shutdown: &shutdown,
    })?;
    Ok(SUCCESS)
}

struct Echo<'a> {
    bus: &'a Bus,
    args: &'a Args,
    duration: Option<Duration>,
    shutdown: &'a Shutdown,
}

impl TopicVisitor for Echo<'_> {
    type Output = anyhow::Result<()>;

    fn visit<T: Message>(self, topic: Topic) -> Self::Output {
        let sub = self.bus.subscriber::<T>(topic)?;
        let stdout = std::io::stdout();
        let mut out = std::io::BufWriter::new(stdout.lock());
        let limit = self.args.count.unwrap_or(u64::MAX);
        let end = self.duration.map(|d| Instant::now() + d);
        let mut printed = 0u64;
        let mut failure = None;
        let mut print_all = |out: &mut std::io::BufWriter<_>| -> Flow {
            let r = sub.drain(|m| {
                if printed < limit {
                    // A closed stdout (`| head`) ends the command quietly.
                    if serde_json::to_writer(&mut *out, m).is_ok() && writeln!(out).is_ok() {
                        printed += 1;
                    } else {
                        printed = limit;
                    }
                }
            });
            if let Err(e) = r {
                failure = Some(anyhow::Error::from(e));
                return Flow::Stop;
            }
            let _ = out.flush();
            if printed >= limit {
                Flow::Stop
            } else {
                Flow::Continue
            }
        };
        // History first: a late echo prints the last sample at once.
        if print_all(&mut out) == Flow::Stop {
            return failure.map_or(Ok(()), Err);
        }
        let inputs = [Input {
            listener: sub.listener(),
            deadline: None,
        }];
        wait::run(&inputs, None, self.shutdown, |w| match w {
            Wake::Data(_) => print_all(&mut out),
            _ if end.is_some_and(|e| Instant::now() >= e) => Flow::Stop,
            _ => print_all(&mut out),
        })?;
        failure.map_or(Ok(()), Err)
    }
}
