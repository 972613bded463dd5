//! Arbitrary bytes as the files `trolley replay` reads — a VN-300 capture (or raw file), a
//! candump log, an estimator record — through the readers of trolley-ingest and into the
//! filter: no panic, every line either used or counted, and no pose with a non-finite number.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::io::Cursor;
use trolley_capture::LineReader;
use trolley_capture::serial::Format;
use trolley_fusion::{Estimator, FusionConfig, Input};
use trolley_ingest::captures::{CanInputs, Vn300Inputs};
use trolley_ingest::record::Event;
use trolley_pacmod_proto::vehicle::VehicleConfig;

fn filter(inputs: &[Input]) {
    let mut est = Estimator::new(FusionConfig::default());
    let mut last = 0;
    for i in inputs {
        est.push(i);
        last = last.max(i.header().host_mono_ns);
    }
    if let Some(p) = est.pose_at(trolley_fusion::Nanos(last)) {
        let numbers = p.position_enu.iter().chain(&p.orientation).chain(&p.velocity_enu);
        assert!(numbers.copied().all(f64::is_finite), "a non-finite pose: {p:?}");
        assert!(p.pose_covariance.iter().flatten().all(|v| v.is_finite()));
    }
}

fuzz_target!(|data: &[u8]| {
    let mut vn = Vn300Inputs::open(Cursor::new(data), Format::Auto, false).expect("in memory");
    let inputs: Vec<Input> = vn.by_ref().collect();
    assert_eq!(vn.stats.inputs, inputs.len() as u64);
    filter(&inputs);

    let mut can = CanInputs::new(Cursor::new(data), VehicleConfig::default(), false);
    let inputs: Vec<Input> = can.by_ref().collect();
    assert_eq!(can.stats.inputs, inputs.len() as u64);
    filter(&inputs);

    let mut lines = LineReader::new(Cursor::new(data));
    let mut events = Vec::new();
    while let Some(l) = lines.next_line() {
        if let Ok(text) = l.text
            && let Some(Ok(ev)) = Event::parse(text)
        {
            assert_eq!(Event::parse(&ev.to_line()).and_then(Result::ok), Some(ev.clone()));
            events.extend(ev.as_input());
        }
    }
    filter(&events);
});
