//! Cost of the estimator: one input (predict to its time + update) per input type, and
//! replay throughput (inputs/s) over 120 s of the simulated campus loop.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use trolley_fusion::{Estimator, FusionConfig, Input, ModeSetting};
use trolley_sim::sensors::{Event, SensorConfig, Sensors, TICK_S};
use trolley_sim::{Scenario, World, WorldConfig};

fn inputs(seconds: f64) -> Vec<Input> {
    let w = WorldConfig::default();
    let mut world = World::new(w, Scenario::campus_loop());
    let mut s = Sensors::new(SensorConfig::default(), w, 3);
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

fn cfg(mode: ModeSetting) -> FusionConfig {
    let w = WorldConfig::default();
    FusionConfig {
        mode,
        datum_lat_deg: Some(w.datum[0]),
        datum_lon_deg: Some(w.datum[1]),
        datum_alt_m: Some(w.datum[2]),
        ..FusionConfig::default()
    }
}

fn bench(c: &mut Criterion) {
    let mut all = inputs(120.0);
    // As `trolley replay` does: in order of time of validity (no roll-backs).
    let probe = Estimator::new(cfg(ModeSetting::Raw));
    all.sort_by_key(|i| probe.validity_time(i));
    let mut g = c.benchmark_group("fusion");
    for (name, mode) in [
        ("replay_ins", ModeSetting::Ins),
        ("replay_raw", ModeSetting::Raw),
    ] {
        g.throughput(Throughput::Elements(all.len() as u64));
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut e = Estimator::new(cfg(mode));
                for i in &all {
                    e.push(i);
                }
                black_box(e.pose_at(e.time()))
            })
        });
    }
    // One input of each kind on a warmed-up filter (predict + update; the roll-back of the
    // 60 ms-late vehicle input included).
    let mut warm = Estimator::new(cfg(ModeSetting::Raw));
    for i in &all[..all.len() / 2] {
        warm.push(i);
    }
    let next = &all[all.len() / 2..];
    for (name, pick) in [("imu", 0usize), ("vehicle", 1), ("ins", 2), ("gnss", 3)] {
        let Some(sample) = next.iter().find(|i| {
            matches!(
                (pick, i),
                (0, Input::Imu(_))
                    | (1, Input::Vehicle(_))
                    | (2, Input::Ins(_))
                    | (3, Input::Gnss(_))
            )
        }) else {
            continue;
        };
        g.throughput(Throughput::Elements(1));
        g.bench_function(format!("one_{name}"), |b| {
            b.iter_batched(
                || warm.clone(),
                |mut e| {
                    e.push(sample);
                    black_box(e.time())
                },
                criterion::BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
