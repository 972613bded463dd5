//! The estimator: measurements in, poses out. Deterministic — no clock, no I/O: time is the
//! measurements' own (`header.host_mono_ns` minus the configured latency).
//!
//! Each input is applied at its own timestamp. An input older than the newest one but within
//! `history_s` rolls the filter back to the snapshot before it and re-applies what followed;
//! older inputs are rejected and counted.
//!
//! With `dimensions = 3` the same logic drives the strapdown filter ([`crate::strapdown`]);
//! its handlers are in `three_d`.

mod three_d;

use crate::config::{FusionConfig, ModeSetting, chi2_quantile};
use crate::ekf::{
    BG, Cov, DO, E, Ekf, Kalman, Limits, N, NO, ProcessNoise, SC, State, TH, UpdateOutcome, V, W,
};
use crate::stationary::{Stationary, StationaryConfig};
use crate::strapdown::{ImuNoise, Strapdown};
use nalgebra::{SMatrix, SVector};
use std::collections::VecDeque;
use trolley_geo::Datum;
use trolley_geo::wrap;
use trolley_msgs::{
    GnssFix, GnssFixType, ImuSample, Input, InsMode, InsSolution, Pose, PoseMode, VehicleState,
    gnss_valid, imu_valid, ins_flags, ins_valid, pose_flags, pose_inputs, vehicle_flags,
    vehicle_signal,
};

/// Per measurement type: applied, rejected, normalised innovation statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    /// Applied.
    pub applied: u64,
    /// Rejected by the gate.
    pub rejected: u64,
    /// Skipped (S not positive definite).
    pub singular: u64,
    /// Sum of d² of the applied updates.
    pub nis_sum: f64,
    /// Measurement dimension.
    pub dim: usize,
}

impl UpdateStats {
    /// Average NIS of the applied updates (≈ `dim` when the noise model is right).
    pub fn nis_mean(&self) -> f64 {
        if self.applied == 0 {
            0.0
        } else {
            self.nis_sum / self.applied as f64
        }
    }
}

/// Counters.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Stats {
    /// Inputs received per source (`pose_inputs` order).
    pub received: [u64; 4],
    /// Inputs refused for non-finite or invalid values, per source.
    pub invalid: [u64; 4],
    /// Inputs older than the history window, per source.
    pub too_old: [u64; 4],
    /// Inputs more than `max_lead_s` ahead of the filter (a clock or stamp fault), per source.
    pub from_future: [u64; 4],
    /// Times the whole input stream moved ahead and the filter followed it.
    pub time_jumps: u64,
    /// Inputs merged by rolling back.
    pub rolled_back: u64,
    /// Prediction steps clamped to `max_dt_s`.
    pub dt_clamped: u64,
    /// Re-anchors after a run of rejections.
    pub reanchors: u64,
    /// Gyro updates.
    pub gyro: UpdateStats,
    /// Speed updates.
    pub speed: UpdateStats,
    /// Bicycle yaw-rate updates.
    pub bicycle: UpdateStats,
    /// GNSS position updates.
    pub gnss_pos: UpdateStats,
    /// GNSS velocity updates.
    pub gnss_vel: UpdateStats,
    /// INS position + yaw updates.
    pub ins: UpdateStats,
    /// Compass yaw updates (mode raw).
    pub compass: UpdateStats,
    /// Zero-velocity / zero-rate updates.
    pub zupt: UpdateStats,
    /// Non-holonomic constraint updates (3D filter: lateral and vertical body speed).
    pub nhc: UpdateStats,
    /// INS attitude updates (3D filter in mode `ins`: roll, pitch, yaw).
    pub attitude: UpdateStats,
    /// Absolute fixes held back at standstill (position kept).
    pub held_at_rest: u64,
}

/// Everything a measurement can change (snapshotted for roll-back).
#[derive(Debug, Clone, PartialEq)]
struct Core {
    ekf: Option<Ekf>,
    /// The 3D filter (`dimensions = 3`; then `ekf` stays `None`).
    sd: Option<Strapdown>,
    /// The newest IMU sample, corrected: (time, specific force at the reference point, rate).
    imu: Option<(u64, [f64; 3], [f64; 3])>,
    t: u64,
    datum: Option<Datum>,
    stationary: Stationary,
    last_input: [Option<u64>; 4],
    last_seq: [u64; 4],
    last_host: [u64; 4],
    last_ins_fused: Option<u64>,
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

/// One remembered input.
#[derive(Debug, Clone)]
struct Entry {
    t: u64,
    input: Input,
    /// The core before this input was applied (every `SNAPSHOT_EVERY`th entry).
    before: Option<Box<Core>>,
}

/// The estimator.
#[derive(Debug, Clone)]
pub struct Estimator {
    cfg: FusionConfig,
    q: ProcessNoise,
    q3: ImuNoise,
    lim: Limits,
    gates: [f64; 4],
    core: Core,
    /// Inputs of the last `history_s`, oldest first, every [`SNAPSHOT_EVERY`]th with the
    /// filter state before it.
    history: VecDeque<Entry>,
    since_snapshot: usize,
    /// Inputs far ahead of the filter, as a run: (first, last) time of validity, ns.
    ahead: Option<(u64, u64)>,
}

/// How long (of their own timeline) inputs must keep arriving far ahead of the filter, with
/// nothing in between at the filter's time, before the filter follows them, ns.
const FOLLOW_AHEAD_AFTER_NS: u64 = 500_000_000;

impl Estimator {
    /// An estimator with `cfg` (validate it first).
    pub fn new(cfg: FusionConfig) -> Self {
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
        Estimator {
            q: ProcessNoise {
                accel: cfg.q_accel,
                yaw_accel: cfg.q_yaw_accel,
                gyro_bias: cfg.q_gyro_bias,
                position: cfg.q_position,
                speed_scale: cfg.q_speed_scale,
                steer_offset: cfg.q_steer_offset,
            },
            q3: ImuNoise {
                accel: cfg.imu_accel_noise,
                gyro: cfg.imu_gyro_noise,
                accel_bias: cfg.q_accel_bias,
                gyro_bias: cfg.q_gyro_bias,
                position: cfg.q_position,
                speed_scale: cfg.q_speed_scale,
                steer_offset: cfg.q_steer_offset,
            },
            lim: Limits {
                max_variance: cfg.max_variance,
                min_variance: 1e-12,
            },
            gates: [
                0.0,
                chi2_quantile(1, cfg.gate_p),
                chi2_quantile(2, cfg.gate_p),
                chi2_quantile(3, cfg.gate_p),
            ],
            core: Core {
                ekf: None,
                sd: None,
                imu: None,
                t: 0,
                datum,
                stationary: Stationary::new(st),
                last_input: [None; 4],
                last_seq: [0; 4],
                last_host: [0; 4],
                last_ins_fused: None,
                ins_usable_at: None,
                gnss_usable_at: None,
                reject_run_since: None,
                last_reanchor: None,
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
            history: VecDeque::new(),
            since_snapshot: 0,
            ahead: None,
        }
    }

    /// The configuration it runs with.
    pub fn config(&self) -> &FusionConfig {
        &self.cfg
    }

    /// Counters.
    pub fn stats(&self) -> &Stats {
        &self.core.stats
    }

    /// The current mode.
    pub fn mode(&self) -> PoseMode {
        self.core.mode
    }

    /// The datum, once known.
    pub fn datum(&self) -> Option<Datum> {
        self.core.datum
    }

    /// Filter time, ns (the newest input's time).
    pub fn time(&self) -> u64 {
        self.core.t
    }

    /// True once the filter has a state.
    pub fn initialized(&self) -> bool {
        self.core.ekf.is_some() || self.core.sd.is_some()
    }

    /// True while stationary.
    pub fn stationary(&self) -> bool {
        self.core.stationary.is_stationary()
    }

    /// The planar filter's state and covariance (tests, diagnostics).
    pub fn filter(&self) -> Option<&Ekf> {
        self.core.ekf.as_ref()
    }

    /// The 3D filter's state and covariance (`dimensions = 3`; tests, diagnostics).
    pub fn strapdown(&self) -> Option<&Strapdown> {
        self.core.sd.as_ref()
    }

    /// The input's time of validity: host receive time minus the configured latency (offline
    /// replays order their inputs by it, so that nothing has to be rolled back).
    pub fn validity_time(&self, input: &Input) -> u64 {
        self.time_of(input)
    }

    /// A vehicle report whose speed and steering have different latencies, as two inputs:
    /// the speed part (steering bit cleared) and the steering part (speed bit cleared), each
    /// applied at its own time of validity. Other inputs come back whole.
    pub fn split(&self, input: &Input) -> (Input, Option<Input>) {
        let (speed, steering) = (1 << vehicle_signal::SPEED, 1 << vehicle_signal::STEERING);
        match input {
            Input::Vehicle(m)
                if m.header.valid & speed != 0
                    && m.header.valid & steering != 0
                    && self.cfg.speed_latency_s != self.cfg.steering_latency_s =>
            {
                let (mut a, mut b) = (*m, *m);
                a.header.valid &= !steering;
                b.header.valid &= !speed;
                (Input::Vehicle(a), Some(Input::Vehicle(b)))
            }
            _ => (*input, None),
        }
    }

    /// Inputs as an offline replay applies them: vehicle reports split into their speed and
    /// steering parts ([`Estimator::split`]), ordered by (time of validity, source priority),
    /// so that nothing has to be rolled back (the result equals the live order's).
    pub fn replay_order<'a>(&self, inputs: impl IntoIterator<Item = &'a Input>) -> Vec<Input> {
        let mut order: Vec<Input> = Vec::new();
        for i in inputs {
            let (a, b) = self.split(i);
            order.push(a);
            order.extend(b);
        }
        order.sort_by_key(|i| (self.validity_time(i), i.priority()));
        order
    }

    fn time_of(&self, input: &Input) -> u64 {
        let latency = match input {
            Input::Vehicle(m) if m.header.valid & (1 << vehicle_signal::SPEED) != 0 => {
                self.cfg.speed_latency_s
            }
            Input::Vehicle(_) => self.cfg.steering_latency_s,
            Input::Gnss(_) => self.cfg.gnss_latency_s,
            _ => 0.0,
        };
        input
            .header()
            .host_mono_ns
            .saturating_sub((latency * 1e9) as u64)
    }

    /// Applies one input. Returns false when it was refused (invalid or too old).
    pub fn push(&mut self, input: &Input) -> bool {
        let src = input.source();
        self.core.stats.received[src] += 1;
        if !valid(input) {
            self.core.stats.invalid[src] += 1;
            return false;
        }
        match self.split(input) {
            (whole, None) => self.push_valid(&whole),
            (speed, Some(steering)) => {
                let a = self.push_valid(&speed);
                self.push_valid(&steering) || a
            }
        }
    }

    /// Applies one validated input at its time of validity (rolling back if it is late).
    fn push_valid(&mut self, input: &Input) -> bool {
        let src = input.source();
        let t = self.time_of(input);
        let lead = (self.cfg.max_lead_s * 1e9) as u64;
        if self.core.t > 0 && t > self.core.t.saturating_add(lead) {
            // One stamp far ahead is a fault; the whole stream ahead for a while is a gap of
            // every sensor (or a clock step): follow it, dropping the history behind.
            let (first, last) = match self.ahead {
                Some((f, l)) if t.abs_diff(l) <= lead => (f, l.max(t)),
                _ => (t, t),
            };
            if last - first < FOLLOW_AHEAD_AFTER_NS {
                self.ahead = Some((first, last));
                self.core.stats.from_future[src] += 1;
                return false;
            }
            self.ahead = None;
            self.history.clear();
            self.core.stats.time_jumps += 1;
        } else {
            self.ahead = None;
        }
        let window = (self.cfg.history_s * 1e9) as u64;
        if self.initialized() && t + window < self.core.t {
            self.core.stats.too_old[src] += 1;
            return false;
        }
        let key = (t, input.priority());
        let in_order = self
            .history
            .back()
            .is_none_or(|e| key >= (e.t, e.input.priority()));
        if in_order {
            self.apply_and_record(t, *input);
        } else {
            // Late: restore the newest snapshot at or before the insertion point, then re-apply
            // what followed it with this input in its place (time, then source priority).
            let idx = self
                .history
                .iter()
                .position(|e| (e.t, e.input.priority()) > key)
                .unwrap_or(self.history.len());
            let j = (0..idx.min(self.history.len().saturating_sub(1)) + 1)
                .rev()
                .find(|&k| self.history[k].before.is_some())
                .unwrap_or(0);
            let mut redo: Vec<Entry> = self.history.drain(j..).collect();
            let now = self.core.stats;
            if let Some(snap) = redo.first_mut().and_then(|e| e.before.take()) {
                self.core = *snap;
            }
            // Update statistics come from the snapshot (the re-applied inputs count again);
            // arrival counters are kept.
            let st = &mut self.core.stats;
            (st.received, st.invalid, st.too_old, st.rolled_back) =
                (now.received, now.invalid, now.too_old, now.rolled_back + 1);
            self.since_snapshot = SNAPSHOT_EVERY;
            let late_at = idx - j;
            let mut late = Some((t, *input));
            for (k, e) in redo.into_iter().enumerate() {
                if k == late_at
                    && let Some((lt, li)) = late.take()
                {
                    self.apply_and_record(lt, li);
                }
                self.apply_and_record(e.t, e.input);
            }
            if let Some((lt, li)) = late {
                self.apply_and_record(lt, li);
            }
        }
        // Forget whole blocks older than the window (the oldest entry keeps its snapshot).
        let newest = self.core.t;
        while let Some(k) = self
            .history
            .iter()
            .skip(1)
            .position(|e| e.before.is_some())
            .map(|k| k + 1)
        {
            if self.history[k].t + window < newest {
                self.history.drain(..k);
            } else {
                break;
            }
        }
        true
    }

    fn apply_and_record(&mut self, t: u64, input: Input) {
        let before = if self.history.is_empty() || self.since_snapshot >= SNAPSHOT_EVERY {
            self.since_snapshot = 0;
            Some(Box::new(self.core.clone()))
        } else {
            self.since_snapshot += 1;
            None
        };
        self.apply(t, &input);
        self.history.push_back(Entry { t, input, before });
    }

    fn apply(&mut self, t: u64, input: &Input) {
        let src = input.source();
        let c = &mut self.core;
        c.last_input[src] = Some(t);
        c.last_seq[src] = input.header().seq;
        c.last_host[src] = input.header().host_mono_ns;
        // Predict to the input's time (never backwards; long gaps clamped).
        if self.initialized() && t > self.core.t {
            let mut dt = (t - self.core.t) as f64 * 1e-9;
            if dt > self.cfg.max_dt_s {
                dt = self.cfg.max_dt_s;
                self.core.stats.dt_clamped += 1;
            }
            if let Some(ekf) = self.core.ekf.as_mut() {
                ekf.predict(dt, &self.q, &self.lim);
            } else {
                let u = self.control(t);
                let sd = self.core.sd.as_mut().expect("initialised");
                sd.predict(dt, &u, &self.q3, &self.lim);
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
                self.zero_motion();
            }
        }
        if self.core.ekf.as_ref().is_some_and(|e| !e.is_finite())
            || self.core.sd.as_ref().is_some_and(|e| !e.is_finite())
        {
            // Never publish NaN: start over from the next absolute fix.
            self.core.ekf = None;
            self.core.sd = None;
        }
    }

    /// The newest wheel speed is below the stationary threshold (the detector's hysteresis
    /// keeps it stationary up to `moving_speed` while the cart starts to roll).
    fn wheels_stand(&self) -> bool {
        self.core
            .last_speed
            .is_none_or(|(_, v)| v.abs() < self.cfg.stationary_speed)
    }

    fn freeze_position(&mut self, on: bool) {
        if let Some(ekf) = self.core.ekf.as_mut() {
            ekf.freeze_position(on);
        }
        if let Some(sd) = self.core.sd.as_mut() {
            sd.freeze_position(on);
        }
    }

    fn fresh(&self, src: usize, t: u64) -> bool {
        self.core.last_input[src]
            .is_some_and(|l| t.saturating_sub(l) as f64 * 1e-9 <= self.cfg.input_timeout_s)
    }

    fn select_mode(&mut self, t: u64) {
        let timeout = (self.cfg.input_timeout_s * 1e9) as u64;
        let ins_ok = self
            .core
            .ins_usable_at
            .is_some_and(|u| t.saturating_sub(u) <= timeout);
        let gnss_ok = self
            .core
            .gnss_usable_at
            .is_some_and(|u| t.saturating_sub(u) <= 2 * timeout);
        self.core.mode = if !self.initialized() {
            PoseMode::Initializing
        } else {
            match self.cfg.mode {
                ModeSetting::Ins if ins_ok => PoseMode::Ins,
                ModeSetting::Raw if gnss_ok => PoseMode::Raw,
                ModeSetting::Auto if ins_ok => PoseMode::Ins,
                ModeSetting::Auto if gnss_ok => PoseMode::Raw,
                _ => PoseMode::DeadReckoning,
            }
        };
    }

    fn gate(&self, dim: usize) -> f64 {
        self.gates[dim.min(3)]
    }

    fn scalar(
        &mut self,
        which: fn(&mut Stats) -> &mut UpdateStats,
        z: f64,
        h: f64,
        hrow: [f64; N],
        r: f64,
        angle: bool,
    ) -> UpdateOutcome {
        let gate = self.gate(1);
        let Some(ekf) = self.core.ekf.as_mut() else {
            return UpdateOutcome::Singular;
        };
        gated(
            ekf,
            which(&mut self.core.stats),
            Measurement {
                z: SVector::from([z]),
                h: SVector::from([h]),
                hm: SMatrix::from_row_slice(&hrow),
                r: SMatrix::from([[r]]),
                angles: if angle { &[0] } else { &[] },
            },
            gate,
            &self.lim,
        )
    }

    /// A scalar update observing state `i` directly (`z` in that state's units, variance
    /// `r`); `angle` wraps the innovation. `Singular` before initialisation.
    fn direct(
        &mut self,
        which: fn(&mut Stats) -> &mut UpdateStats,
        i: usize,
        z: f64,
        r: f64,
        angle: bool,
    ) -> UpdateOutcome {
        let Some(ekf) = self.core.ekf.as_ref() else {
            return UpdateOutcome::Singular;
        };
        let h = ekf.x[i];
        let mut row = [0.0; N];
        row[i] = 1.0;
        self.scalar(which, z, h, row, r, angle)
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
        if self.cfg.dimensions == 3 {
            if m.header.has(imu_valid::GYRO) && m.header.has(imu_valid::ACCEL) {
                self.imu_3d(t, accel, gyro);
            }
            return;
        }
        if self.core.ekf.is_none() || !m.header.has(imu_valid::GYRO) {
            return;
        }
        let sigma = self.cfg.gyro_sigma;
        self.scalar(
            |s| &mut s.gyro,
            gyro[2],
            {
                let x = &self.core.ekf.as_ref().unwrap().x;
                x[W] + x[BG]
            },
            [0., 0., 0., 0., 1., 1., 0., 0.],
            sigma * sigma,
            false,
        );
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
        if self.core.sd.is_some() {
            self.vehicle_3d(m, speed_ok, steering_ok);
            return;
        }
        if self.core.ekf.is_none() {
            return;
        }
        if speed_ok {
            let v = m.speed_mps;
            let sv = self.cfg.speed_sigma + self.cfg.speed_sigma_scale * v.abs();
            // Reported speed = scale × true speed.
            let x = self.core.ekf.as_ref().unwrap().x;
            self.scalar(
                |s| &mut s.speed,
                v,
                x[SC] * x[V],
                [0., 0., 0., x[SC], 0., 0., x[V], 0.],
                sv * sv,
                false,
            );
        }
        let moving = self.core.ekf.as_ref().unwrap().x[V].abs() > 0.3;
        if steering_ok && moving && !self.core.stationary.is_stationary() {
            // Bicycle constraint: ω − v/L · tan(δ_measured − δ₀) = 0.
            let l = self.cfg.wheelbase_m;
            let x = self.core.ekf.as_ref().unwrap().x;
            let d = m.road_wheel_angle_rad - x[DO];
            let (t, sec2) = (d.tan(), 1.0 / d.cos().powi(2));
            let h = x[W] - x[V] / l * t;
            let r = self.bicycle_variance(x[V], d);
            self.scalar(
                |s| &mut s.bicycle,
                0.0,
                h,
                [0., 0., 0., -t / l, 1., 0., 0., x[V] / l * sec2],
                r,
                false,
            );
        }
    }

    /// Variance of the bicycle yaw rate (rad²/s²) at forward speed `v` (m/s) and road-wheel
    /// angle `d` (rad, offset removed): the model's own σ plus the road-wheel σ through
    /// ∂(v/L·tan d)/∂d.
    fn bicycle_variance(&self, v: f64, d: f64) -> f64 {
        let sd = v.abs() / self.cfg.wheelbase_m * self.cfg.road_wheel_sigma / d.cos().powi(2);
        self.cfg.bicycle_yaw_rate_sigma.powi(2) + sd * sd
    }

    fn ensure_datum(&mut self, lat: f64, lon: f64, alt: f64) -> Datum {
        *self
            .core
            .datum
            .get_or_insert_with(|| Datum::new(lat, lon, alt))
    }

    /// Position update of a point at `arm` (body x, y, z from the rear axle) measured at `z`
    /// (ENU) with σ `sigma` (m); the planar filter uses the horizontal parts.
    fn position_update(
        &mut self,
        z: [f64; 3],
        sigma: [f64; 3],
        arm: [f64; 3],
        is_ins: bool,
        t: u64,
    ) -> UpdateOutcome {
        let out = if self.core.sd.is_some() {
            self.position_3d(z, sigma, arm)
        } else {
            self.position_2d([z[0], z[1]], [sigma[0], sigma[1]], [arm[0], arm[1]])
        };
        let stats = if is_ins {
            &mut self.core.stats.ins
        } else {
            &mut self.core.stats.gnss_pos
        };
        record(stats, out, if self.core.sd.is_some() { 3 } else { 2 });
        self.after_absolute(out, z, sigma, arm, is_ins, t);
        out
    }

    fn position_2d(&mut self, z: [f64; 2], sigma: [f64; 2], arm: [f64; 2]) -> UpdateOutcome {
        let gate = self.gate(2);
        let ekf = self.core.ekf.as_mut().unwrap();
        let (s, c) = ekf.x[TH].sin_cos();
        let h = [
            ekf.x[E] + c * arm[0] - s * arm[1],
            ekf.x[NO] + s * arm[0] + c * arm[1],
        ];
        let hm = SMatrix::<f64, 2, N>::from_row_slice(&[
            1.,
            0.,
            -s * arm[0] - c * arm[1],
            0.,
            0.,
            0.,
            0.,
            0.,
            0.,
            1.,
            c * arm[0] - s * arm[1],
            0.,
            0.,
            0.,
            0.,
            0.,
        ]);
        let r = SMatrix::<f64, 2, 2>::from_diagonal(&SVector::from([
            sigma[0] * sigma[0],
            sigma[1] * sigma[1],
        ]));
        ekf.update(
            SVector::from(z),
            SVector::from(h),
            hm,
            r,
            &[],
            gate,
            &self.lim,
        )
    }

    /// Re-anchoring after a run of rejections while moving.
    fn after_absolute(
        &mut self,
        out: UpdateOutcome,
        z: [f64; 3],
        sigma: [f64; 3],
        arm: [f64; 3],
        is_ins: bool,
        t: u64,
    ) {
        match out {
            UpdateOutcome::Rejected(_) => {
                if is_ins {
                    self.core.last_ins_rejected = true;
                } else {
                    self.core.last_gnss_rejected = true;
                }
                let since = *self.core.reject_run_since.get_or_insert(t);
                if (t - since) as f64 * 1e-9 >= self.cfg.reanchor_after_s {
                    if self.core.sd.is_some() {
                        self.reanchor_3d(z, sigma, arm);
                    } else {
                        self.reanchor_2d(z, sigma, arm);
                    }
                    self.core.stats.reanchors += 1;
                    self.core.last_reanchor = Some(t);
                    self.core.reject_run_since = None;
                }
            }
            UpdateOutcome::Applied(_) => {
                self.core.reject_run_since = None;
                if is_ins {
                    self.core.last_ins_rejected = false;
                } else {
                    self.core.last_gnss_rejected = false;
                }
            }
            UpdateOutcome::Singular => {}
        }
    }

    /// Moves the planar position onto the fix, with twice its σ.
    fn reanchor_2d(&mut self, z: [f64; 3], sigma: [f64; 3], arm: [f64; 3]) {
        let ekf = self.core.ekf.as_mut().unwrap();
        let (s, c) = ekf.x[TH].sin_cos();
        ekf.x[E] = z[0] - (c * arm[0] - s * arm[1]);
        ekf.x[NO] = z[1] - (s * arm[0] + c * arm[1]);
        reset_states(ekf, &[(E, 2.0 * sigma[0]), (NO, 2.0 * sigma[1])]);
    }

    /// Starts the filter at `t` ns from `start`.
    fn initialize(&mut self, t: u64, start: Start) {
        if self.cfg.dimensions == 3 {
            self.initialize_3d(t, start);
            return;
        }
        let Start {
            pos,
            pos_sigma,
            arm,
            heading,
            heading_sigma,
            ..
        } = start;
        let pos_sigma = pos_sigma[0].max(pos_sigma[1]);
        let (s, c) = heading.sin_cos();
        let x = State::from([
            pos[0] - (c * arm[0] - s * arm[1]),
            pos[1] - (s * arm[0] + c * arm[1]),
            wrap(heading),
            self.core.last_speed.map_or(0.0, |(_, v)| v),
            0.0,
            0.0,
            1.0,
            0.0,
        ]);
        let var = [
            pos_sigma * pos_sigma,
            pos_sigma * pos_sigma,
            heading_sigma * heading_sigma,
            1.0,
            0.1,
            0.01f64.powi(2),
            0.05f64.powi(2),
            0.02f64.powi(2),
        ];
        self.core.ekf = Some(Ekf::new(x, var));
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
        let use_it = matches!(self.core.mode, PoseMode::Raw)
            || self.cfg.mode == ModeSetting::Raw
            || (self.cfg.mode == ModeSetting::Auto && !self.fresh_ins(t));
        if !use_it {
            return;
        }
        if self.core.stationary.is_stationary() {
            self.core.stats.held_at_rest += 1;
            return;
        }
        self.position_update(enu, sigma, arm, false, t);
        if m.header.has(gnss_valid::VELOCITY) {
            let sv = if m.header.has(gnss_valid::VELOCITY_STD) {
                m.velocity_std.max(self.cfg.gnss_vel_sigma_floor)
            } else {
                0.2
            };
            if self.core.sd.is_some() {
                self.velocity_3d(m.velocity_enu, sv, arm);
                return;
            }
            let gate = self.gate(2);
            let ekf = self.core.ekf.as_mut().unwrap();
            let (s, c) = ekf.x[TH].sin_cos();
            let v = ekf.x[V];
            let hm = SMatrix::<f64, 2, N>::from_row_slice(&[
                0.,
                0.,
                -v * s,
                c,
                0.,
                0.,
                0.,
                0.,
                0.,
                0.,
                v * c,
                s,
                0.,
                0.,
                0.,
                0.,
            ]);
            let r = SMatrix::<f64, 2, 2>::identity() * (sv * sv);
            let out = ekf.update(
                SVector::from([m.velocity_enu[0], m.velocity_enu[1]]),
                SVector::from([v * c, v * s]),
                hm,
                r,
                &[],
                gate,
                &self.lim,
            );
            record(&mut self.core.stats.gnss_vel, out, 2);
        }
    }

    /// A heading from the GNSS track for a slow vehicle with no compass and no GNSS course:
    /// once the fixes have moved `track_heading_m` from where the track started while the gyro
    /// turned less than 0.1 rad, the bearing of that displacement (reversed when reversing),
    /// with σ = atan(2·σ_fix / distance). A turn or a stop restarts the track.
    fn track_heading(&mut self, enu: [f64; 2], t: u64) -> Option<(f64, f64)> {
        let moving = self.core.last_speed.is_none_or(|(_, v)| v.abs() > 0.2);
        let Some((_, start, yaw)) = self.core.track.filter(|_| moving) else {
            self.core.track = Some((t, enu, 0.0));
            return None;
        };
        if yaw.abs() > 0.1 {
            self.core.track = Some((t, enu, 0.0));
            return None;
        }
        let (de, dn) = (enu[0] - start[0], enu[1] - start[1]);
        let dist = de.hypot(dn);
        if dist < self.cfg.track_heading_m {
            return None;
        }
        self.core.track = None;
        let reversing = self.core.last_speed.is_some_and(|(_, v)| v < 0.0);
        let bearing = dn.atan2(de) + if reversing { std::f64::consts::PI } else { 0.0 };
        let sigma = (2.0 * self.cfg.gnss_pos_sigma_floor / dist)
            .atan()
            .max(0.05);
        Some((wrap(bearing), sigma))
    }

    fn fresh_ins(&self, t: u64) -> bool {
        self.core
            .ins_usable_at
            .is_some_and(|u| t.saturating_sub(u) as f64 * 1e-9 <= self.cfg.input_timeout_s)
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
            self.core.ins_usable_at = Some(t);
            // Subsample: the INS output is filtered and time-correlated.
            let period = (1e9 / self.cfg.ins_rate_hz) as u64;
            if self
                .core
                .last_ins_fused
                .is_some_and(|l| t.saturating_sub(l) < period)
            {
                return;
            }
            self.core.last_ins_fused = Some(t);
            if self.core.stationary.is_stationary() {
                self.core.stats.held_at_rest += 1;
                return;
            }
            let datum = self.ensure_datum(m.lat_deg, m.lon_deg, m.alt_m);
            let enu = datum.to_enu(m.lat_deg, m.lon_deg, m.alt_m);
            let sp = m.position_std.max(self.cfg.ins_pos_sigma_floor) * self.cfg.ins_inflation;
            let out = self.position_update(enu, [sp; 3], self.ins_arm(), true, t);
            if has_att && matches!(out, UpdateOutcome::Applied(_)) {
                if self.core.sd.is_some() {
                    self.attitude_3d(m);
                } else {
                    let r = (yaw_sigma * self.cfg.ins_inflation).powi(2);
                    self.direct(|s| &mut s.compass, TH, m.ypr[0], r, true);
                }
            }
        } else if compass
            && !self.core.stationary.is_stationary()
            && (self.cfg.mode == ModeSetting::Raw || self.core.mode == PoseMode::Raw)
        {
            // Dual-antenna heading in raw mode.
            if self.core.sd.is_some() {
                self.yaw_3d(m.ypr[0], yaw_sigma * yaw_sigma);
            } else {
                self.direct(
                    |s| &mut s.compass,
                    TH,
                    m.ypr[0],
                    yaw_sigma * yaw_sigma,
                    true,
                );
            }
        }
    }

    /// The VN-300's position in the body frame from the reference point, m.
    fn ins_arm(&self) -> [f64; 3] {
        let [x, y] = self.cfg.ins_lever_arm_m;
        [x, y, self.cfg.ins_lever_arm_up_m]
    }

    /// Zero-velocity (ZUPT, on `V`) and zero-angular-rate (ZARU, on `W`) updates.
    fn zero_motion(&mut self) {
        if self.core.sd.is_some() {
            self.zero_motion_3d();
            return;
        }
        let (zv, zw) = (self.cfg.zupt_sigma, self.cfg.zaru_sigma);
        self.direct(|s| &mut s.zupt, V, 0.0, zv * zv, false);
        self.direct(|s| &mut s.zupt, W, 0.0, zw * zw, false);
    }

    /// The pose predicted to `t` ns (the newest input's time when `t` is older), at the
    /// configured output point. `None` before initialisation.
    pub fn pose_at(&self, t: u64) -> Option<Pose> {
        if self.core.sd.is_some() {
            return self.pose_3d(t);
        }
        let ekf = self.core.ekf.as_ref()?;
        let datum = self.core.datum?;
        let dt = (t.saturating_sub(self.core.t) as f64 * 1e-9).min(self.cfg.max_dt_s);
        let (x, p) = if dt > 0.0 {
            let mut e = ekf.clone();
            e.predict(dt, &self.q, &self.lim);
            (e.x, e.p)
        } else {
            (ekf.x, ekf.p)
        };
        let (s, c) = x[TH].sin_cos();
        let arm = self.cfg.output_point_m;
        let east = x[E] + c * arm[0] - s * arm[1];
        let north = x[NO] + s * arm[0] + c * arm[1];
        let (lat, lon, alt) = datum.to_lla([east, north, 0.0]);
        let yaw = x[TH];
        let (w, z) = ((yaw / 2.0).cos(), (yaw / 2.0).sin());
        let mut pose = Pose {
            datum_lla: [datum.lat_deg, datum.lon_deg, datum.alt_m],
            lat_deg: lat,
            lon_deg: lon,
            alt_m: alt,
            position_enu: [east, north, 0.0],
            orientation: [0.0, 0.0, z, w],
            ypr: [yaw, 0.0, 0.0],
            velocity_enu: [x[V] * c, x[V] * s, 0.0],
            angular_rate_body: [0.0, 0.0, x[W]],
            mode: self.core.mode as u8,
            ..Pose::default()
        };
        pose.header.sensor_time_ns = t.max(self.core.t);
        // Pose covariance over (e, n, u, roll, pitch, yaw); planar filter: up and the tilts get
        // fixed large variances, documented in the README.
        let idx = [Some(E), Some(NO), None, None, None, Some(TH)];
        let fixed = [0.0, 0.0, 100.0, 0.01, 0.01, 0.0];
        for (i, a) in idx.iter().enumerate() {
            for (j, b) in idx.iter().enumerate() {
                pose.pose_covariance[i][j] = match (a, b) {
                    (Some(a), Some(b)) => p[(*a, *b)],
                    _ if i == j => fixed[i],
                    _ => 0.0,
                };
            }
        }
        // Twist covariance: velocity from (θ, v), yaw rate from ω.
        let jv = SMatrix::<f64, 2, 2>::new(-x[V] * s, c, x[V] * c, s);
        let pv = SMatrix::<f64, 2, 2>::new(p[(TH, TH)], p[(TH, V)], p[(V, TH)], p[(V, V)]);
        let cv = jv * pv * jv.transpose();
        pose.velocity_covariance[0][0] = cv[(0, 0)];
        pose.velocity_covariance[0][1] = cv[(0, 1)];
        pose.velocity_covariance[1][0] = cv[(1, 0)];
        pose.velocity_covariance[1][1] = cv[(1, 1)];
        pose.velocity_covariance[2][2] = 1.0;
        pose.velocity_covariance[3][3] = 0.01;
        pose.velocity_covariance[4][4] = 0.01;
        pose.velocity_covariance[5][5] = p[(W, W)];
        self.mark(&mut pose, t);
        Some(pose)
    }

    /// Flags, input times and sequence numbers of a pose at `t` ns (both filters).
    fn mark(&self, pose: &mut Pose, t: u64) {
        let stationary = self.core.stationary.is_stationary();
        let mut flags = 0;
        if stationary {
            flags |= pose_flags::STATIONARY;
        }
        if self.core.last_gnss_rejected {
            flags |= pose_flags::GNSS_REJECTED;
        }
        if self.core.last_ins_rejected {
            flags |= pose_flags::INS_REJECTED;
        }
        let tt = t.max(self.core.t);
        for (src, bit) in [
            (pose_inputs::IMU, pose_flags::IMU_TIMEOUT),
            (pose_inputs::GNSS, pose_flags::GNSS_TIMEOUT),
            (pose_inputs::INS, pose_flags::INS_TIMEOUT),
            (pose_inputs::VEHICLE, pose_flags::VEHICLE_TIMEOUT),
        ] {
            if !self.fresh(src, tt) {
                flags |= bit;
            }
        }
        if self
            .core
            .last_reanchor
            .is_some_and(|r| tt.saturating_sub(r) < 1_000_000_000)
        {
            flags |= pose_flags::REANCHORED;
        }
        pose.flags = flags;
        for i in 0..4 {
            pose.input_host_mono_ns[i] = self.core.last_host[i];
            pose.input_seq[i] = self.core.last_seq[i];
        }
    }

    /// Covariance of the planar state (diagnostics).
    pub fn covariance(&self) -> Option<Cov> {
        self.core.ekf.as_ref().map(|e| e.p)
    }
}

/// Where a filter starts: a fix, the heading, and (3D) the tilt when known.
#[derive(Debug, Clone, Copy)]
struct Start {
    /// The fix, ENU, m.
    pos: [f64; 3],
    /// Its σ (east, north, up), m.
    pos_sigma: [f64; 3],
    /// The fixed point in the body frame from the reference point, m.
    arm: [f64; 3],
    /// Heading, rad (ENU, 0 = east, CCW).
    heading: f64,
    /// Its σ, rad.
    heading_sigma: f64,
    /// Roll and pitch, rad; `None`: from the accelerometer.
    tilt: Option<(f64, f64)>,
}

impl Start {
    fn new(pos: [f64; 3], pos_sigma: [f64; 3], arm: [f64; 3], heading: (f64, f64)) -> Self {
        Start {
            pos,
            pos_sigma,
            arm,
            heading: heading.0,
            heading_sigma: heading.1,
            tilt: None,
        }
    }
}

/// One measurement for [`gated`]: value, prediction, Jacobian, noise, angle rows.
struct Measurement<'a, const S: usize, const M: usize> {
    z: SVector<f64, M>,
    h: SVector<f64, M>,
    hm: SMatrix<f64, M, S>,
    r: SMatrix<f64, M, M>,
    angles: &'a [usize],
}

/// The gated update of either filter, counted in `stats`.
fn gated<const S: usize, const M: usize>(
    kf: &mut Kalman<S>,
    stats: &mut UpdateStats,
    m: Measurement<S, M>,
    gate: f64,
    lim: &Limits,
) -> UpdateOutcome {
    let out = kf.update(m.z, m.h, m.hm, m.r, m.angles, gate, lim);
    record(stats, out, M);
    out
}

/// Sets states `(index, σ)` to σ² with no correlation (re-anchoring).
fn reset_states<const S: usize>(kf: &mut Kalman<S>, states: &[(usize, f64)]) {
    for &(i, _) in states {
        for j in 0..S {
            kf.p[(i, j)] = 0.0;
            kf.p[(j, i)] = 0.0;
        }
    }
    for &(i, sigma) in states {
        kf.p[(i, i)] = sigma * sigma;
    }
}

fn record(s: &mut UpdateStats, out: UpdateOutcome, dim: usize) {
    s.dim = dim;
    match out {
        UpdateOutcome::Applied(d2) => {
            s.applied += 1;
            s.nis_sum += d2;
        }
        UpdateOutcome::Rejected(_) => s.rejected += 1,
        UpdateOutcome::Singular => s.singular += 1,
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
