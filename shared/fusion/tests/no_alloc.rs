//! No allocation in the estimator's steady state: after a warm-up drive, every input pushed and
//! every pose published for another minute of the campus loop — both filters, every mode the
//! cart runs — allocates nothing (a counting global allocator; the hot path of
//! `trolley-estimator` is exactly `push` and `publication`). `ALLOC_TRACE=1 cargo test -p
//! trolley-fusion --test no_alloc -- --nocapture` prints a backtrace of every 997th allocation
//! to find one.

use trolley_fusion::config::DatumSection;
use trolley_fusion::{Dimensions, Estimator, FusionConfig, Input, ModeSetting, Nanos};
use trolley_msgs::Header;
use trolley_sim::sensors::{Event, SensorConfig, Sensors, TICK_S};
use trolley_sim::{Scenario, World, WorldConfig};

#[global_allocator]
static GLOBAL: trolley_alloc_count::Counting = trolley_alloc_count::Counting;

fn stamp(h: &mut Header, t: f64) {
    let ns = (t * 1e9) as u64 + 1_000_000_000;
    h.host_mono_ns = ns;
    h.host_real_ns = ns;
}

/// The simulator's inputs for `seconds` of the campus loop (allocates; done before counting).
fn drive(seconds: f64) -> Vec<Input> {
    let wcfg = WorldConfig::default();
    let mut world = World::new(wcfg, Scenario::campus_loop());
    let mut s = Sensors::new(SensorConfig::realistic(), wcfg, 7);
    let mut out = Vec::new();
    for _ in 0..(seconds / TICK_S) as usize {
        world.step(TICK_S);
        let truth = world.truth();
        for ev in s.step(&truth) {
            out.push(match ev {
                Event::Imu(mut m) => {
                    stamp(&mut m.header, truth.t);
                    Input::Imu(m)
                }
                Event::Ins(mut m) => {
                    stamp(&mut m.header, truth.t);
                    Input::Ins(m)
                }
                Event::Gnss(mut m) => {
                    stamp(&mut m.header, truth.t);
                    Input::Gnss(m)
                }
                Event::Pacmod(p) => {
                    let mut v = p.vehicle_state(21.5);
                    stamp(&mut v.header, truth.t);
                    Input::Vehicle(v)
                }
            });
        }
    }
    out
}

#[test]
fn the_steady_state_allocates_nothing() {
    let inputs = drive(120.0);
    let half = inputs.len() / 2;
    let wcfg = WorldConfig::default();
    for (mode, dimensions) in [
        (ModeSetting::Auto, Dimensions::Planar),
        (ModeSetting::Ins, Dimensions::Planar),
        (ModeSetting::Raw, Dimensions::Planar),
        (ModeSetting::Auto, Dimensions::Spatial),
        (ModeSetting::Raw, Dimensions::Spatial),
    ] {
        let mut est = Estimator::new(FusionConfig {
            mode,
            dimensions,
            datum: DatumSection::at(wcfg.datum),
            ..FusionConfig::default()
        });
        let publish = |est: &Estimator, i: &Input| {
            let t = Nanos(i.header().host_mono_ns);
            std::hint::black_box(est.publication(t, t));
        };
        for i in &inputs[..half] {
            est.push(i);
            publish(&est, i);
        }
        let n = trolley_alloc_count::allocations(|| {
            for i in &inputs[half..] {
                est.push(i);
                publish(&est, i);
            }
        });
        assert_eq!(
            n,
            0,
            "{mode:?} {dimensions:?}: {n} allocations over {} inputs",
            inputs.len() - half
        );
    }
}
