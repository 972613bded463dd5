//! Cost of the estimator: one input (predict to its time + update) per input type, and
//! replay throughput (inputs/s) over 120 s of the simulated campus loop; both filters (planar
//! 2D and strapdown 3D).
// criterion's `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use trolley_fusion::Dimensions;
use trolley_fusion::{Estimator, FusionConfig, Input, ModeSetting};
use trolley_sim::sensors::{Event, SensorConfig, Sensors, TICK_S};
use trolley_sim::{Scenario, World, WorldConfig};

fn inputs(seconds: f64) -> Vec<Input> {
    let w = WorldConfig::default();
    let mut world = World::new(w, Scenario::campus_loop());
    let mut s = Sensors::new(SensorConfig::harsh(), w, 3);
    let mut out = Vec::new();
    for _ in 0..(seconds / TICK_S) as usize {
        world.step(TICK_S);
        let tr = world.truth();
        let ns = 1_000_000_000 + (tr.t * 1e9).round() as u64;
        for ev in s.step(&tr) {
            out.push(match ev {
                Event::Imu(mut m) => {
                    m.header.host_mono_ns = ns;
                    Input::Imu(m)
                }
                Event::Ins(mut m) => {
                    m.header.host_mono_ns = ns;
                    Input::Ins(m)
                }
                Event::Gnss(mut m) => {
                    m.header.host_mono_ns = ns;
                    Input::Gnss(m)
                }
                Event::Pacmod(p) => {
                    let mut v = p.vehicle_state(21.5);
                    v.header.host_mono_ns = ns;
                    Input::Vehicle(v)
                }
            });
        }
    }
    out
}

fn cfg(mode: ModeSetting, dimensions: u8) -> FusionConfig {
    let w = WorldConfig::default();
    FusionConfig {
        mode,
        dimensions: Dimensions::from_number(dimensions).unwrap(),
        datum: trolley_fusion::config::DatumSection::at(w.datum),
        ..FusionConfig::default()
    }
}

fn bench(c: &mut Criterion) {
    // As `trolley replay` does: vehicle reports split, in order of time of validity (no
    // roll-backs).
    let probe = Estimator::new(cfg(ModeSetting::Raw, 2));
    let all = probe.replay_order(&inputs(120.0));
    let mut g = c.benchmark_group("fusion");
    for (name, mode, dims) in [
        ("replay_ins", ModeSetting::Ins, 2),
        ("replay_raw", ModeSetting::Raw, 2),
        ("replay_ins_3d", ModeSetting::Ins, 3),
        ("replay_raw_3d", ModeSetting::Raw, 3),
    ] {
        g.throughput(Throughput::Elements(all.len() as u64));
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut e = Estimator::new(cfg(mode, dims));
                for i in &all {
                    e.push(i);
                }
                black_box(e.pose_at(e.time()))
            })
        });
    }
    g.finish();
    per_kind(&all, 2);
    per_kind(&all, 3);
}

/// Predict + update per input kind, on the real mixed stream (warm caches, every prediction as
/// long as in live operation): each push of 20 replays timed with `Instant` (≈ 25 ns of timer
/// overhead included), medians and 90th percentiles printed.
fn per_kind(all: &[Input], dims: u8) {
    let mut ns: [Vec<f64>; 4] = Default::default();
    for _ in 0..20 {
        let mut e = Estimator::new(cfg(ModeSetting::Raw, dims));
        for i in all {
            let t0 = std::time::Instant::now();
            e.push(black_box(i));
            let dt = t0.elapsed().as_nanos() as f64;
            let k = match i {
                Input::Imu(_) => 0,
                Input::Vehicle(_) => 1,
                Input::Ins(_) => 2,
                Input::Gnss(_) => 3,
            };
            ns[k].push(dt);
        }
    }
    for (name, v) in ["imu", "vehicle", "ins", "gnss"].iter().zip(ns.iter_mut()) {
        v.sort_by(f64::total_cmp);
        let q = |q: f64| v[((v.len() - 1) as f64 * q) as usize];
        println!(
            "fusion/push_{name:<8} median {:>6.0} ns, p90 {:>6.0} ns over {} pushes (raw mode, {dims}D, replay order)",
            q(0.5),
            q(0.9),
            v.len()
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
