//! trolley's defensive MCAP reader on arbitrary bytes (seeded with real exported files): every
//! raw topic read to its end, and rebuilt as capture text, without a panic or a runaway
//! allocation. (Its first run found a header record whose string length claimed 2.7 GB: the
//! reader now parses only the records it needs, after checking their length fields.)
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::io::Read;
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
});
