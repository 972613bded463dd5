//! The estimator's rules, the same for both filters: which mode the pose is in, when the cart
//! counts as standing, when GNSS is used, when a run of rejected fixes re-anchors the filter,
//! and where a heading comes from when no sensor gives one.

use super::engine::Engine;
use super::filter::Fix;
use crate::config::ModeSetting;
use crate::kalman::UpdateOutcome;
use trolley_geo::wrap;
use trolley_msgs::{Nanos, PoseMode, Source};

/// The GNSS track restarts when the gyro turned more than this since it started, rad.
const TRACK_MAX_TURN_RAD: f64 = 0.1;

/// The smallest σ of a heading from the GNSS track, rad.
const TRACK_HEADING_SIGMA_MIN: f64 = 0.05;

impl Engine {
    /// The newest wheel speed is below the stationary threshold (the detector's hysteresis
    /// keeps it stationary up to `moving_speed` while the cart starts to roll).
    pub(super) fn wheels_stand(&self) -> bool {
        self.core
            .last_speed
            .is_none_or(|(_, v)| v.abs() < self.params.cfg.stationary.speed)
    }

    /// Input `src` arrived within `timing.input_timeout_s` before `t`.
    pub(super) fn fresh(&self, src: Source, t: Nanos) -> bool {
        let timeout = self.params.cfg.timing.input_timeout_s;
        self.core.last_input[src].is_some_and(|l| t.since(l).secs() <= timeout)
    }

    /// A usable INS solution arrived within `timing.input_timeout_s` before `t`.
    pub(super) fn fresh_ins(&self, t: Nanos) -> bool {
        let timeout = self.params.cfg.timing.input_timeout_s;
        self.core
            .ins_usable_at
            .is_some_and(|u| t.since(u).secs() <= timeout)
    }

    /// GNSS fixes are fused: in mode `raw`, and in `auto` while the INS is not fresh.
    pub(super) fn gnss_in_use(&self, t: Nanos) -> bool {
        let mode = self.params.cfg.mode;
        matches!(self.core.mode, PoseMode::Raw)
            || mode == ModeSetting::Raw
            || (mode == ModeSetting::Auto && !self.fresh_ins(t))
    }

    /// The mode at `t`: the configured one while its source is usable, else dead reckoning
    /// (`auto`: the INS, else GNSS).
    pub(super) fn select_mode(&mut self, t: Nanos) {
        let timeout = Nanos::from_secs(self.params.cfg.timing.input_timeout_s);
        let ins_ok = self
            .core
            .ins_usable_at
            .is_some_and(|u| t.since(u) <= timeout);
        let gnss_ok = self
            .core
            .gnss_usable_at
            .is_some_and(|u| t.since(u) <= timeout + timeout);
        self.core.mode = if !self.initialized() {
            PoseMode::Initializing
        } else {
            match self.params.cfg.mode {
                ModeSetting::Ins if ins_ok => PoseMode::Ins,
                ModeSetting::Raw if gnss_ok => PoseMode::Raw,
                ModeSetting::Auto if ins_ok => PoseMode::Ins,
                ModeSetting::Auto if gnss_ok => PoseMode::Raw,
                _ => PoseMode::DeadReckoning,
            }
        };
    }

    /// Re-anchoring: after rejecting the absolute source for `reanchor_after_s` while moving,
    /// the position is put on the fix `z` (of the point at `arm`, σ `sigma`).
    pub(super) fn after_absolute(
        &mut self,
        out: UpdateOutcome,
        z: [f64; 3],
        sigma: [f64; 3],
        arm: [f64; 3],
        fix: Fix,
        t: Nanos,
    ) {
        match out {
            UpdateOutcome::Rejected(_) => {
                if fix == Fix::Ins {
                    self.core.last_ins_rejected = true;
                } else {
                    self.core.last_gnss_rejected = true;
                }
                let since = *self.core.reject_run_since.get_or_insert(t);
                if t.since(since).secs() >= self.params.cfg.gating.reanchor_after_s {
                    self.reanchor(fix, z, sigma, arm);
                    self.core.counts.reanchors += 1;
                    self.core.last_reanchor = Some(t);
                    self.core.reject_run_since = None;
                }
            }
            UpdateOutcome::Applied(_) => {
                self.core.reject_run_since = None;
                if fix == Fix::Ins {
                    self.core.last_ins_rejected = false;
                } else {
                    self.core.last_gnss_rejected = false;
                }
            }
            UpdateOutcome::Singular => {}
        }
    }

    /// A heading from the GNSS track for a slow vehicle with no compass and no GNSS course:
    /// once the fixes have moved `track_heading_m` from where the track started while the gyro
    /// turned less than 0.1 rad, the bearing of that displacement (reversed when reversing),
    /// with σ = atan(2·σ_fix / distance). A turn or a stop restarts the track.
    pub(super) fn track_heading(&mut self, enu: [f64; 2], t: Nanos) -> Option<(f64, f64)> {
        let gnss = &self.params.cfg.gnss;
        let moving = self
            .core
            .last_speed
            .is_none_or(|(_, v)| v.abs() > gnss.track_min_speed_mps);
        let Some((_, start, yaw)) = self.core.track.filter(|_| moving) else {
            self.core.track = Some((t, enu, 0.0));
            return None;
        };
        if yaw.abs() > TRACK_MAX_TURN_RAD {
            self.core.track = Some((t, enu, 0.0));
            return None;
        }
        let (de, dn) = (enu[0] - start[0], enu[1] - start[1]);
        let dist = de.hypot(dn);
        if dist < gnss.track_heading_m {
            return None;
        }
        self.core.track = None;
        let reversing = self.core.last_speed.is_some_and(|(_, v)| v < 0.0);
        let bearing = dn.atan2(de) + if reversing { std::f64::consts::PI } else { 0.0 };
        let sigma = (2.0 * gnss.pos_sigma_floor / dist)
            .atan()
            .max(TRACK_HEADING_SIGMA_MIN);
        Some((wrap(bearing), sigma))
    }
}
