//! What the estimator did with its inputs, per input stream ([`Source`]) and per kind of
//! measurement update ([`Aid`], PX4's "aid source"): counts, and a record of the last one — the
//! arrival's verdict, or the update's innovation, its variance, its test against the gate and
//! whether it was fused. The estimator's health publishes these, so a consumer or `trolley echo`
//! can see why an input was refused.

use crate::kalman::{RECORDED_ROWS, Update, UpdateOutcome};
use serde::Serialize;
use trolley_msgs::{AidRecord, Nanos, PerSource};
pub use trolley_msgs::{Arrival, Verdict};

/// A kind of measurement update: one per model the filters fuse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Aid {
    /// The gyro's z rate (the planar filter; the 3D filter takes the IMU as its control input).
    Gyro,
    /// The wheel speed.
    Speed,
    /// The kinematic bicycle model's yaw rate from the road-wheel angle.
    Bicycle,
    /// The non-holonomic constraint: no lateral or vertical body speed (3D filter).
    Nhc,
    /// A GNSS position fix.
    GnssPosition,
    /// A GNSS velocity.
    GnssVelocity,
    /// An INS position (with the INS's error as states).
    InsPosition,
    /// An INS velocity.
    InsVelocity,
    /// The INS attitude (yaw in the planar filter; roll, pitch and yaw in 3D).
    InsAttitude,
    /// An INS position at standstill: it corrects only the INS's error states.
    InsAtRest,
    /// The dual-antenna heading (mode `raw`).
    Compass,
    /// Zero velocity at standstill.
    Zupt,
    /// Zero angular rate at standstill.
    Zaru,
}

/// Number of [`Aid`] kinds.
pub const AIDS: usize = 13;

impl Aid {
    /// Every kind, in table order.
    pub const ALL: [Aid; AIDS] = [
        Aid::Gyro,
        Aid::Speed,
        Aid::Bicycle,
        Aid::Nhc,
        Aid::GnssPosition,
        Aid::GnssVelocity,
        Aid::InsPosition,
        Aid::InsVelocity,
        Aid::InsAttitude,
        Aid::InsAtRest,
        Aid::Compass,
        Aid::Zupt,
        Aid::Zaru,
    ];

    /// The short name (health, `trolley tune`'s NIS table).
    pub const fn name(self) -> &'static str {
        match self {
            Aid::Gyro => "gyro",
            Aid::Speed => "speed",
            Aid::Bicycle => "bicycle",
            Aid::Nhc => "nhc",
            Aid::GnssPosition => "gnss_pos",
            Aid::GnssVelocity => "gnss_vel",
            Aid::InsPosition => "ins",
            Aid::InsVelocity => "ins_vel",
            Aid::InsAttitude => "attitude",
            Aid::InsAtRest => "ins_at_rest",
            Aid::Compass => "compass",
            Aid::Zupt => "zupt",
            Aid::Zaru => "zaru",
        }
    }

    /// A pseudo-measurement (a constraint the estimator applies, not a sensor reading): its count
    /// follows the input rate, not the sensors.
    pub const fn is_pseudo(self) -> bool {
        matches!(self, Aid::Nhc | Aid::Zupt | Aid::Zaru)
    }

    const fn index(self) -> usize {
        self as usize
    }
}

/// One `T` per [`Aid`], indexed by it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PerAid<T>(pub [T; AIDS]);

impl<T> PerAid<T> {
    /// (kind, value) in [`Aid::ALL`] order.
    pub fn iter(&self) -> impl Iterator<Item = (Aid, &T)> {
        Aid::ALL.into_iter().zip(self.0.iter())
    }
}

impl<T> std::ops::Index<Aid> for PerAid<T> {
    type Output = T;
    fn index(&self, a: Aid) -> &T {
        &self.0[a.index()]
    }
}

impl<T> std::ops::IndexMut<Aid> for PerAid<T> {
    fn index_mut(&mut self, a: Aid) -> &mut T {
        &mut self.0[a.index()]
    }
}

impl<T: Serialize> Serialize for PerAid<T> {
    /// An object keyed by [`Aid::name`].
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(AIDS))?;
        for (k, v) in self.iter() {
            m.serialize_entry(k.name(), v)?;
        }
        m.end()
    }
}

/// The last update of a kind.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LastUpdate {
    /// When (the filter's time, ns of CLOCK_MONOTONIC).
    pub t: u64,
    /// What it did.
    pub verdict: Verdict,
    /// Its dimension.
    pub dim: usize,
    /// The innovation z − h(x) per row, in the measurement's unit (first three rows).
    pub innovation: [f64; RECORDED_ROWS],
    /// The innovation's variance per row, the diagonal of H·P·Hᵀ + R.
    pub variance: [f64; RECORDED_ROWS],
    /// d² over the gate: above 1 rejected (NaN when singular).
    pub test_ratio: f64,
}

/// Updates of one kind: counts, the normalised innovations (NIS), the log-likelihood share,
/// and the last one.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct AidStatus {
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
    /// This kind's share of the innovations' log-likelihood ([`crate::kalman::Likelihood`]),
    /// nats.
    pub log_likelihood: f64,
    /// The last update.
    pub last: Option<LastUpdate>,
}

impl AidStatus {
    /// The record the status message carries.
    pub fn record_msg(&self) -> AidRecord {
        let last = self.last;
        AidRecord {
            applied: self.applied,
            rejected: self.rejected,
            singular: self.singular,
            nis_mean: self.nis_mean(),
            last_ns: last.map_or(0, |l| l.t),
            innovation: last.map_or([0.0; 3], |l| l.innovation),
            innovation_variance: last.map_or([0.0; 3], |l| l.variance),
            test_ratio: last.map_or(0.0, |l| l.test_ratio),
            dim: self.dim as u32,
            last_verdict: last.map_or(0, |l| l.verdict as u32),
            ..AidRecord::default()
        }
    }

    /// Average NIS of the applied updates (≈ `dim` when the noise model is right).
    pub fn nis_mean(&self) -> f64 {
        if self.applied == 0 {
            0.0
        } else {
            self.nis_sum / self.applied as f64
        }
    }
}

/// The counters of one kind of update that a roll-back restores (they are re-counted as the
/// inputs are re-applied): part of the snapshots, so kept small.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct AidCounts {
    pub applied: u64,
    pub rejected: u64,
    pub singular: u64,
    pub nis_sum: f64,
    pub dim: usize,
    pub log_likelihood: f64,
}

impl AidCounts {
    /// Counts `u`.
    pub fn count(&mut self, u: &Update) {
        self.dim = u.dim;
        self.log_likelihood += u.log_likelihood;
        match u.outcome {
            UpdateOutcome::Applied(d2) => {
                self.applied += 1;
                self.nis_sum += d2;
            }
            UpdateOutcome::Rejected(_) => self.rejected += 1,
            UpdateOutcome::Singular => self.singular += 1,
        }
    }
}

impl LastUpdate {
    /// The record of `u`, made at `t`.
    pub(crate) fn of(u: &Update, t: Nanos) -> Self {
        LastUpdate {
            t: t.ns(),
            verdict: match u.outcome {
                UpdateOutcome::Applied(_) => Verdict::Fused,
                UpdateOutcome::Rejected(_) => Verdict::Rejected,
                UpdateOutcome::Singular => Verdict::Singular,
            },
            dim: u.dim,
            innovation: u.innovation,
            variance: u.variance,
            test_ratio: u.test_ratio(),
        }
    }
}

/// The inputs of one stream as they arrived.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct InputStatus {
    /// Received.
    pub received: u64,
    /// Refused for non-finite or invalid values.
    pub invalid: u64,
    /// Older than the history window.
    pub too_old: u64,
    /// More than `max_lead_s` ahead of the filter.
    pub from_future: u64,
    /// The last one: its time of validity (ns) and verdict.
    pub last: Option<(u64, Arrival)>,
}

impl InputStatus {
    /// Counts an arrival at `t` (its time of validity, ns).
    pub(crate) fn arrived(&mut self, t: Nanos, verdict: Arrival) {
        match verdict {
            Arrival::Accepted => {}
            Arrival::Invalid => self.invalid += 1,
            Arrival::TooOld => self.too_old += 1,
            Arrival::FromFuture => self.from_future += 1,
        }
        self.last = Some((t.ns(), verdict));
    }
}

/// Everything the estimator counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Stats {
    /// Per input stream: arrivals and refusals.
    pub inputs: PerSource<InputStatus>,
    /// Per kind of update: counts, NIS, the last one.
    pub aids: PerAid<AidStatus>,
    /// Times the whole input stream moved ahead and the filter followed it.
    pub time_jumps: u64,
    /// Inputs merged by rolling back.
    pub rolled_back: u64,
    /// Prediction steps clamped to `max_dt_s`.
    pub dt_clamped: u64,
    /// Re-anchors after a run of rejections.
    pub reanchors: u64,
    /// Absolute fixes held back at standstill (position kept).
    pub held_at_rest: u64,
}

/// The counters a roll-back restores: part of the state the inputs change (the re-applied
/// inputs count again).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Counts {
    pub aids: PerAid<AidCounts>,
    pub dt_clamped: u64,
    pub reanchors: u64,
    pub held_at_rest: u64,
}

/// What the estimator saw arrive, and the last update of each kind: outside the roll-back
/// snapshots — what arrived stays arrived, and the re-applied updates record their last again.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Observed {
    pub inputs: PerSource<InputStatus>,
    pub last: PerAid<Option<LastUpdate>>,
    pub time_jumps: u64,
    pub rolled_back: u64,
    /// (`seq`, receipt `host_mono_ns`) of the newest input accepted per source, before the
    /// sensor clock placed it: what the pose reports as `input_host_mono_ns` (latency probes
    /// measure from the receipt, not from the sensor instant).
    pub last_receipt: PerSource<(u64, u64)>,
}

impl Observed {
    pub fn new() -> Self {
        Observed {
            last_receipt: PerSource([(u64::MAX, 0); 4]),
            ..Observed::default()
        }
    }
}

impl Stats {
    /// The counters of `counts` and `observed` together.
    pub(crate) fn of(counts: &Counts, observed: &Observed) -> Stats {
        let mut aids = PerAid::<AidStatus>::default();
        for (aid, c) in counts.aids.iter() {
            aids[aid] = AidStatus {
                applied: c.applied,
                rejected: c.rejected,
                singular: c.singular,
                nis_sum: c.nis_sum,
                dim: c.dim,
                log_likelihood: c.log_likelihood,
                last: observed.last[aid],
            };
        }
        Stats {
            inputs: observed.inputs,
            aids,
            time_jumps: observed.time_jumps,
            rolled_back: observed.rolled_back,
            dt_clamped: counts.dt_clamped,
            reanchors: counts.reanchors,
            held_at_rest: counts.held_at_rest,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn update(outcome: UpdateOutcome) -> Update {
        Update {
            outcome,
            dim: 2,
            innovation: [0.3, -0.4, 0.0],
            variance: [0.01, 0.02, 0.0],
            log_likelihood: -1.5,
            gate: 13.82,
        }
    }

    #[test]
    fn an_update_is_counted_and_its_last_record_kept() {
        let (mut counts, mut observed) = (Counts::default(), Observed::new());
        for (u, t) in [
            (update(UpdateOutcome::Applied(2.0)), 5),
            (update(UpdateOutcome::Rejected(20.0)), 7),
        ] {
            counts.aids[Aid::GnssPosition].count(&u);
            observed.last[Aid::GnssPosition] = Some(LastUpdate::of(&u, Nanos(t)));
        }
        let s = Stats::of(&counts, &observed).aids[Aid::GnssPosition];
        assert_eq!((s.applied, s.rejected, s.singular), (1, 1, 0));
        assert_eq!(s.nis_mean(), 2.0);
        assert_eq!(s.log_likelihood, -3.0);
        let last = s.last.unwrap();
        assert_eq!((last.t, last.verdict, last.dim), (7, Verdict::Rejected, 2));
        assert!((last.test_ratio - 20.0 / 13.82).abs() < 1e-12);
        let singular = LastUpdate::of(&update(UpdateOutcome::Singular), Nanos(9));
        assert!(singular.test_ratio.is_nan());
    }

    #[test]
    fn every_aid_has_its_own_name_and_index() {
        let names: std::collections::HashSet<_> = Aid::ALL.iter().map(|a| a.name()).collect();
        assert_eq!(names.len(), AIDS);
        for (k, a) in Aid::ALL.iter().enumerate() {
            assert_eq!(a.index(), k);
        }
        let json = serde_json::to_string(&PerAid([1u8; AIDS])).unwrap();
        assert!(json.starts_with("{\"gyro\":1,\"speed\":1"), "{json}");
    }
}
