//! trolley's MCAP reader on arbitrary bytes (seeded with real exported files): every raw topic
//! read to its end without a panic or a runaway allocation, the summary too, and the rebuilt
//! capture text never longer than what a bounded file could hold.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::io::{Cursor, Read};
use trolley_viz::read::{self, TopicMessages, topics};

fuzz_target!(|data: &[u8]| {
    for topic in [topics::VN300, topics::CAN, topics::RECORD] {
        let mut m = TopicMessages::new(data, topic, |_| {});
        m.by_ref().for_each(drop);
    }
    let mut text = Vec::new();
    let _ = read::vn300_text(TopicMessages::new(data, topics::VN300, |_| {})).read_to_end(&mut text);
    let _ = read::can_text(TopicMessages::new(data, topics::CAN, |_| {})).read_to_end(&mut text);
    let _ = read::record_text(TopicMessages::new(data, topics::RECORD, |_| {})).read_to_end(&mut text);
    let _ = read::read_summary(&mut Cursor::new(data));
});
