//! Frames decoded per second for a realistic bus mix: every frame of the synthetic GEM log
//! (PacMOD 3 DBC 12.3.0: reports, commands, aux and motor reports), decoded by id.
// criterion's `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use trolley_pacmod_proto::{Profile, decode};

fn frames() -> Vec<(u16, Vec<u8>)> {
    let text = trolley_testdata::read_to_string("pacmod/logs/synthetic_gem_pacmod3_dbc12.3.0.log");
    trolley_capture::candump::read_all(&text)
        .unwrap()
        .into_iter()
        .filter(|r| !r.frame.error)
        .map(|r| (r.frame.id as u16, r.frame.payload().to_vec()))
        .collect()
}

fn bench(c: &mut Criterion) {
    let frames = frames();
    let mut g = c.benchmark_group("pacmod");
    g.throughput(Throughput::Elements(frames.len() as u64));
    g.bench_function("decode_bus_mix", |b| {
        b.iter(|| {
            let mut sum = 0.0;
            for (id, data) in &frames {
                if let Ok(r) = decode(Profile::Pacmod3V12_3_0, *id, data) {
                    sum += r.value_at(0).unwrap_or(0.0);
                }
            }
            black_box(sum)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
