//! The vehicle-level view over the reports of either generation: steering-wheel angles,
//! road-wheel angle through a steering map, signed speed, wheel speeds, gear, pedals,
//! enable/override/fault/timeout, and the receive time and staleness of every signal.
//!
//! Time is passed in (µs of any one clock), so replays run faster than real time.

use crate::codec::Report;
use crate::defs::Protocol;

/// Signals tracked for freshness (same indices as trolley's `vehicle_signal`).
pub mod signal {
    /// Steering report.
    pub const STEERING: usize = 0;
    /// Vehicle speed report.
    pub const SPEED: usize = 1;
    /// Wheel speed report.
    pub const WHEEL_SPEED: usize = 2;
    /// Brake report.
    pub const BRAKE: usize = 3;
    /// Accelerator report.
    pub const ACCEL: usize = 4;
    /// Shift report.
    pub const SHIFT: usize = 5;
    /// Global report.
    pub const GLOBAL: usize = 6;
    /// Yaw-rate report.
    pub const YAW_RATE: usize = 7;
    /// Count.
    pub const COUNT: usize = 8;
}

/// Steering-wheel angle → road-wheel (bicycle) angle.
#[derive(Debug, Clone, PartialEq)]
pub enum SteeringMap {
    /// δ = (sw − offset) / ratio.
    Ratio {
        /// Steering ratio (hand-wheel angle / road-wheel angle), ≈ 21–22 on a GEM.
        ratio: f64,
        /// Hand-wheel angle that drives straight, rad.
        offset_rad: f64,
    },
    /// The UIUC GEM form sw_deg = a2·δ_deg² + a1·δ_deg for δ ≥ 0, mirrored
    /// (`docs/protocols.md#102-steering-map`), inverted exactly; `max_road_deg` clips δ.
    Quadratic {
        /// Linear coefficient (≈ 21.775: the ratio near centre).
        a1: f64,
        /// Quadratic coefficient, 1/deg (≈ −0.1084).
        a2: f64,
        /// Hand-wheel offset, rad.
        offset_rad: f64,
        /// Largest road-wheel angle, deg (35 on a GEM).
        max_road_deg: f64,
    },
}

impl Default for SteeringMap {
    fn default() -> Self {
        SteeringMap::Ratio {
            ratio: 21.5,
            offset_rad: 0.0,
        }
    }
}

impl SteeringMap {
    /// Road-wheel angle (rad, CCW positive) for a steering-wheel angle (rad, CCW positive).
    pub fn road_wheel(&self, sw_rad: f64) -> f64 {
        match *self {
            SteeringMap::Ratio { ratio, offset_rad } => (sw_rad - offset_rad) / ratio,
            SteeringMap::Quadratic {
                a1,
                a2,
                offset_rad,
                max_road_deg,
            } => {
                let sw_deg = (sw_rad - offset_rad).to_degrees();
                let m = sw_deg.abs();
                let delta = if a2.abs() < 1e-12 {
                    m / a1
                } else {
                    // a2·δ² + a1·δ − m = 0, the root near m/a1.
                    let disc = (a1 * a1 + 4.0 * a2 * m).max(0.0);
                    (-a1 + disc.sqrt()) / (2.0 * a2)
                };
                (delta.min(max_road_deg) * sw_deg.signum()).to_radians()
            }
        }
    }
}

/// Gear (shared meaning of both generations' shift reports).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Gear {
    /// Park.
    Park,
    /// Reverse.
    Reverse,
    /// Neutral.
    Neutral,
    /// Forward / high.
    Forward,
    /// Low.
    Low,
    /// Not reported, between gears, error, none.
    #[default]
    Unknown,
}

impl Gear {
    fn from_raw(v: f64) -> Gear {
        match v as i64 {
            0 => Gear::Park,
            1 => Gear::Reverse,
            2 => Gear::Neutral,
            3 => Gear::Forward,
            4 => Gear::Low,
            _ => Gear::Unknown,
        }
    }
}

/// Settings of the view.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleConfig {
    /// Steering map.
    pub steering: SteeringMap,
    /// Wheel radius for wheel speeds in m/s, m.
    pub wheel_radius_m: f64,
    /// Missed periods before a signal counts as stale (3: `docs/protocols.md#114-stale-signals`).
    pub stale_periods: f64,
    /// Report period when the DBC gives none, s (PacMOD sends at ≈ 30 Hz).
    pub default_period_s: f64,
    /// The PacMOD profile, when the configuration fixes it (`[pacmod] protocol`, `dbc`);
    /// `None`: detected from the frames.
    pub profile: Option<crate::Profile>,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        VehicleConfig {
            steering: SteeringMap::default(),
            wheel_radius_m: 0.2794,
            stale_periods: 3.0,
            default_period_s: 1.0 / 30.0,
            profile: None,
        }
    }
}

/// The vehicle state as the reports describe it. Angles in rad, CCW positive.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VehicleView {
    /// Generation of the reports.
    pub protocol: Option<Protocol>,
    /// Steering-wheel angle from MANUAL_INPUT, rad.
    pub steering_wheel_manual_rad: f64,
    /// Steering-wheel angle commanded, rad.
    pub steering_wheel_commanded_rad: f64,
    /// Steering-wheel angle OUTPUT_VALUE, rad.
    pub steering_wheel_output_rad: f64,
    /// Road-wheel angle from the steering map, rad.
    pub road_wheel_angle_rad: f64,
    /// Signed vehicle speed, m/s.
    pub speed_mps: f64,
    /// PacMOD says the speed is valid (VALID bit, or no sentinel in 14.x).
    pub speed_valid: bool,
    /// Wheel speeds FL, FR, RL, RR, rad/s.
    pub wheel_speed_rps: [f64; 4],
    /// Brake, 0..1.
    pub brake: f64,
    /// Accelerator, 0..1.
    pub accelerator: f64,
    /// Gear.
    pub gear: Gear,
    /// Yaw rate, rad/s.
    pub yaw_rate_rps: f64,
    /// By-wire control enabled.
    pub enabled: bool,
    /// Driver override active.
    pub override_active: bool,
    /// A fault is reported.
    pub fault: bool,
    /// A command or CAN timeout is reported.
    pub timeout: bool,
    /// Receive time (µs) of each signal ([`signal`]); `None` = never.
    pub signal_time_us: [Option<i64>; signal::COUNT],
    /// Period of each signal, µs (from the DBC cycle or the default).
    pub signal_period_us: [i64; signal::COUNT],
}

/// Folds reports into a [`VehicleView`].
#[derive(Debug, Clone, Default)]
pub struct Vehicle {
    cfg: VehicleConfig,
    view: VehicleView,
}

impl Vehicle {
    /// A view with `cfg`.
    pub fn new(cfg: VehicleConfig) -> Self {
        Vehicle {
            cfg,
            view: VehicleView::default(),
        }
    }

    /// The current view.
    pub fn view(&self) -> &VehicleView {
        &self.view
    }

    /// Applies a decoded report received at `t_us`; returns the signal it updated, if any.
    pub fn apply(&mut self, t_us: i64, protocol: Protocol, r: &Report) -> Option<usize> {
        let v = &mut self.view;
        v.protocol = Some(protocol);
        let header_faults = [
            "COMMAND_OUTPUT_FAULT",
            "INPUT_OUTPUT_FAULT",
            "OUTPUT_REPORTED_FAULT",
            "PACMOD_FAULT",
            "VEHICLE_FAULT",
        ];
        let has_header = r.def.signal("ENABLED").is_some();
        let sig = match r.def.key {
            "steering_rpt" => {
                v.steering_wheel_manual_rad = r.valid("MANUAL_INPUT")?;
                v.steering_wheel_commanded_rad = r
                    .valid("COMMANDED_VALUE")
                    .unwrap_or(v.steering_wheel_commanded_rad);
                v.steering_wheel_output_rad = r
                    .valid("OUTPUT_VALUE")
                    .unwrap_or(v.steering_wheel_output_rad);
                v.road_wheel_angle_rad = self.cfg.steering.road_wheel(v.steering_wheel_manual_rad);
                signal::STEERING
            }
            "vehicle_speed_rpt" => {
                let speed = r.valid("VEHICLE_SPEED");
                let valid_bit = r.get("VEHICLE_SPEED_VALID").map(|b| b != 0.0);
                v.speed_valid = speed.is_some() && valid_bit.unwrap_or(true);
                v.speed_mps = speed.unwrap_or(0.0);
                signal::SPEED
            }
            "wheel_speed_rpt" => {
                let names = [
                    ["WHEEL_SPD_FRONT_LEFT", "WHEEL_SPD_AXLE_1_LEFT"],
                    ["WHEEL_SPD_FRONT_RIGHT", "WHEEL_SPD_AXLE_1_RIGHT"],
                    ["WHEEL_SPD_REAR_LEFT", "WHEEL_SPD_AXLE_2_LEFT"],
                    ["WHEEL_SPD_REAR_RIGHT", "WHEEL_SPD_AXLE_2_RIGHT"],
                ];
                for (slot, n) in v.wheel_speed_rps.iter_mut().zip(names) {
                    *slot = r.valid(n[0]).or(r.valid(n[1])).unwrap_or(*slot);
                }
                signal::WHEEL_SPEED
            }
            "brake_rpt" => {
                v.brake = r.valid("OUTPUT_VALUE").or(r.valid("MANUAL_INPUT"))?;
                signal::BRAKE
            }
            "accel_rpt" => {
                v.accelerator = r.valid("OUTPUT_VALUE").or(r.valid("MANUAL_INPUT"))?;
                signal::ACCEL
            }
            "shift_rpt" => {
                v.gear = r
                    .valid("OUTPUT_VALUE")
                    .map(Gear::from_raw)
                    .unwrap_or(Gear::Unknown);
                signal::SHIFT
            }
            "yaw_rate_rpt" => {
                v.yaw_rate_rps = r.valid("YAW_RATE")?;
                signal::YAW_RATE
            }
            "global_rpt" => {
                let f = |n: &str| r.flag(n).unwrap_or(false);
                v.enabled = f("PACMOD_SYSTEM_ENABLED") || f("PACMOD_STATUS");
                v.override_active = f("PACMOD_SYSTEM_OVERRIDE_ACTIVE") || f("OVERRIDE_STATUS");
                v.fault = f("PACMOD_SYSTEM_FAULT_ACTIVE") || f("CONFIG_FAULT_ACTIVE");
                v.timeout = [
                    "USR_CAN_TIMEOUT",
                    "STR_CAN_TIMEOUT",
                    "BRK_CAN_TIMEOUT",
                    "VEH_CAN_TIMEOUT",
                    "PACMOD_SUBSYSTEM_TIMEOUT",
                ]
                .iter()
                .any(|n| f(n));
                signal::GLOBAL
            }
            _ => return None,
        };
        // PacMOD 3 system reports carry their own header: faults and timeouts add up.
        if has_header {
            if header_faults.iter().any(|n| r.flag(n) == Some(true)) {
                v.fault = true;
            }
            if r.flag("COMMAND_TIMEOUT") == Some(true) {
                v.timeout = true;
            }
            if r.flag("OVERRIDE_ACTIVE") == Some(true) {
                v.override_active = true;
            }
        }
        v.signal_time_us[sig] = Some(t_us);
        v.signal_period_us[sig] = if r.def.cycle_ms > 0 {
            r.def.cycle_ms as i64 * 1000
        } else {
            (self.cfg.default_period_s * 1e6) as i64
        };
        Some(sig)
    }

    /// Bit mask of the signals received at least once.
    pub fn seen_mask(&self) -> u32 {
        self.view
            .signal_time_us
            .iter()
            .enumerate()
            .filter(|(_, t)| t.is_some())
            .fold(0, |m, (i, _)| m | 1 << i)
    }

    /// Bit mask of the signals not received for `stale_periods` periods as of `now_us`.
    pub fn stale_mask(&self, now_us: i64) -> u32 {
        let mut m = 0;
        for i in 0..signal::COUNT {
            if let Some(t) = self.view.signal_time_us[i]
                && (now_us - t) as f64
                    > self.cfg.stale_periods * self.view.signal_period_us[i] as f64
            {
                m |= 1 << i;
            }
        }
        m
    }
}

/// Decides when a burst of reports is complete: PacMOD sends each cycle's reports back to back
/// (≥ 0.5 ms apart), then pauses for the rest of the 33 ms cycle.
#[derive(Debug, Clone)]
pub struct BurstCoalescer {
    gap_us: i64,
    pending_since: Option<i64>,
    last_us: i64,
}

impl BurstCoalescer {
    /// A burst ends after `gap_us` without frames.
    pub fn new(gap_us: i64) -> Self {
        BurstCoalescer {
            gap_us,
            pending_since: None,
            last_us: i64::MIN,
        }
    }

    /// Call before applying a frame at `t_us`: true when the pending update (of the previous
    /// burst) must be published first.
    pub fn before_frame(&mut self, t_us: i64) -> bool {
        let flush = self.pending_since.is_some() && t_us - self.last_us > self.gap_us;
        if flush {
            self.pending_since = None;
        }
        self.last_us = t_us;
        flush
    }

    /// Call after a frame updated the view.
    pub fn updated(&mut self, t_us: i64) {
        self.pending_since.get_or_insert(t_us);
    }

    /// Call when no frame arrived: true when the pending update must be published now.
    pub fn idle(&mut self, now_us: i64) -> bool {
        let flush = self.pending_since.is_some() && now_us - self.last_us > self.gap_us;
        if flush {
            self.pending_since = None;
        }
        flush
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Profile, decode};

    #[test]
    fn steering_maps() {
        let r = SteeringMap::Ratio {
            ratio: 20.0,
            offset_rad: 0.1,
        };
        assert!((r.road_wheel(2.1) - 0.1).abs() < 1e-12);
        let q = SteeringMap::Quadratic {
            a1: 21.775,
            a2: -0.1084,
            offset_rad: 0.0,
            max_road_deg: 35.0,
        };
        // sw = −0.1084·20² + 21.775·20 = 392.14° for δ = 20°; mirrored for negative.
        assert!((q.road_wheel(392.14f64.to_radians()).to_degrees() - 20.0).abs() < 1e-9);
        assert!((q.road_wheel(-392.14f64.to_radians()).to_degrees() + 20.0).abs() < 1e-9);
        assert!((q.road_wheel(1000f64.to_radians()).to_degrees() - 35.0).abs() < 1e-9);
    }

    #[test]
    fn reports_fold_into_the_view_and_go_stale() {
        let p = Profile::Pacmod3V12_3_0;
        let mut v = Vehicle::new(VehicleConfig::default());
        let s = decode(p, 0x22C, &[0x01, 0xFB, 0x2E, 0x09, 0xC4, 0x09, 0xC2, 0x00]).unwrap();
        assert_eq!(v.apply(1_000, p.protocol(), &s), Some(signal::STEERING));
        let sp = decode(p, 0x400, &[0xFF, 0x88, 0x01]).unwrap();
        v.apply(5_000, p.protocol(), &sp);
        let view = v.view();
        assert_eq!(view.steering_wheel_manual_rad, -1.234);
        assert!((view.road_wheel_angle_rad + 1.234 / 21.5).abs() < 1e-12);
        assert_eq!((view.speed_mps, view.speed_valid), (-1.2, true));
        assert_eq!(v.seen_mask(), 0b11);
        assert_eq!(v.stale_mask(90_000), 0);
        assert_eq!(
            v.stale_mask(100_800),
            0b01,
            "steering (t = 1 ms) stale after 3 × 33 ms, speed (t = 5 ms) not yet"
        );
    }

    #[test]
    fn bursts_coalesce() {
        let mut c = BurstCoalescer::new(5_000);
        assert!(!c.before_frame(0));
        c.updated(0);
        assert!(!c.before_frame(600));
        c.updated(600);
        assert!(!c.idle(3_000));
        assert!(c.idle(6_000));
        assert!(!c.before_frame(33_000));
        c.updated(33_000);
        assert!(
            c.before_frame(66_000),
            "the next burst flushes the previous one"
        );
    }
}
