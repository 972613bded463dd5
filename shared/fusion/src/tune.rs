//! `trolley tune`: the filter's noise parameters and the vehicle latencies from a recorded drive,
//! without truth.
//!
//! The estimator replays the drive (the same [`Estimator`] as `trolley replay`, the replay order
//! recomputed for every candidate's latencies) and a coordinate search fits a few `[estimator]`
//! keys: the noise keys in log space (factors 2, √2, ⁴√2, within [`NOISE_RANGE`] of the
//! configured value) by the sensors' innovations' log-likelihood ([`crate::kalman::Likelihood`],
//! without the zero-motion pseudo-measurements, whose count follows the input rate), the
//! latencies (steps of 40, 20, 10 ms) each by the least squares of its own signal's normalised
//! innovations. The candidates of a step are replayed on every core; a drive longer than
//! [`Plan::sample_above_s`] runs the two coarse stages on a sample of it. The optimum is then placed
//! between the fine grid's points by a parabola through its neighbours, so that the result
//! follows the drive, not the grid. A key is identified when a factor 2 (a latency: 20 ms)
//! either way from the optimum costs more than [`IDENTIFIED_NATS`] (a likelihood-ratio test at
//! ≈ 95 %); keys the drive cannot tell, and keys still improving at the search's bound, are left
//! as configured and listed with why. The drive is refused when it has too little motion or no
//! absolute measurements, or when no key is identified.

use crate::{Aid, AidStatus, Estimator, FusionConfig, Input, ModeSetting, Stats};

/// Log-likelihood a factor 2 must cost for a key to count as identified, nats (½·χ²₁ at 95 %).
pub const IDENTIFIED_NATS: f64 = 1.92;

/// Least driving (speed above 0.5 m/s) a drive must have, s; above it the identification test
/// decides what a drive can tell (the team's one real drive has 14 s).
pub const MIN_DRIVING_S: f64 = 10.0;

/// What a key is: how its value is searched and what it is fitted by.
#[derive(Clone, Copy)]
enum Kind {
    /// A positive noise scale: factors 2, √2, ⁴√2, within [`NOISE_RANGE`] of the configured value,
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

/// Stages of the search, coarse to fine ([`Key::step`]).
const STAGES: usize = 3;

/// A noise key is searched within this factor either way of its configured value: wide enough
/// that no drive so far has reached it (`estimator.process_noise.yaw_accel` went from the
/// configured 0.5 to 0.023, a factor 22).
pub const NOISE_RANGE: f64 = 1000.0;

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

    /// The search's step at `stage` (0, 1, 2: coarse to fine): for a noise key the factor's
    /// power of 2 (factors 2, √2, ⁴√2), for a latency seconds (40, 20, 10 ms).
    fn step(&self, stage: usize) -> f64 {
        let halvings = (1 << stage) as f64;
        match self.kind {
            Kind::Noise => 1.0 / halvings,
            Kind::Latency(_) => 0.04 / halvings,
        }
    }

    /// `v` moved `by` steps of `step` (a noise key multiplicatively).
    fn shift(&self, v: f64, step: f64, by: f64) -> f64 {
        match self.kind {
            Kind::Noise => v * 2f64.powf(by * step),
            Kind::Latency(_) => v + by * step,
        }
    }

    /// Whether `v` is within the key's search range around `configured`: a noise key within
    /// a factor [`NOISE_RANGE`] of it, a latency within 0 … [`MAX_LATENCY_S`].
    fn in_range(&self, v: f64, configured: f64) -> bool {
        match self.kind {
            Kind::Noise => (configured / NOISE_RANGE..=configured * NOISE_RANGE).contains(&v),
            Kind::Latency(_) => (0.0..=MAX_LATENCY_S).contains(&v),
        }
    }

    /// The candidate values one search step away from `v` (`stage` 0, 1, 2: coarse to fine),
    /// up first, within the key's range around `configured`.
    fn steps(&self, v: f64, configured: f64, stage: usize) -> Vec<f64> {
        let step = self.step(stage);
        [self.shift(v, step, 1.0), self.shift(v, step, -1.0)]
            .into_iter()
            .filter(|x| self.in_range(*x, configured))
            .collect()
    }

    /// The fine stage's two neighbours of `v`, up and down; `None` when one is beyond the
    /// search range (the optimum may lie past it).
    fn neighbours(&self, v: f64, configured: f64) -> Option<[f64; 2]> {
        match self.steps(v, configured, STAGES - 1)[..] {
            [up, down] => Some([up, down]),
            _ => None,
        }
    }

    /// The optimum between the fine stage's grid points: the vertex of the parabola through
    /// the gains of the neighbours up and down against `v` (each ≤ 0, as `v` is the grid's
    /// best), in the key's search coordinate (log for a noise key). Within half a step of `v`.
    fn refine(&self, v: f64, up: f64, down: f64) -> f64 {
        let curvature = up + down;
        if curvature >= 0.0 {
            return v;
        }
        let by = (0.5 * (down - up) / curvature).clamp(-0.5, 0.5);
        self.shift(v, self.step(STAGES - 1), by)
    }

    /// Why the key is not identified: `cheapest` is what the cheaper probe cost, nats.
    fn unidentified_why(&self, cheapest: f64) -> String {
        if cheapest < 0.0 {
            // A coordinate search of several objectives (the likelihood, each latency's
            // residuals) can stop where one probe still gains: the residuals have more than
            // one minimum as the other keys move.
            return format!(
                "a probe fits better than the search's optimum (by {:.2} nats): no single optimum",
                -cheapest
            );
        }
        match self.kind {
            Kind::Noise => format!(
                "a factor 2 either way costs only {cheapest:.2} nats (needs {IDENTIFIED_NATS})"
            ),
            Kind::Latency(_) => format!(
                "{:.0} ms either way costs only {cheapest:.2} nats (needs {IDENTIFIED_NATS})",
                LATENCY_RESOLUTION_S * 1e3
            ),
        }
    }

    /// Whether `v` is a latency at zero, the key's own bound (not the search's): the report
    /// is no older than the IMU's sample.
    fn at_zero_latency(&self, v: f64) -> bool {
        matches!(self.kind, Kind::Latency(_)) && v - self.step(STAGES - 1) < 0.0
    }

    /// Why a key whose optimum `v` sits at the search's bound is not reported: the drive may
    /// prefer a value beyond it.
    fn at_bound_why(&self, v: f64, configured: f64) -> String {
        match self.kind {
            Kind::Noise => format!(
                "the likelihood still rises at {}, the search's bound ({}{NOISE_RANGE} × the configured {})",
                significant(v),
                if v < configured { "1/" } else { "" },
                significant(configured)
            ),
            Kind::Latency(_) => format!(
                "the residuals still fall at {:.0} ms, the longest latency searched",
                v * 1e3
            ),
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
    /// Keys the drive cannot tell, left as configured, and why.
    pub unidentified: Vec<Unidentified>,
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
#[derive(Clone)]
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

    /// Adds the score of another part of the drive (the same configuration).
    fn add(&mut self, other: &Eval) {
        self.sensor_log_likelihood += other.sensor_log_likelihood;
        for (aid, o) in other.stats.aids.iter() {
            let s = &mut self.stats.aids[aid];
            s.applied += o.applied;
            s.rejected += o.rejected;
            s.singular += o.singular;
            s.nis_sum += o.nis_sum;
            s.log_likelihood += o.log_likelihood;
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

/// What the search replays: the whole drive, or for a long one windows spread over it (each
/// replayed by a fresh estimator, their scores summed).
struct Parts<'a>(Vec<&'a [Input]>);

impl Parts<'_> {
    /// Each of `configs` replayed over every part, on as many threads as the machine has cores;
    /// the results in `configs`' order, the same as one after the other.
    fn replay_all(&self, configs: &[FusionConfig]) -> Vec<Eval> {
        let jobs: Vec<(usize, usize)> = (0..configs.len())
            .flat_map(|c| (0..self.0.len()).map(move |p| (c, p)))
            .collect();
        let threads = std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .min(jobs.len());
        let next = std::sync::atomic::AtomicUsize::new(0);
        let mut done: Vec<(usize, Eval)> = std::thread::scope(|scope| {
            let workers: Vec<_> = (0..threads)
                .map(|_| {
                    scope.spawn(|| {
                        let mut mine = Vec::new();
                        loop {
                            let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            let Some(&(c, p)) = jobs.get(i) else { break };
                            mine.push((i, Eval::replay(self.0[p], &configs[c])));
                        }
                        mine
                    })
                })
                .collect();
            workers
                .into_iter()
                .flat_map(|w| w.join().expect("a replay panicked"))
                .collect()
        });
        // In (config, part) order: each config's first part, then its others added to it.
        done.sort_by_key(|(i, _)| *i);
        let mut out: Vec<Eval> = Vec::with_capacity(configs.len());
        for (i, e) in done {
            match jobs[i] {
                (_, 0) => out.push(e),
                (c, _) => out[c].add(&e),
            }
        }
        out
    }
}

/// How much of a long drive the coarse stages of the search (factors 2 and √2, steps of 40 and
/// 20 ms) replay; the fine stage, the identification and the refinement always replay the
/// whole.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// Drives longer than this run the coarse stages on the sample, s.
    pub sample_above_s: f64,
    /// How many windows the sample has, spread evenly over the drive.
    pub windows: usize,
    /// How long each window is, s.
    pub window_s: f64,
}

impl Default for Plan {
    /// Drives over 15 min: four windows of 150 s (an hour's coarse stages replay a sixth of it).
    fn default() -> Self {
        Plan {
            sample_above_s: 900.0,
            windows: 4,
            window_s: 150.0,
        }
    }
}

/// The sample of a long drive (inputs in any order): `plan.windows` windows of
/// `plan.window_s`, centred at equal spacings over it; `None` for a drive up to
/// `plan.sample_above_s`.
fn sample(est: &Estimator, inputs: &[Input], plan: &Plan) -> Option<Vec<Vec<Input>>> {
    let times: Vec<crate::Nanos> = inputs.iter().map(|i| est.validity_time(i)).collect();
    let (first, last) = (*times.iter().min()?, *times.iter().max()?);
    let length = last.since(first).secs();
    if length <= plan.sample_above_s {
        return None;
    }
    let windows = (0..plan.windows)
        .map(|w| {
            let centre = (w as f64 + 0.5) * length / plan.windows as f64;
            let from = centre - plan.window_s / 2.0;
            inputs
                .iter()
                .zip(&times)
                .filter(|(_, t)| {
                    let s = t.since(first).secs();
                    (from..from + plan.window_s).contains(&s)
                })
                .map(|(i, _)| *i)
                .collect()
        })
        .collect();
    Some(windows)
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

/// Most rounds of the coordinate search per stage (a round tries every key once): the coarse
/// stage can move a key by 2¹⁰ from where it starts.
const MAX_ROUNDS: usize = 10;

/// The coordinate search's replays, remembered by the keys' values (every other key is the
/// start's) and whether they cover the whole drive or its sample.
struct Search<'k, P> {
    keys: &'k [Key],
    memo: std::collections::HashMap<(bool, Vec<u64>), Eval>,
    /// Replays run so far (remembered ones not counted again).
    replays: usize,
    progress: P,
}

impl<P: FnMut(&str)> Search<'_, P> {
    fn id(&self, whole: bool, c: &FusionConfig) -> (bool, Vec<u64>) {
        (
            whole,
            self.keys.iter().map(|k| k.get(c).to_bits()).collect(),
        )
    }

    /// The coordinate search's `stage` from `cfg` over `parts` (`whole`: the whole drive): each
    /// key in turn steps while it gains, for at most [`MAX_ROUNDS`] rounds.
    fn descend(
        &mut self,
        parts: &Parts<'_>,
        whole: bool,
        stage: usize,
        mut cfg: FusionConfig,
        start: &FusionConfig,
    ) -> FusionConfig {
        let mut best = self.evaluate(parts, whole, std::slice::from_ref(&cfg))[0].clone();
        for _round in 0..MAX_ROUNDS {
            let mut improved = false;
            for k in self.keys {
                // Both steps of a key at once (one replay per core); then taken in order, as a
                // sequential search would.
                let candidates: Vec<FusionConfig> = k
                    .steps(k.get(&cfg), k.get(start), stage)
                    .into_iter()
                    .map(|v| k.with(&cfg, v))
                    .filter(|c| c.validate().is_ok())
                    .collect();
                let evals = self.evaluate(parts, whole, &candidates);
                for (candidate, e) in candidates.into_iter().zip(evals) {
                    if k.gain(&e, &best) > 1e-6 {
                        (best, cfg, improved) = (e, candidate, true);
                    }
                }
                let line = format!(
                    "stage {} of {STAGES}{}, {} replays",
                    stage + 1,
                    if whole { "" } else { " (on a sample)" },
                    self.replays
                );
                (self.progress)(&line);
            }
            if !improved {
                break;
            }
        }
        cfg
    }

    /// Each key's probes and fine neighbours around `cfg`, replayed over the whole drive.
    fn around(
        &mut self,
        whole: &Parts<'_>,
        cfg: &FusionConfig,
        start: &FusionConfig,
    ) -> Vec<Around> {
        let values: Vec<(Vec<f64>, Option<[f64; 2]>)> = self
            .keys
            .iter()
            .map(|k| {
                let v = k.get(cfg);
                (k.probes(v), k.neighbours(v, k.get(start)))
            })
            .collect();
        let batch: Vec<FusionConfig> = self
            .keys
            .iter()
            .zip(&values)
            .flat_map(|(k, (probes, neighbours))| {
                probes
                    .iter()
                    .chain(neighbours.iter().flatten())
                    .map(|v| k.with(cfg, *v))
                    .collect::<Vec<_>>()
            })
            .collect();
        let mut evals = self.evaluate(whole, true, &batch).into_iter();
        values
            .into_iter()
            .map(|(probes, neighbours)| Around {
                probes: probes
                    .into_iter()
                    .map(|v| (v, evals.next().expect("a probe's replay")))
                    .collect(),
                neighbours: neighbours
                    .map(|_| [(); 2].map(|_| evals.next().expect("a neighbour's replay"))),
            })
            .collect()
    }

    /// `configs` scored over `parts` (`whole`: the whole drive), replaying only the new ones.
    fn evaluate(&mut self, parts: &Parts<'_>, whole: bool, configs: &[FusionConfig]) -> Vec<Eval> {
        let ids: Vec<(bool, Vec<u64>)> = configs.iter().map(|c| self.id(whole, c)).collect();
        let (mut new_ids, mut new): (Vec<&(bool, Vec<u64>)>, Vec<FusionConfig>) = (vec![], vec![]);
        for (id, c) in ids.iter().zip(configs) {
            if !self.memo.contains_key(id) && !new_ids.contains(&id) {
                new_ids.push(id);
                new.push(c.clone());
            }
        }
        for (id, e) in new_ids.into_iter().zip(parts.replay_all(&new)) {
            self.memo.insert(id.clone(), e);
        }
        self.replays += new.len();
        ids.iter().map(|id| self.memo[id].clone()).collect()
    }
}

/// A key's replays around the optimum.
struct Around {
    /// The identification probes (value, replay).
    probes: Vec<(f64, Eval)>,
    /// The fine neighbours up and down; `None` when one is beyond the search range.
    neighbours: Option<[Eval; 2]>,
}

/// Why a key is left as configured.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Unidentified {
    /// Its flat `[estimator]` name (`q_accel`).
    pub name: &'static str,
    /// Why, in a sentence.
    pub why: String,
}

/// Fits the noise keys of `base`'s mode (resolved from the drive for `auto`) to the drive
/// `inputs` (any order).
pub fn tune(inputs: &[Input], base: &FusionConfig) -> Result<Tuned, Refused> {
    tune_with(inputs, base, &Plan::default(), |_| {})
}

/// [`tune`] with the sample of a long drive as `plan` says, telling `progress` where the search
/// is after each key's step (a line for a progress display; it does not change the result).
pub fn tune_with(
    inputs: &[Input],
    base: &FusionConfig,
    plan: &Plan,
    progress: impl FnMut(&str),
) -> Result<Tuned, Refused> {
    let est = Estimator::new(base.clone());
    let driving = driving_seconds(&est, &est.replay_order(inputs));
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
    let before_score = score(&before);
    let whole = Parts(vec![inputs]);
    let windows = sample(&est, inputs, plan);
    let sampled = windows
        .as_ref()
        .map(|w| Parts(w.iter().map(Vec::as_slice).collect()));
    let mut search = Search {
        keys,
        memo: Default::default(),
        replays: 0,
        progress,
    };
    let start_id = search.id(true, &start);
    search.memo.insert(start_id, before);
    let mut cfg = start.clone();
    for stage in 0..STAGES {
        cfg = match &sampled {
            Some(s) if stage + 1 < STAGES => search.descend(s, false, stage, cfg, &start),
            _ => search.descend(&whole, true, stage, cfg, &start),
        };
    }
    // Around the optimum, on the whole drive: the probes that identify each key and its
    // neighbours one fine step either way (already replayed by the last round), which place
    // its value between the grid's points.
    let best = search.evaluate(&whole, true, std::slice::from_ref(&cfg))[0].clone();
    let around = search.around(&whole, &cfg, &start);
    (search.progress)(&format!("identification, {} replays", search.replays));
    let mut fitted = start.clone();
    let (mut keys_out, mut unidentified) = (Vec::new(), Vec::new());
    for (k, a) in keys.iter().zip(&around) {
        let cheapest = a
            .probes
            .iter()
            .map(|(_, e)| k.gain(&best, e))
            .fold(f64::INFINITY, f64::min);
        let sides = a
            .neighbours
            .as_ref()
            .map(|[up, down]| [k.gain(up, &best), k.gain(down, &best)]);
        let v = k.get(&cfg);
        let why = if cheapest <= IDENTIFIED_NATS {
            Some(k.unidentified_why(cheapest))
        } else if let Some([up, down]) = sides {
            fitted = k.with(&fitted, k.refine(v, up, down));
            None
        } else if k.at_zero_latency(v) {
            fitted = k.with(&fitted, v);
            None
        } else {
            Some(k.at_bound_why(v, k.get(&start)))
        };
        match why {
            Some(why) => unidentified.push(Unidentified {
                name: k.flat_name(),
                why,
            }),
            None => keys_out.push(TunedKey {
                path: k.path,
                name: k.flat_name(),
                value: k.get(&fitted),
            }),
        }
    }
    if keys_out.is_empty() {
        return Err(Refused(format!(
            "the drive cannot identify the noise parameters: {}",
            unidentified
                .iter()
                .map(|u| format!("{}: {}", u.name, u.why))
                .collect::<Vec<_>>()
                .join("; ")
        )));
    }
    let after = score(&search.evaluate(&whole, true, std::slice::from_ref(&fitted))[0]);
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
        for u in &self.unidentified {
            out.push_str(&format!("# {} left as configured: {}\n", u.name, u.why));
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
    fn noise_keys_are_searched_by_factors_within_the_range_of_the_configured() {
        let k = Q_ACCEL;
        assert_eq!(k.steps(1.0, 1.0, 0), vec![2.0, 0.5]);
        assert_eq!(
            k.steps(768.0, 1.0, 0),
            vec![384.0],
            "1536 is beyond 1000 × 1"
        );
        assert_eq!(k.probes(1.0), vec![2.0, 0.5]);
    }

    #[test]
    fn the_optimum_is_placed_between_the_grid_points_by_its_neighbours() {
        let (k, l) = (Q_ACCEL, STEERING_LATENCY);
        // Symmetric costs: the grid point is the vertex.
        assert_eq!(k.refine(1.0, -2.0, -2.0), 1.0);
        // Up costs less than down: the vertex is above, within half a fine step (2^(1/8)).
        let up = k.refine(1.0, -1.0, -3.0);
        assert!(up > 1.0 && up < 2f64.powf(1.0 / 8.0) + 1e-12, "{up}");
        // A parabola f(x) = -(x - 0.3)² at x = ±1 (steps of 10 ms): the vertex at +3 ms.
        let (g_up, g_down) = (-(1.0f64 - 0.3).powi(2) + 0.09, -(1.3f64).powi(2) + 0.09);
        assert!((l.refine(0.05, g_up, g_down) - 0.053).abs() < 1e-12);
        // Flat: no information, the grid point stays.
        assert_eq!(k.refine(1.0, 0.0, 0.0), 1.0);
        // Neighbours beyond the range: none (the optimum may lie past the bound); a latency at
        // zero is at its own bound.
        assert!(k.neighbours(999.0, 1.0).is_none());
        assert!(l.neighbours(0.0, 0.06).is_none());
        assert!(l.at_zero_latency(0.0) && !l.at_zero_latency(0.05));
        assert_eq!(l.neighbours(0.05, 0.06), Some([0.060000000000000005, 0.04]));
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
    fn a_long_drive_is_sampled_in_windows_spread_over_it() {
        // An IMU sample every second for 2000 s.
        let inputs: Vec<Input> = (0..2000u64)
            .map(|s| {
                let mut m = trolley_msgs::ImuSample::default();
                m.header.host_mono_ns = s * 1_000_000_000;
                m.header.host_real_ns = m.header.host_mono_ns;
                Input::Imu(m)
            })
            .collect();
        let est = Estimator::new(FusionConfig::default());
        let plan = Plan {
            sample_above_s: 1000.0,
            windows: 4,
            window_s: 100.0,
        };
        let windows = sample(&est, &inputs, &plan).expect("2000 s is over 1000 s");
        let t = |i: &Input| est.validity_time(i).secs();
        let first = t(&inputs[0]);
        for (w, window) in windows.iter().enumerate() {
            assert_eq!(window.len(), 100, "window {w}");
            // Centred at 250, 750, 1250, 1750 s of the 1999 s.
            let centre = (w as f64 + 0.5) * 1999.0 / 4.0;
            let (a, b) = (t(&window[0]) - first, t(window.last().unwrap()) - first);
            assert!((a - (centre - 50.0)).abs() <= 1.0 && (b - (centre + 50.0)).abs() <= 1.0);
        }
        let short = Plan {
            sample_above_s: 2000.0,
            ..plan
        };
        assert!(
            sample(&est, &inputs, &short).is_none(),
            "1999 s is not over 2000 s"
        );
    }

    #[test]
    fn a_drive_without_motion_is_refused() {
        let e = tune(&[], &FusionConfig::default()).unwrap_err();
        assert!(e.0.contains("too little motion"), "{e}");
    }
}
