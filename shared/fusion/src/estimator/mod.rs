//! The estimator: measurements in, poses out. Deterministic — no clock, no I/O: time is the
//! measurements' own (`header.host_mono_ns` minus the configured latency).
//!
//! Each input is applied at its own timestamp. An input older than the newest one but within
//! `history_s` rolls the filter back to the snapshot before it and re-applies what followed
//! ([`timeline`]); older inputs are rejected and counted.
//!
//! The parts:
//! * this module: the public [`Estimator`], input validation and timing, and the handlers that
//!   decide *when* each measurement is applied;
//! * `policy`: the mode, standstill and re-anchoring rules;
//! * `filter`: the filter chosen once by `dimensions` (planar or 3D) and what each update
//!   does to it (`planar_updates`, `spatial_updates`);
//! * `output`: the pose, its flags and input times;
//! * `timeline`: the roll-back history, generic over what it snapshots;
//! * `stats`: the counters.

mod adapt;
mod filter;
mod output;
mod planar_updates;
mod policy;
mod spatial_updates;
mod stats;
mod timeline;

pub use stats::{Stats, UpdateStats};

use crate::config::{Dimensions, FusionConfig, ModeSetting, chi2_quantile};
use crate::ekf::{Cov, Ekf, Limits, ProcessNoise, UpdateOutcome};
use crate::stationary::{Stationary, StationaryConfig};
use crate::strapdown::{ImuNoise, Strapdown};
use adapt::{InsErrorBound, NoiseScale};
use filter::{Ctx, Filter, Fix, Kind, Noise, Start};
use nalgebra::Vector3;
use stats::record;
use timeline::{Replay, Timeline};
use trolley_clock::SensorClock;
use trolley_geo::Datum;
use trolley_msgs::{
    GnssFix, GnssFixType, ImuSample, Input, InsMode, InsSolution, Pose, PoseMode, VehicleState,
    gnss_valid, imu_valid, ins_flags, ins_valid, pose_flags, vehicle_flags, vehicle_signal,
};

/// Everything a measurement can change (snapshotted for roll-back).
#[derive(Debug, Clone, PartialEq)]
struct Core {
    /// The filter, once initialised.
    filter: Option<Filter>,
    /// The newest IMU sample, corrected: (time, specific force at the reference point, rate).
    imu: Option<(u64, [f64; 3], [f64; 3])>,
    t: u64,
    datum: Option<Datum>,
    stationary: Stationary,
    last_input: [Option<u64>; 4],
    last_seq: [u64; 4],
    last_host: [u64; 4],
    /// (`seq`, receipt `host_mono_ns`) of the newest input accepted per source, before the
    /// sensor clock placed it: what the pose reports as `input_host_mono_ns` (latency probes
    /// measure from the receipt, not from the sensor instant).
    last_receipt: [(u64, u64); 4],
    last_ins_fused: Option<u64>,
    /// The INS's white noise as its innovations show it, a multiple of `ins_white_sigma_m`.
    ins_noise: NoiseScale,
    /// How far the INS's error may range now (from its PosU).
    ins_error_bound: InsErrorBound,
    /// The INS error's σ per axis now, m (≥ `ins_error_sigma_m`).
    ins_error_sigma: f64,
    ins_usable_at: Option<u64>,
    gnss_usable_at: Option<u64>,
    reject_run_since: Option<u64>,
    last_reanchor: Option<u64>,
    last_gnss_rejected: bool,
    last_ins_rejected: bool,
    last_speed: Option<(u64, f64)>,
    pending_heading: Option<f64>,
    /// Before initialisation without a heading source: where the GNSS track started
    /// (time, ENU) and the gyro's yaw change since, rad.
    track: Option<(u64, [f64; 2], f64)>,
    last_imu_t: Option<u64>,
    mode: PoseMode,
    stats: Stats,
}

/// A snapshot every this many inputs (a roll-back re-applies at most this many extra inputs).
const SNAPSHOT_EVERY: usize = 8;

/// How long (of their own timeline) inputs must keep arriving far ahead of the filter, with
/// nothing in between at the filter's time, before the filter follows them, ns.
const FOLLOW_AHEAD_AFTER_NS: u64 = 500_000_000;

/// The configuration, the noise derived from it, and the state the inputs change.
#[derive(Debug, Clone)]
struct Engine {
    cfg: FusionConfig,
    kind: Kind,
    noise: Noise,
    gates: [f64; 4],
    core: Core,
}

/// The estimator.
#[derive(Debug, Clone)]
pub struct Estimator {
    engine: Engine,
    /// Inputs of the last `history_s`, oldest first, with sparse snapshots of the core.
    timeline: Timeline<Core, Input>,
    /// Inputs far ahead of the filter, as a run: (first, last) time of validity, ns.
    ahead: Option<(u64, u64)>,
    /// The VN-300's clock on the host's (IMU, INS and GNSS at their sensor instants).
    clock: SensorClock,
}

impl Estimator {
    /// An estimator with `cfg` (validate it first).
    pub fn new(cfg: FusionConfig) -> Self {
        Estimator {
            engine: Engine::new(cfg),
            timeline: Timeline::new(SNAPSHOT_EVERY),
            ahead: None,
            clock: SensorClock::default(),
        }
    }

    /// The configuration it runs with.
    pub fn config(&self) -> &FusionConfig {
        &self.engine.cfg
    }

    /// Counters.
    pub fn stats(&self) -> &Stats {
        &self.engine.core.stats
    }

    /// The innovations' log-likelihood since the filter started (zero before).
    pub fn likelihood(&self) -> crate::ekf::Likelihood {
        self.engine.likelihood()
    }

    /// The χ² gate of a `dim`-dimensional update (a gated-out innovation counts at it).
    pub(crate) fn gate(&self, dim: usize) -> f64 {
        self.engine.gates[dim.min(3)]
    }

    /// The current mode.
    pub fn mode(&self) -> PoseMode {
        self.engine.core.mode
    }

    /// The datum, once known.
    pub fn datum(&self) -> Option<Datum> {
        self.engine.core.datum
    }

    /// Filter time, ns (the newest input's time).
    pub fn time(&self) -> u64 {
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

    /// The input's time of validity: host receive time minus the configured latency (offline
    /// replays order their inputs by it, so that nothing has to be rolled back).
    pub fn validity_time(&self, input: &Input) -> u64 {
        self.engine.time_of(input)
    }

    /// A vehicle report whose speed and steering have different latencies, as two inputs
    /// ([`FusionConfig::split`]).
    pub fn split(&self, input: &Input) -> (Input, Option<Input>) {
        self.engine.cfg.split(input)
    }

    /// Inputs as an offline replay applies them: vehicle reports split into their speed and
    /// steering parts ([`Estimator::split`]), ordered by (time of validity, source priority),
    /// so that nothing has to be rolled back (the result equals the live order's).
    ///
    /// The VN-300's messages are ordered by their sensor instants (the clock mapping run over
    /// them in receipt order, as live); the returned inputs keep their receipt stamps, which
    /// [`Estimator::push`] maps the same way.
    pub fn replay_order<'a>(&self, inputs: impl IntoIterator<Item = &'a Input>) -> Vec<Input> {
        let mut order: Vec<(u64, Input)> = Vec::new();
        for i in inputs {
            let (a, b) = self.split(i);
            order.push((0, a));
            order.extend(b.map(|b| (0, b)));
        }
        let mut clock = self.clock.clone();
        let mut by_receipt: Vec<usize> = (0..order.len()).collect();
        // Receipt order; within one receipt (a burst read at once), the sensor's own order —
        // as the driver read the packets.
        by_receipt.sort_by_key(|&k| {
            let h = order[k].1.header();
            (h.host_mono_ns, h.sensor_time_ns)
        });
        for k in by_receipt {
            let mapped = clock.place(self.engine.cfg.sensor_clock, &order[k].1);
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
        let input = &self.clock.place(self.engine.cfg.sensor_clock, input);
        let src = input.source();
        self.engine.core.stats.received[src] += 1;
        if !valid(input) {
            self.engine.core.stats.invalid[src] += 1;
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
            self.engine.core.last_receipt[src] = receipt;
        }
        accepted
    }

    /// The pose predicted to `t` ns (the newest input's time when `t` is older), at the
    /// configured output point. `None` before initialisation.
    pub fn pose_at(&self, t: u64) -> Option<Pose> {
        self.engine.pose_at(t)
    }

    /// The pose as `trolley-estimator` publishes it at host CLOCK_MONOTONIC `mono_ns` /
    /// CLOCK_REALTIME `real_ns` (the live service and the replay of its record use this one
    /// function): predicted to `mono_ns`, stamped with both clocks, flagged while
    /// initialising.
    pub fn publication(&self, mono_ns: u64, real_ns: u64) -> Option<Pose> {
        let mut pose = self.pose_at(mono_ns)?;
        pose.header.host_mono_ns = mono_ns;
        // The real time of the pose's instant (the filter runs on the monotonic clock).
        pose.header.host_real_ns =
            real_ns.saturating_sub(mono_ns.saturating_sub(pose.header.sensor_time_ns));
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
        let lead = (self.engine.cfg.max_lead_s * 1e9) as u64;
        if now > 0 && t > now.saturating_add(lead) {
            // One stamp far ahead is a fault; the whole stream ahead for a while is a gap of
            // every sensor (or a clock step): follow it, dropping the history behind.
            let (first, last) = match self.ahead {
                Some((f, l)) if t.abs_diff(l) <= lead => (f, l.max(t)),
                _ => (t, t),
            };
            if last - first < FOLLOW_AHEAD_AFTER_NS {
                self.ahead = Some((first, last));
                self.engine.core.stats.from_future[src] += 1;
                return false;
            }
            self.ahead = None;
            self.timeline.clear();
            self.engine.core.stats.time_jumps += 1;
        } else {
            self.ahead = None;
        }
        let window = (self.engine.cfg.history_s * 1e9) as u64;
        if self.engine.initialized() && t + window < self.engine.core.t {
            self.engine.core.stats.too_old[src] += 1;
            return false;
        }
        self.timeline
            .insert(&mut self.engine, t, input.priority(), *input);
        self.timeline.forget_older_than(self.engine.core.t, window);
        true
    }
}

impl Replay<Input> for Engine {
    type Snapshot = Core;

    fn snapshot(&self) -> Core {
        self.core.clone()
    }

    /// Update statistics come from the snapshot (the re-applied inputs count again); arrival
    /// counters and receipts are kept, and the roll-back is counted.
    fn restore(&mut self, snapshot: Core) {
        let (now, receipts) = (self.core.stats, self.core.last_receipt);
        self.core = snapshot;
        self.core.stats.keep_arrivals(&now);
        // Receipts are arrival order too: a roll-back for a late vehicle report must not make
        // the newest IMU sample look unreceived (the pose would report its placed instant).
        self.core.last_receipt = receipts;
        self.core.stats.rolled_back += 1;
    }

    fn apply(&mut self, t: u64, input: &Input) {
        Engine::apply(self, t, input);
    }
}

impl Engine {
    /// The innovations' log-likelihood since the filter started (zero before).
    fn likelihood(&self) -> crate::ekf::Likelihood {
        self.core
            .filter
            .as_ref()
            .map_or_else(Default::default, Filter::likelihood)
    }

    /// An INS unusable this long (s) comes back with an error the filter no longer knows.
    const INS_GAP_S: f64 = 1.0;

    fn new(cfg: FusionConfig) -> Self {
        let datum = match (cfg.datum_lat_deg, cfg.datum_lon_deg) {
            (Some(la), Some(lo)) => Some(Datum::new(la, lo, cfg.datum_alt_m.unwrap_or(0.0))),
            _ => None,
        };
        let st = StationaryConfig {
            speed: cfg.stationary_speed,
            gyro: cfg.stationary_gyro,
            accel_std: cfg.stationary_accel_std,
            dwell_ns: (cfg.stationary_dwell_s * 1e9) as u64,
            moving_speed: cfg.moving_speed,
        };
        let noise = Noise {
            planar: ProcessNoise {
                accel: cfg.q_accel,
                yaw_accel: cfg.q_yaw_accel,
                gyro_bias: cfg.q_gyro_bias,
                position: cfg.q_position,
                speed_scale: cfg.q_speed_scale,
                steer_offset: cfg.q_steer_offset,
                ins_error: cfg.ins_error(),
            },
            spatial: ImuNoise {
                accel: cfg.imu_accel_noise,
                gyro: cfg.imu_gyro_noise,
                accel_bias: cfg.q_accel_bias,
                gyro_bias: cfg.q_gyro_bias,
                position: cfg.q_position,
                speed_scale: cfg.q_speed_scale,
                steer_offset: cfg.q_steer_offset,
                ins_error: cfg.ins_error(),
            },
            lim: Limits {
                max_variance: cfg.max_variance,
                min_variance: 1e-12,
            },
        };
        Engine {
            kind: if cfg.dimensions == Dimensions::Spatial {
                Kind::Spatial
            } else {
                Kind::Planar
            },
            noise,
            gates: [
                0.0,
                chi2_quantile(1, cfg.gate_p),
                chi2_quantile(2, cfg.gate_p),
                chi2_quantile(3, cfg.gate_p),
            ],
            core: Core {
                filter: None,
                imu: None,
                t: 0,
                datum,
                stationary: Stationary::new(st),
                last_input: [None; 4],
                last_seq: [0; 4],
                last_host: [0; 4],
                last_receipt: [(u64::MAX, 0); 4],
                last_ins_fused: None,
                ins_usable_at: None,
                gnss_usable_at: None,
                reject_run_since: None,
                last_reanchor: None,
                ins_noise: NoiseScale::default(),
                ins_error_bound: InsErrorBound::default(),
                ins_error_sigma: cfg.ins_error_sigma_m,
                last_gnss_rejected: false,
                last_ins_rejected: false,
                last_speed: None,
                pending_heading: None,
                track: None,
                last_imu_t: None,
                mode: PoseMode::Initializing,
                stats: Stats::default(),
            },
            cfg,
        }
    }

    fn initialized(&self) -> bool {
        self.core.filter.is_some()
    }

    fn time_of(&self, input: &Input) -> u64 {
        self.cfg.validity_time(input)
    }

    /// The newest IMU sample when it is fresh at `t` (ns): (force, rate), body FLU.
    fn fresh_imu(&self, t: u64) -> Option<([f64; 3], [f64; 3])> {
        let timeout = (self.cfg.input_timeout_s * 1e9) as u64;
        self.core
            .imu
            .filter(|(ti, _, _)| t.saturating_sub(*ti) <= timeout)
            .map(|(_, f, w)| (f, w))
    }

    /// The update context at `t` ns.
    fn ctx(&self, t: u64) -> Ctx<'_> {
        Ctx {
            cfg: &self.cfg,
            noise: &self.noise,
            gates: &self.gates,
            imu: self.fresh_imu(t),
            stationary: self.core.stationary.is_stationary(),
            ins_error_sigma: self.core.ins_error_sigma,
        }
    }

    /// Runs `f` on the filter (when initialised) with the update context at the filter's time
    /// and the counters.
    fn update<R>(&mut self, f: impl FnOnce(&mut Filter, &Ctx<'_>, &mut Stats) -> R) -> Option<R> {
        let ctx = Ctx {
            cfg: &self.cfg,
            noise: &self.noise,
            gates: &self.gates,
            imu: self.fresh_imu(self.core.t),
            stationary: self.core.stationary.is_stationary(),
            ins_error_sigma: self.core.ins_error_sigma,
        };
        let filter = self.core.filter.as_mut()?;
        Some(f(filter, &ctx, &mut self.core.stats))
    }

    fn apply(&mut self, t: u64, input: &Input) {
        let src = input.source();
        let c = &mut self.core;
        c.last_input[src] = Some(t);
        c.last_seq[src] = input.header().seq;
        c.last_host[src] = input.header().host_mono_ns;
        // Predict to the input's time (never backwards; long gaps clamped), the strapdown
        // filter with the IMU sample fresh at that time.
        if self.initialized() && t > self.core.t {
            let mut dt = (t - self.core.t) as f64 * 1e-9;
            if dt > self.cfg.max_dt_s {
                dt = self.cfg.max_dt_s;
                self.core.stats.dt_clamped += 1;
            }
            let imu = self.fresh_imu(t);
            let stationary = self.core.stationary.is_stationary();
            let ctx = Ctx {
                cfg: &self.cfg,
                noise: &self.noise,
                gates: &self.gates,
                imu,
                stationary,
                ins_error_sigma: self.core.ins_error_sigma,
            };
            if let Some(f) = self.core.filter.as_mut() {
                f.predict(dt, &ctx);
            }
        }
        self.core.t = self.core.t.max(t);
        self.freeze_position(self.core.stationary.is_stationary());
        match input {
            Input::Imu(m) => self.on_imu(t, m),
            Input::Vehicle(m) => self.on_vehicle(t, m),
            Input::Gnss(m) => self.on_gnss(t, m),
            Input::Ins(m) => self.on_ins(t, m),
        }
        self.select_mode(t);
        if self.core.stationary.is_stationary() {
            self.freeze_position(true);
            // Zero velocity only while the wheels say so: in the detector's hysteresis band the
            // cart is already rolling, and a ZUPT there leaves the filter's speed behind (the 3D
            // filter then blames the wheel-speed scale).
            if self.wheels_stand() {
                self.update(|f, ctx, st| f.zero_motion(ctx, st));
            }
        }
        if self.core.filter.as_ref().is_some_and(|f| !f.is_finite()) {
            // Never publish NaN: start over from the next absolute fix.
            self.core.filter = None;
        }
    }

    fn freeze_position(&mut self, on: bool) {
        if let Some(f) = self.core.filter.as_mut() {
            f.freeze_position(on);
        }
    }

    fn on_imu(&mut self, t: u64, m: &ImuSample) {
        let (accel, gyro) = self.cfg.correct_imu(m.accel, m.gyro);
        self.core.stationary.imu(t, accel, gyro);
        let last = self.core.last_imu_t.replace(t);
        if !self.initialized()
            && m.header.has(imu_valid::GYRO)
            && let (Some((_, _, yaw)), Some(l)) = (self.core.track.as_mut(), last)
        {
            *yaw += gyro[2] * (t.saturating_sub(l) as f64 * 1e-9).min(0.1);
        }
        match self.kind {
            Kind::Spatial => {
                if m.header.has(imu_valid::GYRO) && m.header.has(imu_valid::ACCEL) {
                    self.store_control(t, accel, gyro);
                }
            }
            Kind::Planar => {
                if m.header.has(imu_valid::GYRO) {
                    self.update(|f, ctx, st| f.gyro(ctx, st, gyro[2]));
                }
            }
        }
    }

    /// Stores a corrected IMU sample as the 3D filter's control input, moved to the reference
    /// point: the centripetal acceleration of the IMU's lever arm, ω × (ω × r), removed (the
    /// angular acceleration term ω̇ × r is not: differencing the gyro would add more noise than
    /// it removes).
    fn store_control(&mut self, t: u64, accel: [f64; 3], gyro: [f64; 3]) {
        let bias = self
            .core
            .filter
            .as_ref()
            .map_or([0.0; 3], Filter::imu_gyro_bias);
        let w = Vector3::from(gyro) - Vector3::from(bias);
        let r = Vector3::from(self.cfg.imu_lever_arm_m);
        let f = Vector3::from(accel) - w.cross(&w.cross(&r));
        self.core.imu = Some((t, [f[0], f[1], f[2]], gyro));
    }

    /// A vehicle report: the speed update and/or (when the report carries the steering) the
    /// bicycle constraint; [`Estimator::split`] may have separated the two.
    fn on_vehicle(&mut self, t: u64, m: &VehicleState) {
        let speed_ok = m.header.valid & (1 << vehicle_signal::SPEED) != 0
            && m.stale & (1 << vehicle_signal::SPEED) == 0
            && m.flags & vehicle_flags::SPEED_VALID != 0;
        if speed_ok {
            self.core.stationary.speed(t, m.speed_mps);
            self.core.last_speed = Some((t, m.speed_mps));
        }
        let steering_ok = m.header.valid & (1 << vehicle_signal::STEERING) != 0
            && m.stale & (1 << vehicle_signal::STEERING) == 0;
        self.update(|f, ctx, st| f.vehicle(ctx, st, m, speed_ok, steering_ok));
    }

    fn ensure_datum(&mut self, lat: f64, lon: f64, alt: f64) -> Datum {
        *self
            .core
            .datum
            .get_or_insert_with(|| Datum::new(lat, lon, alt))
    }

    /// Position update of a point at `arm` (body x, y, z from the rear axle) measured at `z`
    /// (ENU) with σ `sigma` (m), counted as INS or GNSS; then the re-anchoring rule.
    fn position_update(
        &mut self,
        z: [f64; 3],
        sigma: [f64; 3],
        arm: [f64; 3],
        fix: Fix,
        t: u64,
    ) -> UpdateOutcome {
        let before = self.likelihood().log_sum;
        let (out, dims) = self
            .update(|f, ctx, _| (f.position(ctx, fix, z, sigma, arm), f.position_dims()))
            .unwrap_or((UpdateOutcome::Singular, 2));
        let gained = self.likelihood().log_sum - before;
        let stats = match fix {
            Fix::Ins => &mut self.core.stats.ins,
            Fix::Gnss => &mut self.core.stats.gnss_pos,
        };
        record(stats, out, dims);
        stats.log_likelihood += gained;
        self.after_absolute(out, z, sigma, arm, fix, t);
        out
    }

    /// Starts the filter at `t` ns from `start` (the newest wheel speed and specific force
    /// filled in here).
    fn initialize(&mut self, t: u64, start: Start) {
        let start = Start {
            speed: self.core.last_speed.map_or(0.0, |(_, v)| v),
            force: self.core.imu.map(|(_, f, _)| f),
            ins_error_sigma: self.cfg.ins_error_sigma_m,
            ..start
        };
        self.core.filter = Some(Filter::start(self.kind, &start));
        self.core.t = self.core.t.max(t);
    }

    fn on_gnss(&mut self, t: u64, m: &GnssFix) {
        let usable = m.header.has(gnss_valid::POSITION)
            && m.header.has(gnss_valid::FIX)
            && m.fix_type >= self.cfg.gnss_min_fix
            && GnssFixType::has_position(m.fix_type);
        // Only receiver A carries the full solution in the golf-cart configuration.
        if !usable || m.header.source != 1 {
            return;
        }
        self.core.gnss_usable_at = Some(t);
        let datum = self.ensure_datum(m.lat_deg, m.lon_deg, m.alt_m);
        let enu = datum.to_enu(m.lat_deg, m.lon_deg, m.alt_m);
        let floor = self.cfg.gnss_pos_sigma_floor;
        let sigma = if m.header.has(gnss_valid::POSITION_STD) {
            [
                m.position_std_enu[0].max(floor),
                m.position_std_enu[1].max(floor),
                m.position_std_enu[2].max(floor),
            ]
        } else {
            [2.5, 2.5, 4.0]
        };
        let [ax, ay] = self.cfg.gnss_lever_arm_m;
        let arm = [ax, ay, self.cfg.gnss_lever_arm_up_m];
        let moving_course = (m.header.has(gnss_valid::VELOCITY)
            && m.velocity_enu[0].hypot(m.velocity_enu[1]) > 1.5)
            .then(|| m.velocity_enu[1].atan2(m.velocity_enu[0]));
        if !self.initialized() {
            if let Some(h) = self.core.pending_heading.take().or(moving_course) {
                self.initialize(t, Start::new(enu, sigma, arm, (h, 0.2)));
            } else if let Some(heading) = self.track_heading([enu[0], enu[1]], t) {
                self.initialize(t, Start::new(enu, sigma, arm, heading));
            }
            return;
        }
        if !self.gnss_in_use(t) {
            return;
        }
        if self.core.stationary.is_stationary() {
            self.core.stats.held_at_rest += 1;
            return;
        }
        self.position_update(enu, sigma, arm, Fix::Gnss, t);
        if m.header.has(gnss_valid::VELOCITY) {
            let sv = if m.header.has(gnss_valid::VELOCITY_STD) {
                m.velocity_std.max(self.cfg.gnss_vel_sigma_floor)
            } else {
                0.2
            };
            self.update(|f, ctx, st| f.gnss_velocity(ctx, st, m.velocity_enu, sv, arm));
        }
    }

    fn on_ins(&mut self, t: u64, m: &InsSolution) {
        let has_att = m.header.has(ins_valid::ATTITUDE);
        let tracking = m.header.has(ins_valid::STATUS)
            && InsMode::from_status(m.status_raw) == InsMode::Tracking
            && m.status_flags & ins_flags::GNSS_FIX != 0;
        let compass = has_att && m.status_flags & ins_flags::GNSS_COMPASS != 0;
        let yaw_sigma = if m.header.has(ins_valid::ATTITUDE_STD) {
            m.attitude_std_rpy[2].max(self.cfg.yaw_sigma_floor)
        } else {
            2f64.to_radians()
        };
        if !self.initialized() {
            if has_att {
                self.core.pending_heading = Some(m.ypr[0]);
            }
            if tracking
                && has_att
                && m.header.has(ins_valid::POSITION)
                && self.cfg.mode != ModeSetting::Raw
            {
                let datum = self.ensure_datum(m.lat_deg, m.lon_deg, m.alt_m);
                let enu = datum.to_enu(m.lat_deg, m.lon_deg, m.alt_m);
                let sigma = m.position_std.max(self.cfg.ins_pos_sigma_floor);
                let start = Start {
                    tilt: Some((m.ypr[2], m.ypr[1])),
                    ..Start::new(enu, [sigma; 3], self.ins_arm(), (m.ypr[0], yaw_sigma))
                };
                self.initialize(t, start);
            }
            return;
        }
        let ins_mode = self.cfg.mode == ModeSetting::Ins || self.cfg.mode == ModeSetting::Auto;
        if tracking && ins_mode && m.header.has(ins_valid::POSITION) {
            let since = self
                .core
                .ins_usable_at
                .map(|u| t.saturating_sub(u) as f64 * 1e-9);
            self.core.ins_usable_at = Some(t);
            if m.header.has(ins_valid::POSITION_STD) {
                self.core.ins_error_sigma = self.core.ins_error_bound.observe(
                    m.position_std,
                    since.unwrap_or(0.0),
                    self.cfg.ins_error_sigma_m,
                );
            }
            // Back after a gap (an outage, a restart): what the INS's error is now is unknown.
            if since.is_none_or(|s| s > Self::INS_GAP_S) {
                let sigma = self.core.ins_error_sigma;
                self.update(|f, _, _| f.restart_ins_error(sigma));
            }
            // The INS's slowly varying error is a state of the filter, so every sample may be
            // fused with its white noise alone (at most `ins_rate_hz`).
            let period = (1e9 / self.cfg.ins_rate_hz) as u64;
            if self
                .core
                .last_ins_fused
                .is_some_and(|l| t.saturating_sub(l) < period)
            {
                return;
            }
            self.core.last_ins_fused = Some(t);
            let datum = self.ensure_datum(m.lat_deg, m.lon_deg, m.alt_m);
            let enu = datum.to_enu(m.lat_deg, m.lon_deg, m.alt_m);
            let sp =
                self.cfg.ins_white_sigma_m * self.cfg.ins_inflation * self.core.ins_noise.factor();
            let arm = self.ins_arm();
            if self.core.stationary.is_stationary() {
                // The pose is held; the INS's motion is its own error.
                let out = self.update(|f, ctx, _| f.ins_error_at_rest(ctx, enu, [sp; 3], arm));
                if let Some(out) = out {
                    self.core.ins_noise.observe(out, 2);
                }
                self.core.stats.held_at_rest += 1;
                return;
            }
            let out = self.position_update(enu, [sp; 3], arm, Fix::Ins, t);
            let dims = self.core.filter.as_ref().map_or(2, Filter::position_dims);
            self.core.ins_noise.observe(out, dims);
            if matches!(out, UpdateOutcome::Applied(_)) {
                if has_att {
                    self.update(|f, ctx, st| f.ins_attitude(ctx, st, m, yaw_sigma));
                }
                if self.cfg.ins_velocity && m.header.has(ins_valid::VELOCITY) {
                    let sv = if m.header.has(ins_valid::VELOCITY_STD) {
                        m.velocity_std.max(self.cfg.ins_vel_sigma_floor)
                    } else {
                        0.2
                    };
                    // The VN-300's velocity is that of its IMU.
                    let imu_arm = self.cfg.imu_lever_arm_m;
                    self.update(|f, ctx, st| f.ins_velocity(ctx, st, m.velocity_enu, sv, imu_arm));
                }
            }
        } else if compass
            && !self.core.stationary.is_stationary()
            && (self.cfg.mode == ModeSetting::Raw || self.core.mode == PoseMode::Raw)
        {
            // Dual-antenna heading in raw mode.
            self.update(|f, ctx, st| f.compass(ctx, st, m.ypr[0], yaw_sigma * yaw_sigma));
        }
    }

    /// The VN-300's position in the body frame from the reference point, m.
    fn ins_arm(&self) -> [f64; 3] {
        let [x, y] = self.cfg.ins_lever_arm_m;
        [x, y, self.cfg.ins_lever_arm_up_m]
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
