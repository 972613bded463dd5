//! A chunk's claimed uncompressed size costs nothing until the bytes are there: a damaged (or
//! hostile) small chunk that claims 200 MiB is skipped as damaged, and the reader never asks
//! for a block larger than what decompressing it really gave. (The `mcap_read` fuzz target
//! found the claim reserved up front: 540 MB and 1.5 s for a 4 KB input.)

use trolley_viz::raw::topics;
use trolley_viz::read::TopicMessages;

#[global_allocator]
static GLOBAL: trolley_alloc_count::Counting = trolley_alloc_count::Counting;

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn string(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

fn record(out: &mut Vec<u8>, op: u8, body: &[u8]) {
    out.push(op);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
}

/// Magic, header, one chunk of `compression` holding `data` and claiming `claimed` bytes
/// uncompressed, footer, magic.
fn file(compression: &str, data: &[u8], claimed: u64) -> Vec<u8> {
    let mut f = MAGIC.to_vec();
    let mut header = Vec::new();
    string(&mut header, "");
    string(&mut header, "test");
    record(&mut f, 0x01, &header);
    let mut chunk = Vec::new();
    chunk.extend_from_slice(&0u64.to_le_bytes()); // message start time
    chunk.extend_from_slice(&0u64.to_le_bytes()); // message end time
    chunk.extend_from_slice(&claimed.to_le_bytes());
    chunk.extend_from_slice(&0u32.to_le_bytes()); // no CRC
    string(&mut chunk, compression);
    chunk.extend_from_slice(&(data.len() as u64).to_le_bytes());
    chunk.extend_from_slice(data);
    record(&mut f, 0x06, &chunk);
    record(&mut f, 0x02, &[0u8; 20]); // footer: summary start, summary offset start, CRC
    f.extend_from_slice(MAGIC);
    f
}

#[test]
fn a_chunk_claiming_200_mib_is_damaged_and_reserves_nothing_like_it() {
    let content = vec![7u8; 1000]; // not records: the chunk is damaged either way
    let zstd = zstd::bulk::compress(&content, 3).unwrap();
    let mut lz4_data = Vec::new();
    {
        use std::io::Write;
        let mut e = lz4::EncoderBuilder::new().build(&mut lz4_data).unwrap();
        e.write_all(&content).unwrap();
        e.finish().1.unwrap();
    }
    for (compression, data) in [("zstd", zstd), ("lz4", lz4_data), ("", content.clone())] {
        let bytes = file(compression, &data, 200 << 20);
        let mut damaged = 0;
        let largest = trolley_alloc_count::largest_allocation(|| {
            let mut m = TopicMessages::new(&bytes[..], topics::VN300, |_| {});
            assert_eq!(m.by_ref().count(), 0);
            damaged = m.damaged_chunks;
        });
        assert_eq!(
            damaged, 1,
            "{compression:?}: the chunk is skipped as damaged"
        );
        assert!(
            largest < 1 << 20,
            "{compression:?}: a block of {largest} bytes for a {}-byte chunk",
            data.len()
        );
    }
}
