//! The VN-300's mounting kept honest while driving (`estimator.geometry.online`): where its
//! IMU sits from the rear axle (x, y), its yaw against the vehicle axis, and where its position
//! point sits from its IMU (x, y), as slowly varying states of a small filter beside the pose
//! filter, started from the configuration with `estimator.geometry.arm_sigma_m` and
//! `yaw_sigma_rad`. The pose filter then fuses the INS at the points and yaw this filter gives.
//!
//! The measurements are the one kinematic model of `trolley calibrate vehicle`
//! (the vehicle fit of `trolley-calib`, [`crate::planar::point_velocity`]): the rear axle moves
//! without side-slip, a point at (x, y) from it at v + ω × (x, y). In the VN-300's frame, yawed
//! by ψₘ, its IMU's velocity (u, w) is, to first order in ψₘ,
//!
//! * lateral: w = ω·x − ψₘ·u — turns tell x, any motion tells ψₘ;
//! * forward: u = v_wheel/s − ω·y + ψₘ·w — turns tell y (the wheel speed over the pose
//!   filter's scale s is the rear axle's speed);
//!
//! and over a span of [`SPAN_S`] the INS position's change less its integrated velocity is the
//! change of R(θ)·d, d the position point's offset from the IMU (θ the vehicle's heading):
//! turns tell d. Every measurement comes from the VN-300's own velocity, yaw, position and
//! gyro and the wheel speed — none from the pose filter's position — so the two filters do not
//! feed each other's errors back. Kept apart from the pose filter's state, the five states cost
//! a 5×5 update at ≤ 10 Hz instead of widening every update of the pose filter.
//!
//! Units: m, rad; body FLU from the rear axle; ENU world.

use crate::kalman::{Kalman, Limits, Measurement};
use crate::planar::point_velocity;
use crate::state::Named;
use nalgebra::{SMatrix, SVector};
use trolley_geo::wrap;
use trolley_msgs::Nanos;

/// The geometry's state blocks.
pub mod state {
    use crate::state::Block;

    /// The VN-300's IMU (where its velocity is), x forward and y left of the rear axle, m.
    pub const IMU_POINT: Block = Block::first(2);
    /// Its yaw against the vehicle axis (its yaw is the vehicle's plus this), rad.
    pub const YAW: Block = IMU_POINT.then(1);
    /// Its position point's offset from its IMU, vehicle x and y, m.
    pub const POSITION_OFFSET: Block = YAW.then(2);
    /// Number of states.
    pub const N: usize = POSITION_OFFSET.end();
}

use state::{IMU_POINT, N, POSITION_OFFSET, YAW};

/// The states as health reports them (`EstimatorStatus.calibration`).
pub const NAMED: [Named; 3] = [
    Named {
        name: "mount_imu",
        block: IMU_POINT,
        unit: "m",
    },
    Named {
        name: "mount_yaw",
        block: YAW,
        unit: "rad",
    },
    Named {
        name: "mount_position_offset",
        block: POSITION_OFFSET,
        unit: "m",
    },
];

/// The INS velocity counts at most this often, s (its errors are slow: more samples would
/// only make the filter sure of them).
const VELOCITY_PERIOD_S: f64 = 0.1;
/// The velocity tells the mounting only above this forward speed, m/s.
const MOVING_MPS: f64 = 1.0;
/// The span over which the position's change is compared with its integrated velocity, s.
pub const SPAN_S: f64 = 2.0;
/// A span needs this much heading change to tell the offset, rad.
const SPAN_MIN_TURN_RAD: f64 = 0.05;
/// An INS gap longer than this breaks the velocity's integral, s.
const MAX_GAP_S: f64 = 0.5;
/// After the INS was unaided it pulls its position back to the fixes, a motion its velocity
/// does not carry: spans start this long after it is aided again, s.
const SETTLE_S: f64 = 30.0;
/// An estimate is used once its σ is at most this, m (`trolley calibrate vehicle` reports a
/// lever arm up to the same σ).
pub const DETERMINED_ARM_SIGMA_M: f64 = 0.1;
/// The mounting yaw is used once its σ is at most this, rad (0.3°).
pub const DETERMINED_YAW_SIGMA_RAD: f64 = 0.005;
/// A wheel speed older than this does not make a forward measurement, s.
pub const WHEEL_MAX_AGE_S: f64 = 0.1;

/// The VN-300's mounting in use: the configured one, or the online estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mounting {
    /// Its IMU, body FLU from the rear axle, m (where its velocity is).
    pub imu_m: [f64; 3],
    /// Its position point, m.
    pub ins_m: [f64; 3],
    /// Its yaw against the vehicle axis, rad.
    pub ins_yaw_rad: f64,
}

impl Mounting {
    /// The configured mounting.
    pub fn configured(m: &crate::config::Mounts) -> Self {
        Mounting {
            imu_m: m.imu_m,
            ins_m: m.ins_m,
            ins_yaw_rad: m.ins_yaw_rad,
        }
    }

    /// The VN-300's yaw (rad) as the vehicle's.
    pub fn vehicle_yaw(&self, ins_yaw: f64) -> f64 {
        if self.ins_yaw_rad == 0.0 {
            ins_yaw
        } else {
            wrap(ins_yaw - self.ins_yaw_rad)
        }
    }
}

/// How the geometry's states may wander and where they start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeometryNoise {
    /// σ of the configured points when the estimator starts, m.
    pub arm_sigma: f64,
    /// σ of the configured yaw, rad.
    pub yaw_sigma: f64,
    /// Random walk of the points, m/√s.
    pub arm_walk: f64,
    /// Random walk of the yaw, rad/√s.
    pub yaw_walk: f64,
}

/// One INS sample as the geometry reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InsSample {
    /// Time of validity.
    pub t: Nanos,
    /// Position, ENU east and north, m.
    pub position: [f64; 2],
    /// The IMU's velocity, ENU east and north, m/s.
    pub velocity: [f64; 2],
    /// Velocity σ, m/s.
    pub velocity_sigma: f64,
    /// Position white noise σ (with what the innovations say of it), m.
    pub position_sigma: f64,
    /// The INS's own yaw (not yet turned to the vehicle's), rad.
    pub yaw: f64,
}

/// What the geometry knows besides the INS sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aiding {
    /// The gyro's z rate with its bias removed, rad/s, when fresh.
    pub yaw_rate: Option<f64>,
    /// σ of that rate, rad/s.
    pub yaw_rate_sigma: f64,
    /// The rear axle's speed from the wheels (report over the scale) and its σ, m/s, when
    /// fresh.
    pub wheel_speed: Option<(f64, f64)>,
    /// How far the INS position's slowly varying error may change over a span, σ per axis, m.
    pub span_wander_sigma: f64,
    /// The χ² gates by measurement dimension (index 1–3, as the pose filter's).
    pub gates: [f64; 4],
}

/// The span's start: time, position less integrated velocity (m), the INS's yaw.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SpanStart {
    t: Nanos,
    q: [f64; 2],
    yaw: f64,
}

/// The geometry filter.
#[derive(Debug, Clone, PartialEq)]
pub struct Geometry {
    k: Kalman<N>,
    noise: GeometryNoise,
    /// The configured mounting it started from (and the heights, which it does not estimate).
    configured: Mounting,
    /// When the states were last predicted.
    t: Option<Nanos>,
    /// The previous INS sample: time, velocity, and the velocity's integral so far, m.
    prev: Option<(Nanos, [f64; 2], [f64; 2])>,
    span: Option<SpanStart>,
    aided_since: Option<Nanos>,
    last_velocity: Option<Nanos>,
    /// Updates applied and rejected: velocity rows, spans.
    pub counts: GeometryCounts,
}

/// What the geometry filter fused.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GeometryCounts {
    /// Velocity updates applied.
    pub velocity: u64,
    /// Span updates applied.
    pub span: u64,
    /// Updates gated out.
    pub rejected: u64,
}

const LIMITS: Limits = Limits {
    max_variance: 100.0,
    min_variance: 1e-12,
};

impl Geometry {
    /// Starts from the configured mounting `m` with `noise`'s σ.
    pub fn new(m: &Mounting, noise: GeometryNoise) -> Self {
        let x = SVector::from([
            m.imu_m[0],
            m.imu_m[1],
            m.ins_yaw_rad,
            m.ins_m[0] - m.imu_m[0],
            m.ins_m[1] - m.imu_m[1],
        ]);
        let (a, y) = (noise.arm_sigma.powi(2), noise.yaw_sigma.powi(2));
        let mut angles = [false; N];
        angles[YAW.idx] = true;
        Geometry {
            k: Kalman::with_angles(x, [a, a, y, a, a], angles),
            noise,
            configured: *m,
            t: None,
            prev: None,
            span: None,
            aided_since: None,
            last_velocity: None,
            counts: GeometryCounts::default(),
        }
    }

    /// The mounting in use: each estimate once the drive has determined it (σ at most
    /// [`DETERMINED_ARM_SIGMA_M`], [`DETERMINED_YAW_SIGMA_RAD`]), else the configured value
    /// it started from — never a number the data has not told.
    pub fn mounting(&self) -> Mounting {
        let c = &self.configured;
        let pick = |i: usize, limit: f64, configured: f64| match self.estimate(i) {
            (v, s) if s <= limit => v,
            _ => configured,
        };
        let arm = DETERMINED_ARM_SIGMA_M;
        let imu = [
            pick(IMU_POINT.at(0), arm, c.imu_m[0]),
            pick(IMU_POINT.at(1), arm, c.imu_m[1]),
        ];
        let offset = [
            pick(POSITION_OFFSET.at(0), arm, c.ins_m[0] - c.imu_m[0]),
            pick(POSITION_OFFSET.at(1), arm, c.ins_m[1] - c.imu_m[1]),
        ];
        Mounting {
            imu_m: [imu[0], imu[1], c.imu_m[2]],
            ins_m: [imu[0] + offset[0], imu[1] + offset[1], c.ins_m[2]],
            ins_yaw_rad: pick(YAW.idx, DETERMINED_YAW_SIGMA_RAD, c.ins_yaw_rad),
        }
    }

    /// State `i`'s estimate and σ (indices of [`state`]).
    pub fn estimate(&self, i: usize) -> (f64, f64) {
        self.k.estimate(i)
    }

    /// Random walk up to `t`.
    fn predict(&mut self, t: Nanos) {
        let dt = self.t.map_or(0.0, |l| t.since(l).secs().max(0.0));
        self.t = Some(self.t.map_or(t, |l| l.max(t)));
        if dt <= 0.0 {
            return;
        }
        let (a, y) = (
            self.noise.arm_walk.powi(2) * dt,
            self.noise.yaw_walk.powi(2) * dt,
        );
        for (i, q) in [a, a, y, a, a].into_iter().enumerate() {
            self.k.p[(i, i)] += q;
        }
    }

    /// Takes one GNSS-aided INS sample (the estimator offers no other: an unaided stretch is
    /// a gap in the samples): the velocity (at most every 0.1 s, while moving) and, every
    /// [`SPAN_S`], the span since the last.
    pub fn observe(&mut self, s: &InsSample, aid: &Aiding) {
        let gap = self
            .prev
            .is_none_or(|(t, _, _)| s.t.since(t).secs() > MAX_GAP_S || s.t < t);
        let integral = match self.prev {
            Some((t, v, i)) if !gap => {
                let dt = s.t.since(t).secs();
                [
                    i[0] + 0.5 * (v[0] + s.velocity[0]) * dt,
                    i[1] + 0.5 * (v[1] + s.velocity[1]) * dt,
                ]
            }
            _ => [0.0; 2],
        };
        self.prev = Some((s.t, s.velocity, integral));
        // A gap (an outage, a restart) is a new start of the aiding.
        if gap {
            self.aided_since = Some(s.t);
            self.span = None;
        }
        self.predict(s.t);
        let Some(omega) = aid.yaw_rate else {
            return;
        };
        let due = self
            .last_velocity
            .is_none_or(|l| s.t.since(l).secs() >= VELOCITY_PERIOD_S);
        if due {
            self.last_velocity = Some(s.t);
            self.velocity(s, omega, aid);
        }
        let q = [s.position[0] - integral[0], s.position[1] - integral[1]];
        let settled = self
            .aided_since
            .is_some_and(|a| s.t.since(a).secs() >= SETTLE_S);
        let here = SpanStart {
            t: s.t,
            q,
            yaw: s.yaw,
        };
        match self.span {
            Some(start) if s.t.since(start.t).secs() >= SPAN_S => {
                if settled {
                    self.span_update(&start, &here, s, aid);
                }
                self.span = Some(here);
            }
            None if settled && !gap => self.span = Some(here),
            _ => {}
        }
    }

    /// The velocity rows: lateral always, forward with a fresh wheel speed.
    fn velocity(&mut self, s: &InsSample, omega: f64, aid: &Aiding) {
        let (sn, cs) = s.yaw.sin_cos();
        let [ve, vn] = s.velocity;
        let (u, w) = (ve * cs + vn * sn, -ve * sn + vn * cs);
        if u.abs() < MOVING_MPS {
            return;
        }
        let x = &self.k.x;
        let (px, py, psi) = (x[IMU_POINT.at(0)], x[IMU_POINT.at(1)], x[YAW.idx]);
        // The rate's noise through the lever arm.
        let rate = |arm: f64| (aid.yaw_rate_sigma * arm).powi(2);
        let sv2 = s.velocity_sigma.powi(2);
        // Lateral: w = ω·x − ψₘ·u (the model's columns: a point at (1, 0)).
        let x_col = point_velocity(0.0, omega, [1.0, 0.0])[1];
        let mut hm = SMatrix::<f64, 1, N>::zeros();
        hm[IMU_POINT.at(0)] = x_col;
        hm[YAW.idx] = -u;
        let h = x_col * px - psi * u;
        if self.fuse(Measurement::scalar(w, h, hm, sv2 + rate(px)), aid.gates[1]) {
            self.counts.velocity += 1;
        }
        // Forward: u = v − ω·y + ψₘ·w.
        if let Some((v, sigma_v)) = aid.wheel_speed {
            let y_col = point_velocity(0.0, omega, [0.0, 1.0])[0];
            let mut hm = SMatrix::<f64, 1, N>::zeros();
            hm[IMU_POINT.at(1)] = y_col;
            hm[YAW.idx] = w;
            let x = &self.k.x;
            let h = point_velocity(v, omega, [0.0, x[IMU_POINT.at(1)]])[0] + x[YAW.idx] * w;
            let r = sv2 + sigma_v.powi(2) + rate(py);
            if self.fuse(Measurement::scalar(u, h, hm, r), aid.gates[1]) {
                self.counts.velocity += 1;
            }
        }
    }

    /// The span from `start` to `end` (the sample `s`'s): Δ(p − ∫v) = (R(θ₁) − R(θ₀))·d.
    fn span_update(&mut self, start: &SpanStart, end: &SpanStart, s: &InsSample, aid: &Aiding) {
        if wrap(end.yaw - start.yaw).abs() < SPAN_MIN_TURN_RAD {
            return;
        }
        let psi = self.k.x[YAW.idx];
        let turn = |yaw: f64| {
            let (sn, cs) = (yaw - psi).sin_cos();
            SMatrix::<f64, 2, 2>::new(cs, -sn, sn, cs)
        };
        let jd = turn(end.yaw) - turn(start.yaw);
        let mut hm = SMatrix::<f64, 2, N>::zeros();
        for r in 0..2 {
            for c in 0..2 {
                hm[(r, POSITION_OFFSET.at(c))] = jd[(r, c)];
            }
        }
        let d = SVector::from([
            self.k.x[POSITION_OFFSET.at(0)],
            self.k.x[POSITION_OFFSET.at(1)],
        ]);
        let h = jd * d;
        let z = SVector::from([end.q[0] - start.q[0], end.q[1] - start.q[1]]);
        let r = 2.0 * s.position_sigma.powi(2) + aid.span_wander_sigma.powi(2);
        let m = Measurement::isotropic(z, h, hm, r);
        if self.fuse(m, aid.gates[2]) {
            self.counts.span += 1;
        }
    }

    /// The gated update; true when applied (a rejection is counted).
    fn fuse<const M: usize>(&mut self, m: Measurement<'_, N, M>, gate: f64) -> bool {
        let applied = matches!(
            self.k.fuse(m, gate, &LIMITS).outcome,
            crate::kalman::UpdateOutcome::Applied(_)
        );
        if !applied {
            self.counts.rejected += 1;
        }
        applied
    }

    /// The states as health reports them, each axis with its σ.
    pub fn calibration(&self) -> impl Iterator<Item = super::Calibration> + '_ {
        super::Calibration::of(&NAMED, move |i| self.estimate(i))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NOISE: GeometryNoise = GeometryNoise {
        arm_sigma: 1.0,
        yaw_sigma: 0.05,
        arm_walk: 1e-4,
        yaw_walk: 1e-6,
    };

    fn aid(yaw_rate: f64, wheel: f64) -> Aiding {
        Aiding {
            yaw_rate: Some(yaw_rate),
            yaw_rate_sigma: 2e-3,
            wheel_speed: Some((wheel, 0.05)),
            span_wander_sigma: 0.01,
            gates: crate::chi2::gates(1e-3),
        }
    }

    /// A cart driving circles of alternating direction with the VN-300 at `imu` (yawed
    /// `yaw`), its position point `offset` ahead of its IMU; the samples at 50 Hz for `secs`.
    fn drive(imu: [f64; 2], yaw: f64, offset: [f64; 2], secs: f64) -> Vec<(InsSample, Aiding)> {
        let (mut e, mut n, mut th) = (0.0, 0.0, 0.3f64);
        let dt = 0.02;
        let v = 3.0;
        let mut out = Vec::new();
        for k in 0..(secs / dt) as usize {
            let t = k as f64 * dt;
            let omega = if ((t / 20.0) as usize).is_multiple_of(2) {
                0.3
            } else {
                -0.25
            };
            let (s, c) = th.sin_cos();
            let world = |p: [f64; 2]| [c * p[0] - s * p[1], s * p[0] + c * p[1]];
            let pv = point_velocity(v, omega, imu);
            let vel = world(pv);
            let at = world([imu[0] + offset[0], imu[1] + offset[1]]);
            let sample = InsSample {
                t: Nanos::from_secs(t),
                position: [e + at[0], n + at[1]],
                velocity: vel,
                velocity_sigma: 0.02,
                position_sigma: 0.02,
                yaw: wrap(th + yaw),
            };
            out.push((sample, aid(omega, v)));
            e += v * (th + 0.5 * omega * dt).cos() * dt;
            n += v * (th + 0.5 * omega * dt).sin() * dt;
            th = wrap(th + omega * dt);
        }
        out
    }

    #[test]
    fn a_drive_with_turns_moves_a_wrong_configuration_to_the_true_mounting() {
        let configured = Mounting {
            imu_m: [0.0, 0.0, 0.5],
            ins_m: [1.0, 0.0, 0.7],
            ins_yaw_rad: 0.0,
        };
        let mut g = Geometry::new(&configured, NOISE);
        let (imu, yaw, offset) = ([2.3, 0.4], 0.0175, [0.2, -0.1]);
        for (s, a) in drive(imu, yaw, offset, 120.0) {
            g.observe(&s, &a);
        }
        let m = g.mounting();
        let close = |got: f64, truth: f64, tol: f64| (got - truth).abs() < tol;
        assert!(
            close(m.imu_m[0], 2.3, 0.01) && close(m.imu_m[1], 0.4, 0.02),
            "{m:?}"
        );
        assert!(close(m.ins_yaw_rad, yaw, 1e-3), "{m:?}");
        assert!(
            close(m.ins_m[0], 2.5, 0.05) && close(m.ins_m[1], 0.3, 0.05),
            "{m:?}"
        );
        assert_eq!(
            [m.imu_m[2], m.ins_m[2]],
            [0.5, 0.7],
            "heights stay as configured"
        );
        for i in 0..N {
            let (v, s) = g.estimate(i);
            assert!(s < 0.05 && v.is_finite(), "state {i}: σ {s}");
        }
        assert!(
            g.counts.span > 10 && g.counts.velocity > 1000,
            "{:?}",
            g.counts
        );
    }

    #[test]
    fn a_straight_drive_leaves_the_lever_arm_as_configured_and_uncertain() {
        let configured = Mounting {
            imu_m: [0.0, 0.0, 0.0],
            ins_m: [0.0, 0.0, 0.0],
            ins_yaw_rad: 0.0,
        };
        let mut g = Geometry::new(&configured, NOISE);
        for (mut s, mut a) in drive([2.0, 0.0], 0.01, [0.0, 0.0], 1.0) {
            // A straight line: no yaw rate.
            a.yaw_rate = Some(0.0);
            s.velocity = [3.0 * 0.3f64.cos(), 3.0 * 0.3f64.sin()];
            s.yaw = 0.3 + 0.01;
            g.observe(&s, &a);
        }
        let (x, sx) = g.estimate(IMU_POINT.at(0));
        assert_eq!(x, 0.0);
        assert!(sx > 0.99, "σ {sx}");
        let (yaw, sy) = g.estimate(YAW.idx);
        assert!((yaw - 0.01).abs() < 1e-3 && sy < 0.005, "{yaw} ± {sy}");
    }

    #[test]
    fn the_configured_mounting_is_where_it_starts() {
        let m = Mounting {
            imu_m: [0.1, 0.2, 0.3],
            ins_m: [1.1, 0.4, 0.5],
            ins_yaw_rad: 0.01,
        };
        let g = Geometry::new(&m, NOISE);
        let got = g.mounting();
        assert_eq!(got.imu_m, m.imu_m);
        assert!((got.ins_m[0] - 1.1).abs() < 1e-12 && (got.ins_m[1] - 0.4).abs() < 1e-12);
        assert_eq!(got.ins_yaw_rad, 0.01);
        assert_eq!(g.calibration().count(), 5);
    }
}
