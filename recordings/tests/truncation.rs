//! Truncated files read up to their last complete chunk, checked against the chunk index the
//! `mcap` crate itself reads from the complete file's summary.

mod common;

use common::TempDir;
use mpcrl_recordings::Reader;
use mpcrl_recordings::synthetic::{SyntheticSpec, write_synthetic};

#[test]
fn truncated_files_yield_exactly_the_messages_of_their_complete_chunks() {
    let dir = TempDir::new("truncation");
    let path = dir.path("full.mcap");
    write_synthetic(&path, &SyntheticSpec::default()).expect("write");
    let bytes = std::fs::read(&path).expect("read");
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("has summary");
    // (end offset, messages) of each chunk, by the mcap crate's indexed reader.
    let mut chunks = Vec::new();
    for index in &summary.chunk_indexes {
        let messages = summary
            .stream_chunk(&bytes, index)
            .expect("stream chunk")
            .count();
        chunks.push((index.chunk_start_offset + index.chunk_length, messages));
    }
    assert!(
        chunks.len() >= 5,
        "the synthetic run flushes every 24 steps: {} chunks",
        chunks.len()
    );
    let (full, _, full_survival) = Reader::open(&path).expect("open").read_all().expect("read");
    assert!(full_survival.complete);
    assert_eq!(full.len(), chunks.iter().map(|c| c.1).sum::<usize>());

    let cut_path = dir.path("cut.mcap");
    let data_end = chunks.last().map_or(0, |c| c.0) as usize;
    let mut cuts: Vec<usize> = chunks
        .iter()
        .flat_map(|c| [c.0 as usize - 1, c.0 as usize, c.0 as usize + 7])
        .collect();
    cuts.extend((0..40).map(|i| 200 + i * (data_end - 200) / 40));
    for cut in cuts {
        std::fs::write(&cut_path, &bytes[..cut.min(bytes.len())]).expect("write cut");
        let reader = match Reader::open(&cut_path) {
            Ok(r) => r,
            Err(e) => {
                // Only a cut before the run header may fail to open.
                assert!(cut < 400, "cut at {cut}: {e}");
                continue;
            }
        };
        let (messages, _, survival) = reader.read_all().expect("a truncated file is not an error");
        let complete: Vec<_> = chunks.iter().filter(|c| c.0 as usize <= cut).collect();
        let expected: usize = complete.iter().map(|c| c.1).sum();
        assert_eq!(messages.len(), expected, "cut at {cut}");
        assert_eq!(
            survival.complete_chunks as usize,
            complete.len(),
            "cut at {cut}"
        );
        assert!(
            survival.truncated && !survival.complete,
            "cut at {cut}: {survival:?}"
        );
        assert_eq!(
            messages[..],
            full[..expected],
            "cut at {cut}: a prefix of the full file"
        );
        if let Some(last) = messages.iter().map(|m| m.log_time_ns).max() {
            assert_eq!(survival.time_range_ns.map(|r| r.1), Some(last));
        }
    }
}

#[test]
fn recover_rewrites_a_truncated_file_as_a_finished_one() {
    let dir = TempDir::new("recover");
    let path = dir.path("full.mcap");
    write_synthetic(&path, &SyntheticSpec::default()).expect("write");
    let bytes = std::fs::read(&path).expect("read");
    let cut = dir.path("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).expect("cut");
    let (survivors, run, _) = Reader::open(&cut)
        .expect("open")
        .read_all()
        .expect("read cut");
    let fixed = dir.path("fixed.mcap");
    let survival = mpcrl_recordings::recover(&cut, &fixed).expect("recover");
    assert!(survival.truncated && survival.messages as usize == survivors.len());
    let (messages, fixed_run, fixed_survival) = Reader::open(&fixed)
        .expect("open")
        .read_all()
        .expect("read fixed");
    assert!(fixed_survival.complete && !fixed_survival.truncated);
    assert_eq!(fixed_run, run);
    assert_eq!(messages.len(), survivors.len());
    for (a, b) in messages.iter().zip(&survivors) {
        assert_eq!(
            (a.log_time_ns, &a.channel.topic, &a.data),
            (b.log_time_ns, &b.channel.topic, &b.data)
        );
        assert_eq!(a.channel.schema_data, b.channel.schema_data);
    }
    // The mcap crate's own summary reader now finds a summary with the same message count.
    let fixed_bytes = std::fs::read(&fixed).expect("read");
    let summary = mcap::Summary::read(&fixed_bytes)
        .expect("summary")
        .expect("has summary");
    assert_eq!(
        summary.stats.map(|s| s.message_count),
        Some(survivors.len() as u64)
    );
}
