//! The estimator's counters: inputs received, refused and merged, and per measurement type the
//! updates applied, rejected by the gate and their normalised innovations (NIS).

use crate::ekf::UpdateOutcome;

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
    /// This type's share of the innovations' log-likelihood
    /// ([`crate::ekf::Likelihood`]), nats.
    pub log_likelihood: f64,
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
    /// INS velocity updates.
    pub ins_vel: UpdateStats,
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

impl Stats {
    /// Takes the arrival counters — what happened to inputs as they came in, before any filter
    /// update: received, refused, from the future, time jumps, roll-backs — from `now`. A
    /// roll-back restores a snapshot's update statistics, but must not forget arrivals.
    pub(crate) fn keep_arrivals(&mut self, now: &Stats) {
        self.received = now.received;
        self.invalid = now.invalid;
        self.too_old = now.too_old;
        self.from_future = now.from_future;
        self.time_jumps = now.time_jumps;
        self.rolled_back = now.rolled_back;
    }
}

/// Counts one update's outcome (`dim`: the measurement dimension).
pub(crate) fn record(s: &mut UpdateStats, out: UpdateOutcome, dim: usize) {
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
