//! The candump and serial-capture line parsers on arbitrary text: no panic, and what parses
//! formats back to a line that parses to the same value.
#![no_main]
use libfuzzer_sys::fuzz_target;
use trolley_capture::{candump, serial};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    for line in text.lines() {
        if let Ok(r) = candump::parse_line(line) {
            let again = candump::format_line(r.t, &r.iface, &r.frame);
            assert_eq!(candump::parse_line(&again).expect("formatted line parses"), r);
        }
        if let Ok((t, iface, bytes)) = serial::parse_line(line) {
            let again = serial::format_line(t, &iface, &bytes);
            assert_eq!(serial::parse_line(&again).expect("formatted line parses"), (t, iface, bytes));
        }
    }
    let _ = serial::read_all(data);
    let _ = candump::read_all(text);
});
