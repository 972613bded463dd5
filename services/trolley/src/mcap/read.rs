//! An MCAP recording opened as a drive (`trolley replay --mcap`): which raw inputs it holds, and
//! its raw topics as the text of the capture files they came from (`trolley_viz::read`), with
//! every warning naming the flag and the file.

use crate::inputs::open_input;
use anyhow::Context as _;
use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;
use trolley_viz::raw;
use trolley_viz::read::{self as mcap_read, TopicMessages};

/// What a recording holds to be replayed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Contents {
    /// Capture lines (`trolley export`): the VN-300's and/or the CAN bus's.
    Captures {
        /// Has [`raw::topics::VN300`].
        vn300: bool,
        /// Has [`raw::topics::CAN`].
        can: bool,
    },
    /// The live estimator's inputs and publication instants (`trolley record --mcap`).
    Record,
}

/// The topics of the file's channels, from reading it through with the defensive reader (its
/// summary is not trusted: the mcap crate's summary reader reserves whatever a damaged length
/// claims).
pub fn topics(flag: &str, path: &Path) -> anyhow::Result<BTreeSet<String>> {
    let mut scan = messages(flag, path, "")?;
    scan.by_ref().for_each(drop);
    Ok(scan.topics)
}

/// Messages per topic, from the summary statistics of a file this process wrote (an error when
/// it has none; not for untrusted files, see [`topics`]).
pub fn summary(flag: &str, path: &Path) -> anyhow::Result<BTreeMap<String, u64>> {
    let what = || format!("{flag} {}", path.display());
    let summary = mcap_read::read_summary(&mut open_input(flag, path)?)
        .with_context(what)?
        .ok_or_else(|| anyhow::anyhow!("no summary section").context(what()))?;
    let stats = summary
        .stats
        .ok_or_else(|| anyhow::anyhow!("no statistics record").context(what()))?;
    let mut counts = BTreeMap::new();
    for (id, channel) in &summary.channels {
        let n = stats.channel_message_counts.get(id).copied().unwrap_or(0);
        *counts.entry(channel.topic.clone()).or_insert(0) += n;
    }
    Ok(counts)
}

/// What [`contents`] finds in a file.
pub fn contents(flag: &str, path: &Path) -> anyhow::Result<Contents> {
    let t = topics(flag, path)?;
    let (vn300, can) = (t.contains(raw::topics::VN300), t.contains(raw::topics::CAN));
    if vn300 || can {
        Ok(Contents::Captures { vn300, can })
    } else if t.contains(raw::topics::RECORD) {
        Ok(Contents::Record)
    } else {
        Err(trolley_bus::process::usage(anyhow::anyhow!(
            "{flag} {}: no raw inputs ({}, {} or {}): not written by trolley export or trolley record --mcap",
            path.display(),
            raw::topics::VN300,
            raw::topics::CAN,
            raw::topics::RECORD
        )))
    }
}

/// The messages of `topic` in `path`; damage and an early end are reported on stderr naming
/// `flag path`.
pub fn messages(
    flag: &str,
    path: &Path,
    topic: &'static str,
) -> anyhow::Result<TopicMessages<BufReader<File>>> {
    let f = open_input(flag, path)?;
    let label = format!("{flag} {}", path.display());
    Ok(TopicMessages::new(
        BufReader::with_capacity(1 << 16, f),
        topic,
        move |what| eprintln!("{label}: {what}"),
    ))
}

/// Whether the VN-300 topic of `path` holds raw binary blocks rather than capture lines.
pub fn vn300_is_raw(flag: &str, path: &Path) -> anyhow::Result<bool> {
    let first = messages(flag, path, raw::topics::VN300)?.next();
    Ok(first.is_some_and(|d| mcap_read::is_raw_block(&d)))
}

/// The VN-300 capture of `path`, as the capture file's text.
pub fn vn300_text(flag: &str, path: &Path) -> anyhow::Result<impl Read + use<>> {
    Ok(mcap_read::vn300_text(messages(
        flag,
        path,
        raw::topics::VN300,
    )?))
}

/// The VN-300 raw binary file of `path`, as its bytes.
pub fn vn300_bytes(flag: &str, path: &Path) -> anyhow::Result<impl Read + use<>> {
    Ok(mcap_read::vn300_bytes(messages(
        flag,
        path,
        raw::topics::VN300,
    )?))
}

/// The candump log of `path`, as the log's text.
pub fn can_text(flag: &str, path: &Path) -> anyhow::Result<impl Read + use<>> {
    Ok(mcap_read::can_text(messages(flag, path, raw::topics::CAN)?))
}

/// The record events of `path`, as a record file's text.
pub fn record_text(flag: &str, path: &Path) -> anyhow::Result<impl Read + use<>> {
    Ok(mcap_read::record_text(messages(
        flag,
        path,
        raw::topics::RECORD,
    )?))
}
