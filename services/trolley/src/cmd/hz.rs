//! `trolley hz <topic>`: rate, period statistics and sample age, refreshed once a second.

use crate::context::{Context, ExitCode, SUCCESS};
use std::collections::VecDeque;
use std::time::{Duration, Instant};
use trolley_bus::process::Shutdown;
use trolley_bus::wait::{self, Input};
use trolley_bus::{Bus, Flow, Topic, TopicVisitor, Wake};
use trolley_msgs::{Message, now_monotonic_ns};

/// Arguments of `trolley hz`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Topic, e.g. `trolley/vn300/imu`.
    topic: Topic,
    /// Periods kept for the statistics (a sliding window, like `ros2 topic hz -w`).
    #[arg(long, short = 'w', default_value_t = 1000)]
    window: usize,
    /// Stop after this many reports.
    #[arg(long, short = 'n')]
    reports: Option<u64>,
    /// Print each report as a JSON line instead of text.
    #[arg(long)]
    json: bool,
}

/// Period statistics over a sliding window of arrival times.
#[derive(Debug, Default)]
pub struct RateWindow {
    stamps_ns: VecDeque<u64>,
    capacity: usize,
}

/// One report of [`RateWindow`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RateReport {
    /// Mean rate over the window, Hz.
    pub rate_hz: f64,
    /// Shortest period, s.
    pub min_s: f64,
    /// Longest period, s.
    pub max_s: f64,
    /// Standard deviation of the period, s.
    pub std_s: f64,
    /// Median period, s.
    pub p50_s: f64,
    /// 99th-percentile period, s.
    pub p99_s: f64,
    /// Periods in the window.
    pub window: usize,
}

impl RateWindow {
    /// A window of `capacity` periods (at least 1).
    pub fn new(capacity: usize) -> Self {
        RateWindow {
            stamps_ns: VecDeque::new(),
            capacity: capacity.max(1),
        }
    }

    /// Adds an arrival time (ns, monotonic). Times that go backwards restart the window.
    pub fn push(&mut self, t_ns: u64) {
        if self.stamps_ns.back().is_some_and(|&last| t_ns < last) {
            self.stamps_ns.clear();
        }
        self.stamps_ns.push_back(t_ns);
        while self.stamps_ns.len() > self.capacity + 1 {
            self.stamps_ns.pop_front();
        }
    }

    /// Statistics, once two samples arrived.
    pub fn report(&self) -> Option<RateReport> {
        if self.stamps_ns.len() < 2 {
            return None;
        }
        let periods: Vec<f64> = self
            .stamps_ns
            .iter()
            .zip(self.stamps_ns.iter().skip(1))
            .map(|(a, b)| (b - a) as f64 * 1e-9)
            .collect();
        let n = periods.len() as f64;
        let mean = periods.iter().sum::<f64>() / n;
        let mut sorted = periods.clone();
        sorted.sort_by(f64::total_cmp);
        let quantile = |q: f64| {
            sorted[((q * (sorted.len() - 1) as f64).round() as usize).min(sorted.len() - 1)]
        };
        let var = periods.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / n;
        Some(RateReport {
            rate_hz: if mean > 0.0 {
                1.0 / mean
            } else {
                f64::INFINITY
            },
            min_s: periods.iter().cloned().fold(f64::INFINITY, f64::min),
            max_s: periods.iter().cloned().fold(0.0, f64::max),
            std_s: var.sqrt(),
            p50_s: quantile(0.5),
            p99_s: quantile(0.99),
            window: periods.len(),
        })
    }
}

/// Runs the command.
pub fn run(ctx: &Context, args: &Args) -> anyhow::Result<ExitCode> {
    let config = &ctx.config;

    crate::flags::count("--window", args.window as u64, 2, 1_000_000)?;
    let bus = Bus::open("trolley_hz", &config.bus.domain())?;
    let shutdown = Shutdown::install()?;
    args.topic.visit(Hz {
        bus: &bus,
        args,
        shutdown: &shutdown,
    })?;
    Ok(SUCCESS)
}

struct Hz<'a> {
    bus: &'a Bus,
    args: &'a Args,
    shutdown: &'a Shutdown,
}

impl TopicVisitor for Hz<'_> {
    type Output = anyhow::Result<()>;

    fn visit<T: Message>(self, topic: Topic) -> Self::Output {
        let sub = self.bus.subscriber::<T>(topic)?;
        // Two views of the period: the publisher's (its `header.host_mono_ns` stamps: how steady
        // it publishes) and this subscriber's (arrival times: what a consumer sees, scheduling
        // of both processes included).
        let mut window = RateWindow::new(self.args.window);
        let mut arrival = RateWindow::new(self.args.window);
        let mut last_stamp_ns: Option<u64> = None;
        let mut reports = 0u64;
        let mut next_report = Instant::now() + Duration::from_secs(1);
        let mut started = false;
        let inputs = [Input {
            listener: sub.listener(),
            deadline: None,
        }];
        let mut failure = None;
        wait::run(&inputs, Some(Duration::from_secs(1)), self.shutdown, |w| {
            if let Wake::Data(_) = w {
                let r = sub.drain(|m| {
                    // The history sample is old: it tells the age, not the rate.
                    let h = m.header();
                    let stamp = if h.host_mono_ns != 0 {
                        h.host_mono_ns
                    } else {
                        now_monotonic_ns()
                    };
                    if started {
                        window.push(stamp);
                        arrival.push(now_monotonic_ns());
                    }
                    last_stamp_ns = Some(stamp);
                });
                started = true;
                if let Err(e) = r {
                    failure = Some(anyhow::Error::from(e));
                    return Flow::Stop;
                }
            }
            if Instant::now() < next_report {
                return Flow::Continue;
            }
            next_report += Duration::from_secs(1);
            started = true;
            let age = last_stamp_ns.map(|t| now_monotonic_ns().saturating_sub(t) as f64 * 1e-9);
            print_report(
                topic,
                window.report(),
                arrival.report(),
                age,
                self.args.json,
            );
            reports += 1;
            if self.args.reports.is_some_and(|n| reports >= n) {
                Flow::Stop
            } else {
                Flow::Continue
            }
        })?;
        failure.map_or(Ok(()), Err)
    }
}

fn print_report(
    topic: Topic,
    r: Option<RateReport>,
    arrival: Option<RateReport>,
    age_s: Option<f64>,
    json: bool,
) {
    if json {
        let v = serde_json::json!({"topic": topic.service_name(), "stats": r,
            "arrival": arrival, "age_s": age_s});
        println!("{v}");
        return;
    }
    let age = age_s.map_or("no sample yet".to_string(), |a| format!("age {a:.3} s"));
    match (r, arrival) {
        (Some(r), Some(a)) => println!(
            "{topic}: rate {:.3} Hz  period min {:.6} p50 {:.6} p99 {:.6} max {:.6} std {:.6} s  \
             | arrival p50 {:.6} p99 {:.6} max {:.6} std {:.6} s  window {}  {age}",
            r.rate_hz,
            r.min_s,
            r.p50_s,
            r.p99_s,
            r.max_s,
            r.std_s,
            a.p50_s,
            a.p99_s,
            a.max_s,
            a.std_s,
            r.window
        ),
        _ => println!("{topic}: no rate yet  {age}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steady_100hz_stream() {
        let mut w = RateWindow::new(10);
        for i in 0..50u64 {
            w.push(i * 10_000_000);
        }
        let r = w.report().unwrap();
        assert!((r.rate_hz - 100.0).abs() < 1e-9);
        assert_eq!(r.window, 10);
        assert!(r.std_s < 1e-12);
    }

    #[test]
    fn jitter_shows_in_min_max_std() {
        let mut w = RateWindow::new(100);
        for t in [0u64, 9_000_000, 20_000_000, 30_000_000] {
            w.push(t);
        }
        let r = w.report().unwrap();
        assert!((r.min_s - 0.009).abs() < 1e-12 && (r.max_s - 0.011).abs() < 1e-12);
        assert!(r.std_s > 0.0);
    }

    #[test]
    fn time_going_back_restarts() {
        let mut w = RateWindow::new(100);
        w.push(1_000);
        w.push(2_000);
        w.push(500);
        assert!(w.report().is_none());
    }
}
