//! `trolley tune`: the filter's noise parameters from a recorded drive, without truth.
//!
//! The estimator replays the drive (the same [`Estimator`] as `trolley replay`) and its
//! innovations' log-likelihood ([`crate::ekf::Likelihood`]) is maximised over a few `[estimator]`
//! keys by a coordinate search in log space (factors 2, √2, ⁴√2, within 1/20…20 of the
//! configured value). A key is identified when halving or doubling it from the optimum costs
//! more than [`IDENTIFIED_NATS`] of log-likelihood (a likelihood-ratio test at ≈ 95 %); keys
//! the drive cannot tell are left as configured and listed. The drive is refused when it has
//! too little motion or no absolute measurements, or when no key is identified.

use crate::{Estimator, FusionConfig, Input, ModeSetting, UpdateStats};

/// Log-likelihood a factor 2 must cost for a key to count as identified, nats (½·χ²₁ at 95 %).
pub const IDENTIFIED_NATS: f64 = 1.92;

/// Least driving (speed above 0.5 m/s) a drive must have, s.
pub const MIN_DRIVING_S: f64 = 20.0;

/// One tunable key: its name in `[estimator]` and where it lives in the configuration.
struct Key {
    name: &'static str,
    field: fn(&mut FusionConfig) -> &mut f64,
}

/// The process noise of the motion model, tuned in every mode.
const Q_ACCEL: Key = Key {
    name: "q_accel",
    field: |c| &mut c.q_accel,
};
const Q_YAW_ACCEL: Key = Key {
    name: "q_yaw_accel",
    field: |c| &mut c.q_yaw_accel,
};

/// Mode `ins`. Not `ins_error_tau_s`: the innovations see the INS error's density σ·√(2/τ)
/// far more than σ and τ apart, so σ is fitted at the configured τ. Fitted together on the
/// harsh profile, τ ran to 134 s (an error that looks like a bias while driving, which cannot
/// follow the INS at a stop) and the pose came out 2.7× worse against the truth.
const INS_KEYS: [Key; 4] = [
    Key {
        name: "ins_white_sigma_m",
        field: |c| &mut c.ins_white_sigma_m,
    },
    Key {
        name: "ins_error_sigma_m",
        field: |c| &mut c.ins_error_sigma_m,
    },
    Q_ACCEL,
    Q_YAW_ACCEL,
];

/// Mode `raw`.
const RAW_KEYS: [Key; 4] = [
    Key {
        name: "gnss_pos_sigma_floor",
        field: |c| &mut c.gnss_pos_sigma_floor,
    },
    Q_ACCEL,
    Q_YAW_ACCEL,
    Key {
        name: "gyro_sigma",
        field: |c| &mut c.gyro_sigma,
    },
];

/// What one replay gave: the log-likelihood and the NIS per dimension of each update type.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Score {
    /// The innovations' log-likelihood, nats.
    pub log_likelihood: f64,
    /// Mean NIS divided by the dimension, per update type that was applied (1 when the
    /// noise model fits).
    pub nis: Vec<(&'static str, f64)>,
}

/// The result of a tuning.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Tuned {
    /// The mode tuned (`ins` or `raw`; `auto` resolves to the one the drive used).
    pub mode: ModeSetting,
    /// The identified keys and their fitted values.
    pub keys: Vec<(&'static str, f64)>,
    /// Keys the drive cannot tell, left as configured.
    pub unidentified: Vec<&'static str>,
    /// The configured values' score, and the fitted ones'.
    pub before: Score,
    /// The fitted configuration's score.
    pub after: Score,
    /// The configuration with the fitted keys.
    #[serde(skip)]
    pub config: FusionConfig,
}

/// Why a drive cannot be tuned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refused(pub String);

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Refused {}

/// Replays `order` (in replay order) with `cfg`; the estimator at the end.
fn replay(order: &[Input], cfg: &FusionConfig) -> Estimator {
    let mut est = Estimator::new(cfg.clone());
    for input in order {
        est.push(input);
    }
    est
}

fn score(est: &Estimator) -> Score {
    let st = est.stats();
    let types: [(&'static str, &UpdateStats); 7] = [
        ("ins", &st.ins),
        ("ins_vel", &st.ins_vel),
        ("gnss_pos", &st.gnss_pos),
        ("gnss_vel", &st.gnss_vel),
        ("gyro", &st.gyro),
        ("speed", &st.speed),
        ("bicycle", &st.bicycle),
    ];
    Score {
        log_likelihood: est.likelihood().log_sum,
        nis: types
            .iter()
            .filter(|(_, u)| u.applied > 0 && u.dim > 0)
            .map(|(n, u)| (*n, u.nis_mean() / u.dim as f64))
            .collect(),
    }
}

/// Seconds of the drive (`order`, as `est` orders it) with a speed (wheel or INS) above
/// 0.5 m/s.
fn driving_seconds(est: &Estimator, order: &[Input]) -> f64 {
    let mut last: Option<u64> = None;
    let mut total = 0.0;
    for input in order {
        let speed = match input {
            Input::Vehicle(v) => v.speed_mps.abs(),
            Input::Ins(m) => m.velocity_enu[0].hypot(m.velocity_enu[1]),
            _ => continue,
        };
        let t = est.validity_time(input);
        if let Some(l) = last
            && speed > 0.5
        {
            total += (t.saturating_sub(l) as f64 * 1e-9).min(0.5);
        }
        last = Some(t);
    }
    total
}

/// Fits the noise keys of `base`'s mode (resolved from the drive for `auto`) to the drive
/// `inputs` (any order).
pub fn tune(inputs: &[Input], base: &FusionConfig) -> Result<Tuned, Refused> {
    let est = Estimator::new(base.clone());
    let order = est.replay_order(inputs);
    let driving = driving_seconds(&est, &order);
    if driving < MIN_DRIVING_S {
        return Err(Refused(format!(
            "too little motion: {driving:.0} s of driving above 0.5 m/s, need ≥ {MIN_DRIVING_S:.0} s"
        )));
    }
    let first = replay(&order, base);
    let mode = match base.mode {
        ModeSetting::Auto if first.stats().ins.applied >= 100 => ModeSetting::Ins,
        ModeSetting::Auto => ModeSetting::Raw,
        ModeSetting::DeadReckoning => {
            return Err(Refused(
                "mode dead_reckoning has no absolute measurements to tune against".into(),
            ));
        }
        m => m,
    };
    let keys: &[Key] = if mode == ModeSetting::Ins {
        &INS_KEYS
    } else {
        &RAW_KEYS
    };
    let start = FusionConfig {
        mode,
        ..base.clone()
    };
    // The configured run is the first one unless `auto` had to be resolved.
    let before_est = if start.mode == base.mode {
        first
    } else {
        replay(&order, &start)
    };
    let absolute = if mode == ModeSetting::Ins {
        before_est.stats().ins.applied
    } else {
        before_est.stats().gnss_pos.applied
    };
    if absolute < 50 {
        return Err(Refused(format!(
            "mode {}: only {absolute} absolute measurements were fused",
            mode.name()
        )));
    }
    let before = score(&before_est);
    let ll = |c: &FusionConfig| replay(&order, c).likelihood().log_sum;
    let value = |c: &FusionConfig, k: &Key| *(k.field)(&mut c.clone());
    let with = |c: &FusionConfig, k: &Key, v: f64| {
        let mut c = c.clone();
        *(k.field)(&mut c) = v;
        c
    };
    let mut cfg = start.clone();
    let mut best = before.log_likelihood;
    for factor in [2.0f64, std::f64::consts::SQRT_2, 2f64.powf(0.25)] {
        for _round in 0..6 {
            let mut improved = false;
            for k in keys {
                let configured = value(&start, k);
                for f in [factor, 1.0 / factor] {
                    let v = value(&cfg, k) * f;
                    if !(configured / 20.0..=configured * 20.0).contains(&v) {
                        continue;
                    }
                    let candidate = with(&cfg, k, v);
                    if candidate.validate().is_err() {
                        continue;
                    }
                    let l = ll(&candidate);
                    if l > best + 1e-6 {
                        (best, cfg, improved) = (l, candidate, true);
                    }
                }
            }
            if !improved {
                break;
            }
        }
    }
    // Identified: halving and doubling from the optimum both cost more than the threshold.
    let mut identified = Vec::new();
    let mut unidentified = Vec::new();
    for k in keys {
        let v = value(&cfg, k);
        let cost = [2.0, 0.5]
            .iter()
            .map(|f| best - ll(&with(&cfg, k, v * f)))
            .fold(f64::INFINITY, f64::min);
        if cost > IDENTIFIED_NATS {
            identified.push((k.name, v));
        } else {
            unidentified.push(k.name);
        }
    }
    if identified.is_empty() {
        return Err(Refused(format!(
            "the drive cannot identify the noise parameters: none of {} changes the likelihood by {IDENTIFIED_NATS} nats for a factor 2",
            keys.iter().map(|k| k.name).collect::<Vec<_>>().join(", ")
        )));
    }
    let mut fitted = start;
    for k in keys {
        if let Some((_, v)) = identified.iter().find(|(n, _)| *n == k.name) {
            *(k.field)(&mut fitted) = *v;
        }
    }
    let after = score(&replay(&order, &fitted));
    Ok(Tuned {
        mode,
        keys: identified,
        unidentified,
        before,
        after,
        config: fitted,
    })
}

impl Tuned {
    /// The fitted keys as an `[estimator]` TOML snippet, with the likelihood and NIS as
    /// comments.
    pub fn toml(&self) -> String {
        let mut out = format!(
            "# trolley tune, mode {}: log-likelihood {:.1} → {:.1}\n",
            self.mode.name(),
            self.before.log_likelihood,
            self.after.log_likelihood
        );
        let nis = |s: &Score, name: &str| {
            s.nis
                .iter()
                .find(|(n, _)| *n == name)
                .map_or("-".to_string(), |(_, v)| format!("{v:.2}"))
        };
        out.push_str("# NIS per dimension (1 when the noise model fits):");
        for (name, _) in &self.after.nis {
            out.push_str(&format!(
                " {name} {} → {};",
                nis(&self.before, name),
                nis(&self.after, name)
            ));
        }
        out.push('\n');
        if !self.unidentified.is_empty() {
            out.push_str(&format!(
                "# not identifiable from this drive, left as configured: {}\n",
                self.unidentified.join(", ")
            ));
        }
        out.push_str("[estimator]\n");
        for (name, v) in &self.keys {
            out.push_str(&format!("{name} = {}\n", significant(*v)));
        }
        out
    }
}

/// `v` with four significant digits, as TOML accepts it.
fn significant(v: f64) -> String {
    let digits = (3 - v.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') { s } else { format!("{s}.0") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_print_with_four_significant_digits() {
        assert_eq!(significant(0.031234), "0.03123");
        assert_eq!(significant(21.53), "21.53");
        assert_eq!(significant(1234.0), "1234.0");
        assert_eq!(significant(2.0), "2.000");
    }

    #[test]
    fn mode_names_parse_back() {
        for m in [
            ModeSetting::Auto,
            ModeSetting::Ins,
            ModeSetting::Raw,
            ModeSetting::DeadReckoning,
        ] {
            assert_eq!(ModeSetting::parse(m.name()), Ok(m));
        }
    }

    #[test]
    fn a_drive_without_motion_is_refused() {
        let e = tune(&[], &FusionConfig::default()).unwrap_err();
        assert!(e.0.contains("too little motion"), "{e}");
    }
}
