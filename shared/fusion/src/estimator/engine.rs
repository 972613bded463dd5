//! The engine: the immutable [`Params`] and the [`Core`] the inputs change, and the handlers
//! that decide *when* each measurement is applied — one per input stream — and count what each
//! update did ([`Stats`]).

use super::adapt::{InsErrorBound, NoiseScale};
use super::filter::{Filter, FilterModel, Fix, Fusion, ImuUse, Start};
use super::geometry::{self, Aiding, Geometry, GeometryNoise, InsSample, Mounting};
use super::params::{Ctx, Params};
use super::status::{Aid, Counts, LastUpdate, Observed};
use super::timeline::Replay;
use crate::config::ModeSetting;
use crate::kalman::{Likelihood, UpdateOutcome};
use crate::stationary::Stationary;
use nalgebra::Vector3;
use trolley_geo::Datum;
use trolley_msgs::{
    Gear, GnssFix, GnssFixType, ImuSample, Input, InsMode, InsSolution, Nanos, PerSource, PoseMode,
    Signal, SpeedSign, VehicleState, gnss_valid, imu_valid, ins_flags, ins_valid, vehicle_flags,
};

/// Everything a measurement can change (snapshotted for roll-back).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Core {
    /// The filter, once initialised.
    pub filter: Option<Filter>,
    /// The newest IMU sample, corrected: (time, specific force at the reference point, rate).
    pub imu: Option<(Nanos, [f64; 3], [f64; 3])>,
    /// The filter's time: the newest input's time of validity.
    pub t: Nanos,
    pub datum: Option<Datum>,
    pub stationary: Stationary,
    /// Per source: the newest input's time of validity, `seq` and receipt stamp
    /// (`host_mono_ns`).
    pub last_input: PerSource<Option<Nanos>>,
    pub last_seq: PerSource<u64>,
    pub last_host: PerSource<u64>,
    pub last_ins_fused: Option<Nanos>,
    /// The INS's white noise as its innovations show it, a multiple of `ins.white_sigma_m`.
    pub ins_noise: NoiseScale,
    /// How far the INS's error may range now (from its PosU).
    pub ins_error_bound: InsErrorBound,
    /// The INS error's σ per axis now, m (≥ `ins.error_sigma_m`).
    pub ins_error_sigma: f64,
    pub ins_usable_at: Option<Nanos>,
    pub gnss_usable_at: Option<Nanos>,
    pub reject_run_since: Option<Nanos>,
    pub last_reanchor: Option<Nanos>,
    pub last_gnss_rejected: bool,
    pub last_ins_rejected: bool,
    pub last_speed: Option<(Nanos, f64)>,
    /// The newest forward speed an absolute sensor saw (the INS velocity along its heading, or a
    /// GNSS velocity along the filter's): (time, m/s), the reference that signs an unsigned
    /// wheel speed when no gear is reported.
    pub reference_forward: Option<(Nanos, f64)>,
    /// The cart is taken to be reversing (by the gear, or by the reference).
    pub reversing: bool,
    /// Where the newest wheel speed's sign came from.
    pub speed_sign: Option<SpeedSign>,
    pub pending_heading: Option<f64>,
    /// Before initialisation without a heading source: where the GNSS track started
    /// (time, ENU) and the gyro's yaw change since, rad.
    pub track: Option<(Nanos, [f64; 2], f64)>,
    pub last_imu_t: Option<Nanos>,
    pub mode: PoseMode,
    /// The update counters (re-counted when a roll-back re-applies inputs).
    pub counts: Counts,
    /// The VN-300's mounting estimated while driving (`estimator.geometry.online`).
    pub geometry: Option<Geometry>,
    /// The newest gyro z rate for the geometry: (time, rad/s, configured bias removed).
    pub yaw_rate: Option<(Nanos, f64)>,
}

/// The parameters, the state the inputs change, and what was observed of them.
#[derive(Debug, Clone)]
pub(super) struct Engine {
    pub params: Params,
    pub core: Core,
    /// Arrivals and the last update of each kind (outside the roll-back snapshots).
    pub observed: Observed,
}

/// The update context of `params` with what `core` knows at `t`: the one place it is built.
fn ctx_at<'a>(params: &'a Params, core: &Core, t: Nanos) -> Ctx<'a> {
    let timeout = Nanos::from_secs(params.cfg.timing.input_timeout_s);
    let imu = core
        .imu
        .filter(|(ti, _, _)| t.since(*ti) <= timeout)
        .map(|(_, f, w)| (f, w));
    Ctx::new(
        params,
        imu,
        core.stationary.is_stationary(),
        core.ins_error_sigma,
    )
}

/// σ of a heading that starts the filter from the INS's yaw (before its first attitude σ) or
/// from the GNSS course, rad.
const START_HEADING_SIGMA: f64 = 0.2;

/// A GNSS fix's σ when the receiver reports none (east, north, up), m; its velocity's, m/s.
const GNSS_POSITION_SIGMA_DEFAULT: [f64; 3] = [2.5, 2.5, 4.0];
const GNSS_VELOCITY_SIGMA_DEFAULT: f64 = 0.2;

/// The INS velocity's σ when the INS reports none, m/s; its yaw's, rad.
const INS_VELOCITY_SIGMA_DEFAULT: f64 = 0.2;

/// The INS velocity's σ, m/s: as reported (above `ins.vel_sigma_floor`), or the default.
fn ins_velocity_sigma(cfg: &crate::config::FusionConfig, m: &InsSolution) -> f64 {
    if m.header.has(ins_valid::VELOCITY_STD) {
        m.velocity_std.max(cfg.ins.vel_sigma_floor)
    } else {
        INS_VELOCITY_SIGMA_DEFAULT
    }
}
const INS_YAW_SIGMA_DEFAULT_DEG: f64 = 2.0;

/// Before initialisation, the gyro's yaw change is integrated over steps of at most this
/// long, s (a gap in the IMU is not a turn).
const TRACK_MAX_STEP_S: f64 = 0.1;

/// An unsigned wheel speed is taken as reversing when the reference forward speed is below
/// minus this, and as forward again above it, m/s.
const REVERSE_REFERENCE_MPS: f64 = 0.3;

/// A GNSS velocity is a reference forward speed above this ground speed (its course is
/// noise below), m/s.
const GNSS_REFERENCE_MIN_MPS: f64 = 1.0;

impl Engine {
    /// An INS unusable this long (s) comes back with an error the filter no longer knows.
    const INS_GAP_S: f64 = 1.0;

    pub fn new(params: Params) -> Self {
        let cfg = &params.cfg;
        let datum = match (cfg.datum.lat_deg, cfg.datum.lon_deg) {
            (Some(la), Some(lo)) => Some(Datum::new(la, lo, cfg.datum.alt_m.unwrap_or(0.0))),
            _ => None,
        };
        let core = Core {
            filter: None,
            imu: None,
            t: Nanos::ZERO,
            datum,
            stationary: Stationary::new((&cfg.stationary).into()),
            last_input: PerSource::default(),
            last_seq: PerSource::default(),
            last_host: PerSource::default(),
            last_ins_fused: None,
            ins_usable_at: None,
            gnss_usable_at: None,
            reject_run_since: None,
            last_reanchor: None,
            ins_noise: NoiseScale::default(),
            ins_error_bound: InsErrorBound::default(),
            ins_error_sigma: cfg.ins.error_sigma_m,
            last_gnss_rejected: false,
            last_ins_rejected: false,
            last_speed: None,
            reference_forward: None,
            reversing: false,
            speed_sign: None,
            pending_heading: None,
            track: None,
            last_imu_t: None,
            mode: PoseMode::Initializing,
            counts: Counts::default(),
            geometry: cfg.geometry.online.then(|| {
                let g = &cfg.geometry;
                let noise = GeometryNoise {
                    arm_sigma: g.arm_sigma_m,
                    yaw_sigma: g.yaw_sigma_rad,
                    arm_walk: g.arm_walk,
                    yaw_walk: g.yaw_walk,
                };
                Geometry::new(&Mounting::configured(&cfg.vehicle.mounts), noise)
            }),
            yaw_rate: None,
        };
        Engine {
            params,
            core,
            observed: Observed::new(),
        }
    }

    /// The innovations' log-likelihood since the filter started (zero before).
    pub fn likelihood(&self) -> Likelihood {
        self.core
            .filter
            .as_ref()
            .map_or_else(Default::default, |f| f.model().kalman().likelihood())
    }

    pub fn initialized(&self) -> bool {
        self.core.filter.is_some()
    }

    pub fn time_of(&self, input: &Input) -> Nanos {
        self.params.cfg.validity_time(input)
    }

    /// The update context at `t`.
    pub fn ctx(&self, t: Nanos) -> Ctx<'_> {
        ctx_at(&self.params, &self.core, t)
    }

    /// The VN-300's mounting in use: the online estimate, or the configured one.
    pub fn mounting(&self) -> Mounting {
        match &self.core.geometry {
            Some(g) => g.mounting(),
            None => Mounting::configured(&self.params.cfg.vehicle.mounts),
        }
    }

    /// The running filter's estimate of its calibration state `name`'s last axis (the gyro's
    /// z bias, the wheel-speed scale), when it has one.
    fn calibration_state(&self, name: &str) -> Option<f64> {
        let f = self.core.filter.as_ref()?.model();
        let block = f
            .layout()
            .calibration
            .iter()
            .find(|n| n.name == name)?
            .block;
        Some(f.kalman().estimate(block.end() - 1).0)
    }

    /// Offers the filter (when initialised) one measurement of kind `aid` at the filter's
    /// time, and counts what the update did: its outcome, or `None` when nothing was updated.
    fn fuse(
        &mut self,
        aid: Aid,
        f: impl FnOnce(&mut dyn FilterModel, &Ctx<'_>) -> Fusion,
    ) -> Option<UpdateOutcome> {
        let t = self.core.t;
        let ctx = ctx_at(&self.params, &self.core, t);
        let filter = self.core.filter.as_mut()?.model_mut();
        match f(filter, &ctx) {
            Fusion::Done(u) => {
                self.core.counts.aids[aid].count(&u);
                self.observed.last[aid] = Some(LastUpdate::of(&u, t));
                Some(u.outcome)
            }
            Fusion::Unsupported | Fusion::NeedsImu => None,
        }
    }

    /// Runs `f` on the filter when initialised (resets, freezes: no measurement).
    fn with_filter(&mut self, f: impl FnOnce(&mut dyn FilterModel)) {
        if let Some(filter) = self.core.filter.as_mut() {
            f(filter.model_mut());
        }
    }

    pub fn apply(&mut self, t: Nanos, input: &Input) {
        let src = input.source();
        let c = &mut self.core;
        c.last_input[src] = Some(t);
        c.last_seq[src] = input.header().seq;
        c.last_host[src] = input.header().host_mono_ns;
        // Predict to the input's time (never backwards; long gaps clamped), the strapdown
        // filter with the IMU sample fresh at that time.
        if self.initialized() && t > self.core.t {
            let mut dt = t.since(self.core.t).secs();
            let max_dt = self.params.cfg.timing.max_dt_s;
            if dt > max_dt {
                dt = max_dt;
                self.core.counts.dt_clamped += 1;
            }
            let ctx = ctx_at(&self.params, &self.core, t);
            if let Some(f) = self.core.filter.as_mut() {
                f.model_mut().predict(dt, &ctx);
            }
        }
        self.core.t = self.core.t.max(t);
        let stationary = self.core.stationary.is_stationary();
        self.with_filter(|f| f.freeze_position(stationary));
        match input {
            Input::Imu(m) => self.on_imu(t, m),
            Input::Vehicle(m) => self.on_vehicle(t, m),
            Input::Gnss(m) => self.on_gnss(t, m),
            Input::Ins(m) => self.on_ins(t, m),
        }
        self.select_mode(t);
        if self.core.stationary.is_stationary() {
            self.with_filter(|f| f.freeze_position(true));
            // Zero velocity only while the wheels say so: in the detector's hysteresis band the
            // cart is already rolling, and a ZUPT there leaves the filter's speed behind (the 3D
            // filter then blames the wheel-speed scale).
            if self.wheels_stand() {
                self.fuse(Aid::Zupt, |f, ctx| f.zupt(ctx));
                self.fuse(Aid::Zaru, |f, ctx| f.zaru(ctx));
            }
        }
        if self
            .core
            .filter
            .as_ref()
            .is_some_and(|f| !f.model().kalman().is_finite())
        {
            // Never publish NaN: start over from the next absolute fix.
            self.core.filter = None;
        }
    }

    fn on_imu(&mut self, t: Nanos, m: &ImuSample) {
        let yaw = self.mounting().ins_yaw_rad;
        let (accel, gyro) = self.params.cfg.correct_imu_turned(m.accel, m.gyro, yaw);
        self.core.stationary.imu(t, accel, gyro);
        if self.core.geometry.is_some() && m.header.has(imu_valid::GYRO) {
            self.core.yaw_rate = Some((t, gyro[2]));
        }
        let last = self.core.last_imu_t.replace(t);
        if !self.initialized()
            && m.header.has(imu_valid::GYRO)
            && let (Some((_, _, yaw)), Some(l)) = (self.core.track.as_mut(), last)
        {
            *yaw += gyro[2] * t.since(l).secs().min(TRACK_MAX_STEP_S);
        }
        match self.params.kind.imu_use() {
            ImuUse::Control => {
                if m.header.has(imu_valid::GYRO) && m.header.has(imu_valid::ACCEL) {
                    self.store_control(t, accel, gyro);
                }
            }
            ImuUse::GyroUpdate => {
                if m.header.has(imu_valid::GYRO) {
                    self.fuse(Aid::Gyro, |f, ctx| f.gyro(ctx, gyro[2]));
                }
            }
        }
    }

    /// Stores a corrected IMU sample as the 3D filter's control input, moved to the reference
    /// point: the centripetal acceleration of the IMU's lever arm, ω × (ω × r), removed (the
    /// angular acceleration term ω̇ × r is not: differencing the gyro would add more noise than
    /// it removes).
    fn store_control(&mut self, t: Nanos, accel: [f64; 3], gyro: [f64; 3]) {
        let bias = self
            .core
            .filter
            .as_ref()
            .map_or([0.0; 3], |f| f.model().imu_gyro_bias());
        let w = Vector3::from(gyro) - Vector3::from(bias);
        let r = Vector3::from(self.mounting().imu_m);
        let f = Vector3::from(accel) - w.cross(&w.cross(&r));
        self.core.imu = Some((t, [f[0], f[1], f[2]], gyro));
    }

    /// A vehicle report: the wheel speed (and, while moving, the non-holonomic constraint)
    /// and, when the report carries the steering, the bicycle model's yaw rate while moving;
    /// [`super::Estimator::split`] may have separated the two.
    fn on_vehicle(&mut self, t: Nanos, m: &VehicleState) {
        let speed_ok = m.fresh(Signal::Speed) && m.flags & vehicle_flags::SPEED_VALID != 0;
        let speed = if speed_ok {
            self.signed_speed(t, m)
        } else {
            0.0
        };
        if speed_ok {
            self.core.stationary.speed(t, speed);
            self.core.last_speed = Some((t, speed));
        }
        let steering_ok = m.fresh(Signal::Steering);
        let stationary = self.core.stationary.is_stationary();
        if speed_ok {
            self.fuse(Aid::Speed, |f, ctx| f.wheel_speed(ctx, speed));
            if !stationary {
                self.fuse(Aid::Nhc, |f, ctx| f.nhc(ctx));
            }
        }
        let min_speed = self.params.cfg.vehicle_model.bicycle_min_speed_mps;
        let moving = self
            .core
            .filter
            .as_ref()
            .is_some_and(|f| f.model().forward_speed().abs() > min_speed);
        if steering_ok && moving && !stationary {
            self.fuse(Aid::Bicycle, |f, ctx| {
                f.bicycle(ctx, m.road_wheel_angle_rad)
            });
        }
    }

    /// The wheel speed of `m` with its sign, m/s: as reported when the PacMOD signs it (a
    /// negative report, or the gear known — the driver signs an unsigned speed by the gear);
    /// reported unsigned without a gear, negative while the reference forward speed (the INS
    /// or GNSS velocity along the heading) says the cart is reversing, and through an outage
    /// of both as last decided.
    fn signed_speed(&mut self, t: Nanos, m: &VehicleState) -> f64 {
        let c = &mut self.core;
        let gear_known = m.fresh(Signal::Shift) && m.gear != Gear::Unknown as u8;
        if m.speed_mps < 0.0 || gear_known {
            c.reversing = m.speed_mps < 0.0;
            c.speed_sign = Some(if m.flags & vehicle_flags::SPEED_SIGN_FROM_GEAR != 0 {
                SpeedSign::Gear
            } else {
                SpeedSign::Reported
            });
            return m.speed_mps;
        }
        let timeout = Nanos::from_secs(self.params.cfg.timing.input_timeout_s);
        if let Some((tr, forward)) = c.reference_forward
            && t.since(tr) <= timeout
        {
            if forward < -REVERSE_REFERENCE_MPS {
                c.reversing = true;
            } else if forward > REVERSE_REFERENCE_MPS {
                c.reversing = false;
            }
        }
        if c.reversing {
            c.speed_sign = Some(SpeedSign::Velocity);
            -m.speed_mps
        } else {
            c.speed_sign = Some(SpeedSign::Reported);
            m.speed_mps
        }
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
        t: Nanos,
    ) -> UpdateOutcome {
        let aid = match fix {
            Fix::Ins => Aid::InsPosition,
            Fix::Gnss => Aid::GnssPosition,
        };
        let out = self
            .fuse(aid, |f, ctx| f.position(ctx, fix, z, sigma, arm))
            .unwrap_or(UpdateOutcome::Singular);
        self.after_absolute(out, z, sigma, arm, fix, t);
        out
    }

    /// Starts the filter at `t` from `start` (the newest wheel speed and specific force
    /// filled in here).
    fn initialize(&mut self, t: Nanos, start: Start) {
        let start = Start {
            speed: self.core.last_speed.map_or(0.0, |(_, v)| v),
            force: self.core.imu.map(|(_, f, _)| f),
            ins_error_sigma: self.params.cfg.ins.error_sigma_m,
            wheel_scale: self.params.cfg.vehicle.speed_scale,
            ..start
        };
        self.core.filter = Some(Filter::start(self.params.kind, &start));
        self.core.t = self.core.t.max(t);
    }

    fn on_gnss(&mut self, t: Nanos, m: &GnssFix) {
        let cfg = &self.params.cfg.gnss;
        let usable = m.header.has(gnss_valid::POSITION)
            && m.header.has(gnss_valid::FIX)
            && m.fix_type >= cfg.min_fix
            && GnssFixType::has_position(m.fix_type);
        // Only receiver A carries the full solution in the golf-cart configuration.
        if !usable || m.header.source != 1 {
            return;
        }
        self.core.gnss_usable_at = Some(t);
        let fresh_ins = self.fresh_ins(t);
        if let Some(f) = self.core.filter.as_ref()
            && !fresh_ins
            && m.header.has(gnss_valid::VELOCITY)
            && m.velocity_enu[0].hypot(m.velocity_enu[1]) > GNSS_REFERENCE_MIN_MPS
        {
            let (s, c) = f.model().heading().sin_cos();
            let forward = m.velocity_enu[0] * c + m.velocity_enu[1] * s;
            self.core.reference_forward = Some((t, forward));
        }
        let datum = self.ensure_datum(m.lat_deg, m.lon_deg, m.alt_m);
        let enu = datum.to_enu(m.lat_deg, m.lon_deg, m.alt_m);
        let cfg = &self.params.cfg.gnss;
        let floor = cfg.pos_sigma_floor;
        let sigma = if m.header.has(gnss_valid::POSITION_STD) {
            [
                m.position_std_enu[0].max(floor),
                m.position_std_enu[1].max(floor),
                m.position_std_enu[2].max(floor),
            ]
        } else {
            GNSS_POSITION_SIGMA_DEFAULT
        };
        let arm = self.params.cfg.vehicle.mounts.gnss_m;
        let moving_course = (m.header.has(gnss_valid::VELOCITY)
            && m.velocity_enu[0].hypot(m.velocity_enu[1]) > cfg.course_min_speed_mps)
            .then(|| m.velocity_enu[1].atan2(m.velocity_enu[0]));
        let (vel_floor, velocity_up) = (cfg.vel_sigma_floor, cfg.velocity_up);
        if !self.initialized() {
            if let Some(h) = self.core.pending_heading.take().or(moving_course) {
                self.initialize(t, Start::new(enu, sigma, arm, (h, START_HEADING_SIGMA)));
            } else if let Some(heading) = self.track_heading([enu[0], enu[1]], t) {
                self.initialize(t, Start::new(enu, sigma, arm, heading));
            }
            return;
        }
        if !self.gnss_in_use(t) {
            return;
        }
        if self.core.stationary.is_stationary() {
            self.core.counts.held_at_rest += 1;
            return;
        }
        self.position_update(enu, sigma, arm, Fix::Gnss, t);
        if m.header.has(gnss_valid::VELOCITY) {
            let sv = if m.header.has(gnss_valid::VELOCITY_STD) {
                m.velocity_std.max(vel_floor)
            } else {
                GNSS_VELOCITY_SIGMA_DEFAULT
            };
            self.fuse(Aid::GnssVelocity, |f, ctx| {
                f.velocity(ctx, m.velocity_enu, sv, arm, velocity_up)
            });
        }
    }

    fn on_ins(&mut self, t: Nanos, m: &InsSolution) {
        // The VN-300's yaw as the vehicle's (mounted yawed by `vehicle.mounts.ins_yaw_rad`, or
        // as the online geometry says).
        let mounting = self.mounting();
        let mut mounted = *m;
        mounted.ypr[0] = mounting.vehicle_yaw(m.ypr[0]);
        let (ins, m) = (m, &mounted);
        let cfg = &self.params.cfg;
        let has_att = m.header.has(ins_valid::ATTITUDE);
        if has_att && m.header.has(ins_valid::VELOCITY) {
            let (s, c) = m.ypr[0].sin_cos();
            let forward = m.velocity_enu[0] * c + m.velocity_enu[1] * s;
            self.core.reference_forward = Some((t, forward));
        }
        let tracking = m.header.has(ins_valid::STATUS)
            && InsMode::from_status(m.status_raw) == InsMode::Tracking
            && m.status_flags & ins_flags::GNSS_FIX != 0;
        let compass = has_att && m.status_flags & ins_flags::GNSS_COMPASS != 0;
        let yaw_sigma = if m.header.has(ins_valid::ATTITUDE_STD) {
            m.attitude_std_rpy[2].max(cfg.ins.yaw_sigma_floor)
        } else {
            INS_YAW_SIGMA_DEFAULT_DEG.to_radians()
        };
        let mode = cfg.mode;
        if !self.initialized() {
            if has_att {
                self.core.pending_heading = Some(m.ypr[0]);
            }
            if tracking && has_att && m.header.has(ins_valid::POSITION) && mode != ModeSetting::Raw
            {
                let sigma = m.position_std.max(cfg.ins.pos_sigma_floor);
                let arm = mounting.ins_m;
                let datum = self.ensure_datum(m.lat_deg, m.lon_deg, m.alt_m);
                let enu = datum.to_enu(m.lat_deg, m.lon_deg, m.alt_m);
                let start = Start {
                    tilt: Some((m.ypr[2], m.ypr[1])),
                    ..Start::new(enu, [sigma; 3], arm, (m.ypr[0], yaw_sigma))
                };
                self.initialize(t, start);
            }
            return;
        }
        let ins_mode = mode == ModeSetting::Ins || mode == ModeSetting::Auto;
        if tracking && ins_mode && m.header.has(ins_valid::POSITION) {
            let since = self.core.ins_usable_at.map(|u| t.since(u).secs());
            self.core.ins_usable_at = Some(t);
            let cfg = &self.params.cfg;
            if m.header.has(ins_valid::POSITION_STD) {
                self.core.ins_error_sigma = self.core.ins_error_bound.observe(
                    m.position_std,
                    since.unwrap_or(0.0),
                    cfg.ins.error_sigma_m,
                );
            }
            // Back after a gap (an outage, a restart): what the INS's error is now is unknown.
            if since.is_none_or(|s| s > Self::INS_GAP_S) {
                let sigma = self.core.ins_error_sigma;
                self.with_filter(|f| f.restart_ins_error(sigma));
            }
            // The INS's slowly varying error is a state of the filter, so every sample may be
            // fused with its white noise alone (at most `ins.rate_hz`).
            let period = Nanos::period_of(self.params.cfg.ins.rate_hz);
            if self
                .core
                .last_ins_fused
                .is_some_and(|l| t.since(l) < period)
            {
                return;
            }
            self.core.last_ins_fused = Some(t);
            let datum = self.ensure_datum(m.lat_deg, m.lon_deg, m.alt_m);
            let enu = datum.to_enu(m.lat_deg, m.lon_deg, m.alt_m);
            let cfg = &self.params.cfg;
            let sp = cfg.ins.white_sigma_m * cfg.ins.inflation * self.core.ins_noise.factor();
            if has_att && m.header.has(ins_valid::VELOCITY) {
                self.observe_geometry(t, ins, enu, sp);
            }
            let mounting = self.mounting();
            let arm = mounting.ins_m;
            if self.core.stationary.is_stationary() {
                // The pose is held; the INS's motion is its own error.
                let out = self.fuse(Aid::InsAtRest, |f, ctx| {
                    f.ins_error_at_rest(ctx, enu, [sp; 3], arm)
                });
                if let Some(out) = out {
                    self.core.ins_noise.observe(out, 2);
                }
                self.core.counts.held_at_rest += 1;
                return;
            }
            let out = self.position_update(enu, [sp; 3], arm, Fix::Ins, t);
            let dims = self
                .core
                .filter
                .as_ref()
                .map_or(2, |f| f.model().position_dims());
            self.core.ins_noise.observe(out, dims);
            if matches!(out, UpdateOutcome::Applied(_)) {
                if has_att {
                    self.fuse(Aid::InsAttitude, |f, ctx| f.ins_attitude(ctx, m, yaw_sigma));
                }
                let cfg = &self.params.cfg;
                if cfg.ins.velocity && m.header.has(ins_valid::VELOCITY) {
                    let sv = ins_velocity_sigma(cfg, m);
                    // The VN-300's velocity is that of its IMU.
                    let imu_arm = mounting.imu_m;
                    self.fuse(Aid::InsVelocity, |f, ctx| {
                        f.velocity(ctx, m.velocity_enu, sv, imu_arm, true)
                    });
                }
            }
        } else if compass
            && !self.core.stationary.is_stationary()
            && (mode == ModeSetting::Raw || self.core.mode == PoseMode::Raw)
        {
            // Dual-antenna heading in raw mode.
            self.fuse(Aid::Compass, |f, ctx| {
                f.compass(ctx, m.ypr[0], yaw_sigma * yaw_sigma)
            });
        }
    }

    /// Offers the online geometry (when on) the GNSS-aided INS sample `m` at `t` (its position
    /// `enu`, its white noise `position_sigma`, m).
    fn observe_geometry(&mut self, t: Nanos, m: &InsSolution, enu: [f64; 3], position_sigma: f64) {
        if self.core.geometry.is_none() {
            return;
        }
        let cfg = &self.params.cfg;
        let timeout = Nanos::from_secs(cfg.timing.input_timeout_s);
        let bias = self.calibration_state("gyro_bias").unwrap_or(0.0);
        let yaw_rate = self
            .core
            .yaw_rate
            .filter(|(ti, _)| t.since(*ti) <= timeout)
            .map(|(_, w)| w - bias);
        let scale = self
            .calibration_state("wheel_scale")
            .unwrap_or(cfg.vehicle.speed_scale);
        let model = &cfg.vehicle_model;
        let wheel_speed = self
            .core
            .last_speed
            .filter(|(ts, _)| t.since(*ts).secs() <= geometry::WHEEL_MAX_AGE_S && *ts <= t)
            .map(|(_, v)| {
                let sigma = model.speed_sigma + model.speed_sigma_scale * v.abs();
                (v / scale, sigma / scale)
            });
        let (e, tau) = (self.core.ins_error_sigma, cfg.ins.error_tau_s);
        let wander = (2.0 * e * e * (1.0 - (-geometry::SPAN_S / tau).exp())).sqrt();
        let sample = InsSample {
            t,
            position: [enu[0], enu[1]],
            velocity: [m.velocity_enu[0], m.velocity_enu[1]],
            velocity_sigma: ins_velocity_sigma(cfg, m),
            position_sigma,
            yaw: m.ypr[0],
        };
        let aid = Aiding {
            yaw_rate,
            yaw_rate_sigma: cfg.imu.gyro_sigma,
            wheel_speed,
            span_wander_sigma: wander,
            gates: self.params.gates,
        };
        if let Some(g) = self.core.geometry.as_mut() {
            g.observe(&sample, &aid);
        }
    }

    /// Puts the position on the fix `z` of the point at `arm` (a re-anchor); after an INS fix,
    /// the INS error starts again from zero with its σ now.
    pub(super) fn reanchor(&mut self, fix: Fix, z: [f64; 3], sigma: [f64; 3], arm: [f64; 3]) {
        let ins_error_sigma = self.core.ins_error_sigma;
        self.with_filter(|f| {
            f.reanchor(z, sigma, arm);
            if fix == Fix::Ins {
                f.restart_ins_error(ins_error_sigma);
            }
        });
    }
}

impl Replay<Input> for Engine {
    type Snapshot = Core;

    fn snapshot(&self) -> Core {
        self.core.clone()
    }

    /// The update counters come from the snapshot (the re-applied inputs count again); what
    /// was observed — arrivals, receipts, the last updates — is not part of it, and the
    /// roll-back is counted.
    fn restore(&mut self, snapshot: Core) {
        self.core = snapshot;
        self.observed.rolled_back += 1;
    }

    fn apply(&mut self, t: u64, input: &Input) {
        Engine::apply(self, Nanos(t), input);
    }
}
