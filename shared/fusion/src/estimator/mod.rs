//! The estimator: measurements in, poses out. Deterministic — no clock, no I/O: time is the
//! measurements' own (`header.host_mono_ns` minus the configured latency).
//!
//! Each input is applied at its own timestamp. An input older than the newest one but within
//! `timing.history_s` rolls the filter back to the snapshot before it and re-applies what
//! followed ([`timeline`]); older inputs are refused and counted.
//!
//! The parts, one job each:
//! * this module: the public [`Estimator`], input validation and timing;
//! * `params`: what never changes (configuration, noise, gates) and the update context;
//! * `engine`: the state the inputs change and the handler of each input stream, which decides
//!   *when* a measurement is applied and counts what it did;
//! * `filter`: the [`filter::FilterModel`] interface both filters implement — `planar_updates`
//!   (the planar EKF), `spatial_updates` (the 3D strapdown filter) — and the [`filter::Filter`]
//!   chosen once by `dimensions`;
//! * `policy`: the mode, standstill and re-anchoring rules;
//! * `adapt`: what the INS's innovations and PosU say about its noise;
//! * [`geometry`]: the VN-300's mounting estimated while driving (`estimator.geometry.online`);
//! * `output`: the pose, its flags and input times;
//! * `status`: per input stream and per kind of update, counts and the last record;
//! * `timeline`: the roll-back history, generic over what it snapshots.

mod adapt;
mod engine;
mod filter;
pub mod geometry;
mod output;
mod params;
mod planar_updates;
mod policy;
mod spatial_updates;
mod status;
mod timeline;

#[cfg(test)]
mod conformance;

pub use status::{AIDS, Aid, AidStatus, Arrival, InputStatus, LastUpdate, PerAid, Stats, Verdict};

use crate::config::FusionConfig;
use crate::kalman::Likelihood;
use crate::planar::{Cov, Ekf};
use crate::state::Named;
use crate::strapdown::Strapdown;
use engine::Engine;
use filter::Filter;
use params::Params;
use timeline::Timeline;
use trolley_clock::SensorClock;
use trolley_geo::Datum;
use trolley_msgs::{EstimatorStatus, Input, InputRecord, Nanos, Pose, PoseMode, pose_flags};

/// A snapshot every this many inputs (a roll-back re-applies at most this many extra inputs).
const SNAPSHOT_EVERY: usize = 8;

/// How long (of their own timeline) inputs must keep arriving far ahead of the filter, with
/// nothing in between at the filter's time, before the filter follows them.
const FOLLOW_AHEAD_AFTER: Nanos = Nanos::from_millis(500);

/// The estimator.
#[derive(Debug, Clone)]
pub struct Estimator {
    engine: Engine,
    /// Inputs of the last `timing.history_s`, oldest first, with sparse snapshots of the core.
    timeline: Timeline<engine::Core, Input>,
    /// Inputs far ahead of the filter, as a run: (first, last) time of validity.
    ahead: Option<(Nanos, Nanos)>,
    /// The VN-300's clock on the host's (IMU, INS and GNSS at their sensor instants).
    clock: SensorClock,
}

/// One slowly varying state the filter calibrates while it runs: its name, estimate and σ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// The state block's name (`gyro_bias`, `wheel_scale`, …) and, for a vector, the axis.
    pub name: &'static str,
    /// Axis within the block (0 for a scalar).
    pub axis: usize,
    /// The block's dimension.
    pub dof: usize,
    /// The estimate, in the block's unit.
    pub value: f64,
    /// Its σ.
    pub sigma: f64,
    /// The unit.
    pub unit: &'static str,
}

impl Calibration {
    /// Each axis of the `blocks` with its estimate and σ (`estimate` of a state index).
    pub(crate) fn of<'a>(
        blocks: &'static [Named],
        estimate: impl Fn(usize) -> (f64, f64) + Copy + 'a,
    ) -> impl Iterator<Item = Calibration> + 'a {
        blocks.iter().flat_map(move |&Named { name, block, unit }| {
            block.range().enumerate().map(move |(axis, i)| {
                let (value, sigma) = estimate(i);
                Calibration {
                    name,
                    axis,
                    dof: block.dof,
                    value,
                    sigma,
                    unit,
                }
            })
        })
    }
}

impl Estimator {
    /// An estimator with `cfg` (validate it first).
    pub fn new(cfg: FusionConfig) -> Self {
        Estimator {
            engine: Engine::new(Params::new(cfg)),
            timeline: Timeline::new(SNAPSHOT_EVERY),
            ahead: None,
            clock: SensorClock::default(),
        }
    }

    /// The configuration it runs with.
    pub fn config(&self) -> &FusionConfig {
        &self.engine.params.cfg
    }

    /// Counters, per input stream and per kind of update.
    pub fn stats(&self) -> Stats {
        Stats::of(&self.engine.core.counts, &self.engine.observed)
    }

    /// The innovations' log-likelihood since the filter started (zero before).
    pub fn likelihood(&self) -> Likelihood {
        self.engine.likelihood()
    }

    /// The χ² gate of a `dim`-dimensional update (a gated-out innovation counts at it).
    pub fn gate(&self, dim: usize) -> f64 {
        self.engine.params.gates[dim.min(3)]
    }

    /// The current mode.
    pub fn mode(&self) -> PoseMode {
        self.engine.core.mode
    }

    /// The datum, once known.
    pub fn datum(&self) -> Option<Datum> {
        self.engine.core.datum
    }

    /// Filter time (the newest input's time of validity).
    pub fn time(&self) -> Nanos {
        self.engine.core.t
    }

    /// True once the filter has a state.
    pub fn initialized(&self) -> bool {
        self.engine.initialized()
    }

    /// True while stationary.
    pub fn stationary(&self) -> bool {
        self.engine.core.stationary.is_stationary()
    }

    /// The planar filter's state and covariance (tests, diagnostics).
    pub fn filter(&self) -> Option<&Ekf> {
        self.engine.core.filter.as_ref().and_then(Filter::planar)
    }

    /// The 3D filter's state and covariance (`dimensions = 3`; tests, diagnostics).
    pub fn strapdown(&self) -> Option<&Strapdown> {
        self.engine.core.filter.as_ref().and_then(Filter::spatial)
    }

    /// Covariance of the planar state (diagnostics).
    pub fn covariance(&self) -> Option<Cov> {
        self.filter().map(|e| e.p)
    }

    /// The slowly varying states the running filter calibrates (IMU biases, wheel-speed
    /// scale, steering offset), each axis with its σ, none before initialisation; then, with
    /// `estimator.geometry.online`, the VN-300's mounting ([`geometry::NAMED`]).
    pub fn calibration(&self) -> impl Iterator<Item = Calibration> + '_ {
        let filter = self.engine.core.filter.as_ref().map(|f| f.model().kalman());
        let blocks = self
            .engine
            .core
            .filter
            .as_ref()
            .map_or(&[][..], |f| f.model().layout().calibration);
        let states = filter
            .into_iter()
            .flat_map(move |k| Calibration::of(blocks, move |i| k.estimate(i)));
        let mounting = self
            .engine
            .core
            .geometry
            .iter()
            .flat_map(|g| g.calibration());
        states.chain(mounting)
    }

    /// The VN-300's mounting the estimator uses now: the online estimate with
    /// `estimator.geometry.online`, else the configured one.
    pub fn mounting(&self) -> geometry::Mounting {
        self.engine.mounting()
    }

    /// The status message of now (`now`: its stamp, CLOCK_MONOTONIC): per input stream what
    /// arrived and was refused, per kind of update its counts and last record, and the
    /// calibration states with their σ.
    pub fn status(&self, now: Nanos) -> EstimatorStatus {
        let s = self.stats();
        let mut m = EstimatorStatus::default();
        m.header.host_mono_ns = now.ns();
        let core = &self.engine.core;
        m.speed_sign = core.speed_sign.map_or(0, |s| s as u32);
        m.reversing = core.reversing as u32;
        for (src, i) in s.inputs.iter() {
            m.inputs[src.index()] = InputRecord {
                received: i.received,
                invalid: i.invalid,
                too_old: i.too_old,
                from_future: i.from_future,
                last_ns: i.last.map_or(0, |l| l.0),
                last_arrival: i.last.map_or(0, |l| l.1 as u32),
                ..InputRecord::default()
            };
        }
        for (aid, a) in s.aids.iter() {
            m.push_aid(aid.name(), a.record_msg());
        }
        for c in self.calibration() {
            let axis = (c.dof > 1).then_some(c.axis);
            m.push_calibration(c.name, axis, c.value, c.sigma);
        }
        m
    }

    /// The input's time of validity: host receive time minus the configured latency (offline
    /// replays order their inputs by it, so that nothing has to be rolled back).
    pub fn validity_time(&self, input: &Input) -> Nanos {
        self.engine.time_of(input)
    }

    /// A vehicle report whose speed and steering have different latencies, as two inputs
    /// ([`FusionConfig::split`]).
    pub fn split(&self, input: &Input) -> (Input, Option<Input>) {
        self.engine.params.cfg.split(input)
    }

    /// Inputs as an offline replay applies them: vehicle reports split into their speed and
    /// steering parts ([`Estimator::split`]), ordered by (time of validity, source priority),
    /// so that nothing has to be rolled back (the result equals the live order's).
    ///
    /// The VN-300's messages are ordered by their sensor instants (the clock mapping run over
    /// them in receipt order, as live); the returned inputs keep their receipt stamps, which
    /// [`Estimator::push`] maps the same way.
    pub fn replay_order<'a>(&self, inputs: impl IntoIterator<Item = &'a Input>) -> Vec<Input> {
        let mut order: Vec<(Nanos, Input)> = Vec::new();
        for i in inputs {
            let (a, b) = self.split(i);
            order.push((Nanos::ZERO, a));
            order.extend(b.map(|b| (Nanos::ZERO, b)));
        }
        let mut clock = self.clock.clone();
        let mut by_receipt: Vec<usize> = (0..order.len()).collect();
        // Receipt order; within one receipt (a burst read at once), the sensor's own order —
        // as the driver read the packets.
        by_receipt.sort_by_key(|&k| {
            let h = order[k].1.header();
            (h.host_mono_ns, h.sensor_time_ns)
        });
        let sensor_clock = self.engine.params.cfg.timing.sensor_clock;
        for k in by_receipt {
            let mapped = clock.place(sensor_clock, &order[k].1);
            order[k].0 = self.validity_time(&mapped);
        }
        order.sort_by_key(|(t, i)| (*t, i.priority()));
        order.into_iter().map(|(_, i)| i).collect()
    }

    /// The VN-300's clock on the host's: its offset, re-locks, outliers and jitter.
    pub fn sensor_clock(&self) -> &SensorClock {
        &self.clock
    }

    /// Applies one input. Returns false when it was refused (invalid, too old or a stamp far
    /// ahead).
    pub fn push(&mut self, input: &Input) -> bool {
        let receipt = (input.header().seq, input.header().host_mono_ns);
        let sensor_clock = self.engine.params.cfg.timing.sensor_clock;
        let input = &self.clock.place(sensor_clock, input);
        let src = input.source();
        self.engine.observed.inputs[src].received += 1;
        if !valid(input) {
            let t = self.engine.time_of(input);
            self.engine.observed.inputs[src].arrived(t, Arrival::Invalid);
            return false;
        }
        let accepted = match self.split(input) {
            (whole, None) => self.push_valid(&whole),
            (speed, Some(steering)) => {
                let a = self.push_valid(&speed);
                self.push_valid(&steering) || a
            }
        };
        if accepted {
            self.engine.observed.last_receipt[src] = receipt;
        }
        accepted
    }

    /// The pose predicted to `t` (the newest input's time when `t` is older), at the
    /// configured output point. `None` before initialisation.
    pub fn pose_at(&self, t: Nanos) -> Option<Pose> {
        self.engine.pose_at(t)
    }

    /// The pose as `trolley-estimator` publishes it at host CLOCK_MONOTONIC `mono` /
    /// CLOCK_REALTIME `real` (the live service and the replay of its record use this one
    /// function): predicted to `mono`, stamped with both clocks, flagged while initialising.
    pub fn publication(&self, mono: Nanos, real: Nanos) -> Option<Pose> {
        let mut pose = self.pose_at(mono)?;
        pose.header.host_mono_ns = mono.ns();
        // The real time of the pose's instant (the filter runs on the monotonic clock).
        pose.header.host_real_ns = real
            .saturating_sub(mono.since(Nanos(pose.header.sensor_time_ns)))
            .ns();
        if !self.initialized() {
            pose.flags |= pose_flags::INITIALIZING;
        }
        Some(pose)
    }

    /// Applies one validated input at its time of validity (rolling back if it is late).
    fn push_valid(&mut self, input: &Input) -> bool {
        let src = input.source();
        let t = self.engine.time_of(input);
        let now = self.engine.core.t;
        let timing = &self.engine.params.cfg.timing;
        let lead = Nanos::from_secs(timing.max_lead_s);
        let window = Nanos::from_secs(timing.history_s);
        if now > Nanos::ZERO && t > now.saturating_add(lead) {
            // One stamp far ahead is a fault; the whole stream ahead for a while is a gap of
            // every sensor (or a clock step): follow it, dropping the history behind.
            let (first, last) = match self.ahead {
                Some((f, l)) if t.abs_diff(l) <= lead => (f, l.max(t)),
                _ => (t, t),
            };
            if last.since(first) < FOLLOW_AHEAD_AFTER {
                self.ahead = Some((first, last));
                self.engine.observed.inputs[src].arrived(t, Arrival::FromFuture);
                return false;
            }
            self.ahead = None;
            self.timeline.clear();
            self.engine.observed.time_jumps += 1;
        } else {
            self.ahead = None;
        }
        if self.engine.initialized() && t + window < self.engine.core.t {
            self.engine.observed.inputs[src].arrived(t, Arrival::TooOld);
            return false;
        }
        self.engine.observed.inputs[src].arrived(t, Arrival::Accepted);
        self.timeline
            .insert(&mut self.engine, t.ns(), input.priority(), *input);
        let newest = self.engine.core.t;
        self.timeline.forget_older_than(newest.ns(), window.ns());
        true
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite() && x.abs() < 1e12)
}

/// Refuses inputs whose used fields are not finite or physically absurd.
fn valid(input: &Input) -> bool {
    match input {
        Input::Imu(m) => {
            finite(&m.accel)
                && finite(&m.gyro)
                && m.accel.iter().all(|a| a.abs() < 1e3)
                && m.gyro.iter().all(|w| w.abs() < 1e2)
        }
        Input::Vehicle(m) => {
            finite(&[m.speed_mps, m.road_wheel_angle_rad])
                && m.speed_mps.abs() < 100.0
                && m.road_wheel_angle_rad.abs() < 1.5
        }
        Input::Gnss(m) => {
            finite(&[m.lat_deg, m.lon_deg, m.alt_m])
                && finite(&m.velocity_enu)
                && finite(&m.position_std_enu)
                && m.lat_deg.abs() <= 90.0
                && m.lon_deg.abs() <= 180.0
                && m.position_std_enu.iter().all(|s| *s >= 0.0)
                && m.velocity_std >= 0.0
                && m.velocity_std.is_finite()
        }
        Input::Ins(m) => {
            finite(&[
                m.lat_deg,
                m.lon_deg,
                m.alt_m,
                m.position_std,
                m.velocity_std,
            ]) && finite(&m.ypr)
                && finite(&m.velocity_enu)
                && finite(&m.attitude_std_rpy)
                && m.lat_deg.abs() <= 90.0
                && m.lon_deg.abs() <= 180.0
                && m.position_std >= 0.0
        }
    }
}
