//! `trolley tune`: the filter's noise parameters and the vehicle latencies from a recorded drive,
//! without truth.
//!
//! The estimator replays the drive (the same [`Estimator`] as `trolley replay`, the replay order
//! recomputed for every candidate's latencies) and a coordinate search fits a few `[estimator]`
//! keys: the noise keys in log space (factors 2, √2, ⁴√2, within 1/20…20 of the configured
//! value) by the sensors' innovations' log-likelihood ([`crate::kalman::Likelihood`], without the
//! zero-motion pseudo-measurements, whose count follows the input rate), the latencies (steps of
//! 40, 20, 10 ms) each by the least squares of its own signal's normalised innovations. A key is
//! identified when a factor 2 (a latency: 20 ms) either way from the optimum costs more than
//! [`IDENTIFIED_NATS`] (a likelihood-ratio test at ≈ 95 %); keys the drive cannot tell are left
//! as configured and listed. The drive is refused when it has too little motion or no absolute
//! measurements, or when no key is identified.

use crate::{Aid, AidStatus, Estimator, FusionConfig, Input, ModeSetting, Stats};

/// Log-likelihood a factor 2 must cost for a key to count as identified, nats (½·χ²₁ at 95 %).
pub const IDENTIFIED_NATS: f64 = 1.92;

/// Least driving (speed above 0.5 m/s) a drive must have, s; above it the identification test
/// decides what a drive can tell (the team's one real drive has 14 s).
pub const MIN_DRIVING_S: f64 = 10.0;

/// What a key is: how its value is searched and what it is fitted by.
#[derive(Clone, Copy)]
enum Kind {
    /// A positive noise scale: factors 2, √2, ⁴√2, within 1/20 … 20 of the configured value,
    /// fitted by the sensors' innovations' log-likelihood ([`Eval::sensor_log_likelihood`]);
    /// identified when halving and doubling it from the optimum each cost more than
    /// [`IDENTIFIED_NATS`].
    Noise,
    /// A latency, s: steps of 40, 20, 10 ms within 0 … [`MAX_LATENCY_S`], fitted by the least
    /// squares of these update types' normalised innovations (a latency moves its signal
    /// against the rest; the whole likelihood also moves with how the inputs' instants happen to
    /// interleave, by more than the signal's own residuals tell); identified when
    /// [`LATENCY_RESOLUTION_S`] either way (within the range) costs more than
    /// [`IDENTIFIED_NATS`].
    Latency(&'static [Aid]),
}

/// Longest latency searched, s.
pub const MAX_LATENCY_S: f64 = 0.3;

/// A latency is identified when moving it this far from the optimum either way is rejected, s.
pub const LATENCY_RESOLUTION_S: f64 = 0.02;

/// One tunable key: its path in the key table ([`FusionConfig::key_table`]) and what it is.
struct Key {
    path: &'static str,
    kind: Kind,
}

impl Key {
    const fn log(path: &'static str) -> Key {
        Key {
            path,
            kind: Kind::Noise,
        }
    }

    /// A latency fitted by the residuals of the update kinds `own`.
    const fn latency(path: &'static str, own: &'static [Aid]) -> Key {
        Key {
            path,
            kind: Kind::Latency(own),
        }
    }

    /// Its flat `[estimator]` name of before the sub-tables, as `--json` names it.
    fn flat_name(&self) -> &'static str {
        FusionConfig::key_table()
            .into_iter()
            .find(|r| r.path() == self.path)
            .and_then(|r| r.legacy)
            .unwrap_or(self.path)
    }

    /// How much better `a` fits the key than `b`, nats (> 0: `a` is better).
    fn gain(&self, a: &Eval, b: &Eval) -> f64 {
        match self.kind {
            Kind::Noise => a.sensor_log_likelihood - b.sensor_log_likelihood,
            Kind::Latency(own) => {
                // A least-squares fit with its variance unknown: 2·Δ log-likelihood = n·ln(RSS
                // ratio).
                let (ra, n) = a.residuals(own);
                let (rb, _) = b.residuals(own);
                if ra > 0.0 && rb > 0.0 {
                    0.5 * n as f64 * (rb / ra).ln()
                } else {
                    0.0
                }
            }
        }
    }

    fn get(&self, c: &FusionConfig) -> f64 {
        c.number(self.path)
            .unwrap_or_else(|| panic!("{} is not a number key of the table", self.path))
    }

    /// `c` with the key at `v`.
    fn with(&self, c: &FusionConfig, v: f64) -> FusionConfig {
        let mut c = c.clone();
        if let Some(x) = c.number_mut(self.path) {
            *x = v;
        }
        c
    }

    /// The candidate values one search step away from `v` (`stage` 0, 1, 2: coarse to fine),
    /// within the key's range around `configured`.
    fn steps(&self, v: f64, configured: f64, stage: usize) -> Vec<f64> {
        match self.kind {
            Kind::Noise => {
                let f = 2f64.powf(1.0 / (1 << stage) as f64);
                [v * f, v / f]
                    .into_iter()
                    .filter(|x| (configured / 20.0..=configured * 20.0).contains(x))
                    .collect()
            }
            Kind::Latency(_) => {
                let d = 0.04 / (1 << stage) as f64;
                [v + d, v - d]
                    .into_iter()
                    .filter(|x| (0.0..=MAX_LATENCY_S).contains(x))
                    .collect()
            }
        }
    }

    /// The values whose rejection identifies the key at the optimum `v`.
    fn probes(&self, v: f64) -> Vec<f64> {
        match self.kind {
            Kind::Noise => vec![v * 2.0, v / 2.0],
            Kind::Latency(_) => [v + LATENCY_RESOLUTION_S, v - LATENCY_RESOLUTION_S]
                .into_iter()
                .filter(|x| (0.0..=MAX_LATENCY_S).contains(x))
                .collect(),
        }
    }
}

/// The process noise of the motion model, tuned in every mode.
const Q_ACCEL: Key = Key::log("estimator.process_noise.accel");
const Q_YAW_ACCEL: Key = Key::log("estimator.process_noise.yaw_accel");
/// The vehicle reports' latencies behind the IMU, tuned in every mode: the steering's by the
/// bicycle model's yaw-rate updates, the wheel speed's by its own.
const STEERING_LATENCY: Key = Key::latency("estimator.latency.steering_s", &[Aid::Bicycle]);
const SPEED_LATENCY: Key = Key::latency("estimator.latency.speed_s", &[Aid::Speed]);

/// Mode `ins`. Not `ins_error_tau_s`: the innovations see the INS error's density σ·√(2/τ)
/// far more than σ and τ apart, so σ is fitted at the configured τ. Fitted as a free key, and
/// also at a constant density (σ moving with it), τ ran to 134 s on the harsh profile (whose INS
/// walks at rest: an error that looks like a bias while driving, which cannot follow the INS at
/// a stop) and the pose came out 1.6–2.7× worse against the truth.
const INS_KEYS: [Key; 6] = [
    Key::log("estimator.ins.white_sigma_m"),
    Key::log("estimator.ins.error_sigma_m"),
    Q_ACCEL,
    Q_YAW_ACCEL,
    STEERING_LATENCY,
    SPEED_LATENCY,
];

/// Mode `raw`.
const RAW_KEYS: [Key; 7] = [
    Key::log("estimator.gnss.pos_sigma_floor"),
    Q_ACCEL,
    Q_YAW_ACCEL,
    Key::log("estimator.imu.gyro_sigma"),
    Key::latency(
        "estimator.latency.gnss_s",
        &[Aid::GnssPosition, Aid::GnssVelocity],
    ),
    STEERING_LATENCY,
    SPEED_LATENCY,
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

/// A fitted key.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TunedKey {
    /// Its path in the key table (`estimator.process_noise.accel`).
    pub path: &'static str,
    /// Its flat `[estimator]` name of before the sub-tables (`q_accel`), as `--json` names it.
    pub name: &'static str,
    /// The fitted value.
    pub value: f64,
}

/// The result of a tuning.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Tuned {
    /// The mode tuned (`ins` or `raw`; `auto` resolves to the one the drive used).
    pub mode: ModeSetting,
    /// The identified keys and their fitted values.
    pub keys: Vec<TunedKey>,
    /// Keys the drive cannot tell (their flat names), left as configured.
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

/// One replay of the drive: what the search compares.
struct Eval {
    /// The innovations' log-likelihood without the zero-motion (ZUPT/ZARU) and non-holonomic
    /// pseudo-measurements, nats: they are applied with every input while standing, so their
    /// share follows the input rate (a vehicle report split into its speed and steering parts
    /// doubles it), not the noise model.
    sensor_log_likelihood: f64,
    stats: Stats,
    /// The χ² gates by dimension (a gated-out innovation counts at its gate).
    gates: [f64; 4],
}

impl Eval {
    /// The drive `inputs` replayed with `cfg`, in the replay order `cfg`'s latencies give.
    fn replay(inputs: &[Input], cfg: &FusionConfig) -> Eval {
        let mut est = Estimator::new(cfg.clone());
        for input in &est.replay_order(inputs) {
            est.push(input);
        }
        let stats = est.stats();
        let pseudo: f64 = stats
            .aids
            .iter()
            .filter(|(a, _)| a.is_pseudo())
            .map(|(_, s)| s.log_likelihood)
            .sum();
        Eval {
            sensor_log_likelihood: est.likelihood().log_sum - pseudo,
            stats,
            gates: std::array::from_fn(|d| est.gate(d)),
        }
    }

    /// The sum of squared normalised innovations of the update types `own` (gated-out ones at
    /// their gate) and how many there were.
    fn residuals(&self, own: &[Aid]) -> (f64, u64) {
        update_types(&self.stats)
            .iter()
            .filter(|(aid, _)| own.contains(aid))
            .fold((0.0, 0), |(sum, n), (_, u)| {
                (
                    sum + u.nis_sum + u.rejected as f64 * self.gates[u.dim.min(3)],
                    n + u.applied + u.rejected,
                )
            })
    }
}

/// The sensor updates `Score::nis` lists and [`Kind::Latency`] fits by.
fn update_types(st: &Stats) -> [(Aid, &AidStatus); 7] {
    [
        Aid::InsPosition,
        Aid::InsVelocity,
        Aid::GnssPosition,
        Aid::GnssVelocity,
        Aid::Gyro,
        Aid::Speed,
        Aid::Bicycle,
    ]
    .map(|a| (a, &st.aids[a]))
}

fn score(eval: &Eval) -> Score {
    Score {
        log_likelihood: eval.sensor_log_likelihood,
        nis: update_types(&eval.stats)
            .iter()
            .filter(|(_, u)| u.applied > 0 && u.dim > 0)
            .map(|(a, u)| (a.name(), u.nis_mean() / u.dim as f64))
            .collect(),
    }
}

/// Seconds of the drive (`order`, as `est` orders it) with a speed (wheel or INS) above
/// 0.5 m/s.
fn driving_seconds(est: &Estimator, order: &[Input]) -> f64 {
    let mut last: Option<crate::Nanos> = None;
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
            total += t.since(l).secs().min(0.5);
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
    let first = Eval::replay(inputs, base);
    let mode = match base.mode {
        ModeSetting::Auto if first.stats.aids[Aid::InsPosition].applied >= 100 => ModeSetting::Ins,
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
    let before = if start.mode == base.mode {
        first
    } else {
        Eval::replay(inputs, &start)
    };
    let absolute = if mode == ModeSetting::Ins {
        before.stats.aids[Aid::InsPosition].applied
    } else {
        before.stats.aids[Aid::GnssPosition].applied
    };
    if absolute < 50 {
        return Err(Refused(format!(
            "mode {}: only {absolute} absolute measurements were fused",
            mode.name()
        )));
    }
    let eval = |c: &FusionConfig| Eval::replay(inputs, c);
    let mut cfg = start.clone();
    let before_score = score(&before);
    let mut best = before;
    for stage in 0..3 {
        for _round in 0..6 {
            let mut improved = false;
            for k in keys {
                for v in k.steps(k.get(&cfg), k.get(&start), stage) {
                    let candidate = k.with(&cfg, v);
                    if candidate.validate().is_err() {
                        continue;
                    }
                    let e = eval(&candidate);
                    if k.gain(&e, &best) > 1e-6 {
                        (best, cfg, improved) = (e, candidate, true);
                    }
                }
            }
            if !improved {
                break;
            }
        }
    }
    // Identified: every probe around the optimum costs more than the threshold.
    let identified: Vec<bool> = keys
        .iter()
        .map(|k| {
            k.probes(k.get(&cfg))
                .into_iter()
                .map(|v| k.gain(&best, &eval(&k.with(&cfg, v))))
                .fold(f64::INFINITY, f64::min)
                > IDENTIFIED_NATS
        })
        .collect();
    if !identified.contains(&true) {
        return Err(Refused(format!(
            "the drive cannot identify the noise parameters: none of {} changes the likelihood by {IDENTIFIED_NATS} nats for a factor 2 (or {:.0} ms)",
            keys.iter()
                .map(|k| k.flat_name())
                .collect::<Vec<_>>()
                .join(", "),
            LATENCY_RESOLUTION_S * 1e3
        )));
    }
    let mut fitted = start.clone();
    let (mut keys_out, mut unidentified) = (Vec::new(), Vec::new());
    for (k, known) in keys.iter().zip(&identified) {
        if *known {
            let v = k.get(&cfg);
            fitted = k.with(&fitted, v);
            keys_out.push(TunedKey {
                path: k.path,
                name: k.flat_name(),
                value: v,
            });
        } else {
            unidentified.push(k.flat_name());
        }
    }
    let after = score(&eval(&fitted));
    Ok(Tuned {
        mode,
        keys: keys_out,
        unidentified,
        before: before_score,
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
        let mut section = "";
        for k in &self.keys {
            let (table, name) = k.path.rsplit_once('.').unwrap_or(("estimator", k.path));
            if table != section {
                out.push_str(&format!("[{table}]\n"));
                section = table;
            }
            out.push_str(&format!("{name} = {}\n", significant(k.value)));
        }
        out
    }
}

/// `v` with four significant digits, as TOML accepts it.
fn significant(v: f64) -> String {
    if v == 0.0 {
        return "0.0".into();
    }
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
        assert_eq!(significant(0.0), "0.0", "a latency fitted to zero");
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
    fn latencies_are_searched_in_steps_within_their_range() {
        let k = STEERING_LATENCY;
        assert_eq!(k.steps(0.0, 0.06, 0), vec![0.04]);
        assert_eq!(k.steps(0.1, 0.06, 1), vec![0.12000000000000001, 0.08]);
        assert!(k.steps(0.29, 0.06, 0).iter().all(|v| *v <= MAX_LATENCY_S));
        assert_eq!(k.probes(0.0), vec![LATENCY_RESOLUTION_S]);
        assert_eq!(k.probes(0.06).len(), 2);
    }

    #[test]
    fn noise_keys_are_searched_by_factors_within_twenty_of_the_configured() {
        let k = Q_ACCEL;
        assert_eq!(k.steps(1.0, 1.0, 0), vec![2.0, 0.5]);
        assert_eq!(k.steps(16.0, 1.0, 0), vec![8.0], "32 is beyond 20 × 1");
        assert_eq!(k.probes(1.0), vec![2.0, 0.5]);
    }

    #[test]
    fn every_tuned_key_is_a_number_key_of_the_table_with_its_flat_name() {
        let c = FusionConfig::default();
        for k in INS_KEYS.iter().chain(RAW_KEYS.iter()) {
            assert!(c.number(k.path).is_some(), "{}", k.path);
            assert_ne!(k.flat_name(), k.path, "{} has a flat name", k.path);
        }
        assert_eq!(Q_ACCEL.flat_name(), "q_accel");
    }

    #[test]
    fn the_snippet_groups_the_keys_by_table() {
        let score = Score {
            log_likelihood: 0.0,
            nis: Vec::new(),
        };
        let t = Tuned {
            mode: ModeSetting::Ins,
            keys: [Q_ACCEL, Q_YAW_ACCEL, STEERING_LATENCY]
                .iter()
                .map(|k| TunedKey {
                    path: k.path,
                    name: k.flat_name(),
                    value: 0.5,
                })
                .collect(),
            unidentified: Vec::new(),
            before: score.clone(),
            after: score,
            config: FusionConfig::default(),
        };
        let toml = t.toml();
        assert!(
            toml.contains("[estimator.process_noise]\naccel = 0.5000\nyaw_accel = 0.5000\n[estimator.latency]\nsteering_s = 0.5000\n"),
            "{toml}"
        );
        let parsed: FusionConfig =
            toml::from_str(&toml.replace("[estimator.", "[").replace("[estimator]", "")).unwrap();
        assert_eq!(parsed.process_noise.accel, 0.5);
    }

    #[test]
    fn a_drive_without_motion_is_refused() {
        let e = tune(&[], &FusionConfig::default()).unwrap_err();
        assert!(e.0.contains("too little motion"), "{e}");
    }
}
