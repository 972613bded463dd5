//! The estimator's record format (`--record FILE`) on arbitrary text: no panic; a line that
//! parses writes back to a line that parses to the same event and writes identically again
//! (floats round-trip bit for bit, which `trolley replay --record` relies on).
#![no_main]
use libfuzzer_sys::fuzz_target;
use trolley_ingest::record::Event;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    for line in text.lines() {
        let Some(Ok(event)) = Event::parse(line) else { continue };
        let written = event.to_line();
        let again = Event::from_line(&written).expect("a written line parses");
        assert_eq!(again.to_line(), written, "writing is stable");
        // JSON has no NaN or infinity, so every parsed float compares equal to itself.
        assert_eq!(again, event, "the event round-trips");
    }
});
