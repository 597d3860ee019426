use super::reader::OP_METADATA;
use super::*;
use std::collections::HashMap;

fn header() -> SessionHeader {
    let mut md = BTreeMap::new();
    md.insert(
        "rotortwin.session".to_string(),
        BTreeMap::from([("config".to_string(), "x = 1".to_string())]),
    );
    SessionHeader {
        metadata: md,
        attachments: vec![(
            "machine.toml".into(),
            "application/toml".into(),
            b"[shaft]".to_vec(),
        )],
    }
}

fn kinds() -> HashMap<String, ChannelKind> {
    HashMap::from([
        ("a".to_string(), ChannelKind::AccelJsonV1),
        ("s".to_string(), ChannelKind::SparkplugB),
    ])
}

#[test]
fn recorded_messages_should_replay_in_order_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.mcap");
    let mut r = Recorder::create(&out, RecorderOptions::default(), header(), kinds()).unwrap();
    let msgs: Vec<RecordedMessage> = (0..500u64)
        .map(|i| RecordedMessage {
            topic: ["a", "s", "other"][i as usize % 3].into(),
            log_time_ns: 1000 + i * 7,
            payload: (0..(i % 50)).map(|k| (k * i) as u8).collect(),
        })
        .collect();
    for m in &msgs {
        r.write(&m.topic, m.log_time_ns, &m.payload).unwrap();
    }
    assert_eq!(r.finish().unwrap(), vec![out.clone()]);
    let mut rd = SessionReader::open(&out, ReplayOptions::default()).unwrap();
    let back: Vec<RecordedMessage> = rd.by_ref().map(Result::unwrap).collect();
    assert_eq!(back, msgs);
    assert_eq!(rd.header, header());
}

#[test]
fn attachments_beyond_the_readers_bound_should_be_skipped_and_counted_not_kept() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.mcap");
    let mut h = SessionHeader::default();
    for k in 0..3 {
        h.attachments.push((
            format!("a{k}"),
            "application/octet-stream".into(),
            vec![k as u8; 600],
        ));
    }
    let mut r = Recorder::create(&out, RecorderOptions::default(), h, kinds()).unwrap();
    r.write("a", 1, &[1]).unwrap();
    r.finish().unwrap();
    let opts = ReplayOptions {
        record_limit_bytes: 1500,
        ..Default::default()
    };
    let mut rd = SessionReader::open(&out, opts).unwrap();
    let got: Vec<RecordedMessage> = rd.by_ref().map(Result::unwrap).collect();
    // Messages are untouched; two attachments fit 1500 bytes, one is skipped.
    assert_eq!(got.len(), 1);
    assert_eq!(rd.header.attachments.len(), 2);
    assert_eq!(rd.header_records_skipped, 1);
}

#[test]
fn replay_should_filter_by_topic_and_time() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.mcap");
    let mut r = Recorder::create(&out, RecorderOptions::default(), header(), kinds()).unwrap();
    for i in 0..100u64 {
        r.write(if i % 2 == 0 { "a" } else { "s" }, i, &[i as u8])
            .unwrap();
    }
    r.finish().unwrap();
    let opts = ReplayOptions {
        topics: Some(vec!["a".into()]),
        start_ns: Some(10),
        end_ns: Some(20),
        ..Default::default()
    };
    let got: Vec<u64> = SessionReader::open(&out, opts)
        .unwrap()
        .map(|m| m.unwrap().log_time_ns)
        .collect();
    assert_eq!(got, vec![10, 12, 14, 16, 18]);
}

/// Records `n` messages of `payload(i)` on topic `a` at log times 0..n
/// into `dir/name`; the files written.
fn record(
    dir: &std::path::Path,
    name: &str,
    opts: RecorderOptions,
    n: u64,
    payload: impl Fn(u64) -> Vec<u8>,
) -> Vec<std::path::PathBuf> {
    let mut r = Recorder::create(&dir.join(name), opts, header(), kinds()).unwrap();
    for i in 0..n {
        r.write("a", i, &payload(i)).unwrap();
    }
    r.finish().unwrap()
}

#[test]
fn rotation_by_size_should_split_files_and_lose_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let files = record(
        dir.path(),
        "s.mcap",
        RecorderOptions {
            rotate_bytes: Some(1000),
            ..Default::default()
        },
        100,
        |_| vec![7u8; 100],
    );
    assert_eq!(files.len(), 10);
    assert_eq!(files[1], dir.path().join("s-001.mcap"));
    let mut n = 0;
    for f in &files {
        let mut rd = SessionReader::open(f, ReplayOptions::default()).unwrap();
        n += rd.by_ref().map(Result::unwrap).count();
        assert_eq!(rd.header, header(), "every file carries the session header");
    }
    assert_eq!(n, 100);
}

#[test]
fn rotation_by_time_should_start_a_file_per_interval() {
    let dir = tempfile::tempdir().unwrap();
    let opts = RecorderOptions {
        rotate_ns: Some(10),
        ..Default::default()
    };
    let files = record(dir.path(), "t.mcap", opts, 35, |_| b"{}".to_vec());
    assert_eq!(files.len(), 4);
}

#[test]
fn truncated_and_corrupt_files_should_give_errors_after_the_good_part() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.mcap");
    let opts = RecorderOptions {
        chunk_bytes: 2000,
        ..Default::default()
    };
    let mut r = Recorder::create(&out, opts, header(), kinds()).unwrap();
    for i in 0..400u64 {
        r.write("a", i, format!("{{\"i\":{i}}}").as_bytes()).unwrap();
    }
    r.finish().unwrap();
    let bytes = std::fs::read(&out).unwrap();
    // Truncated at several points: never a panic; the messages read are a
    // prefix of the recording; the end is an error.
    for cut in [0, 5, 8, 100, bytes.len() / 3, bytes.len() / 2, bytes.len() - 30] {
        let mut rd = reader_from_bytes(&bytes[..cut], ReplayOptions::default());
        let mut good = 0u64;
        let mut err = None;
        for m in rd.by_ref() {
            match m {
                Ok(m) => {
                    assert_eq!(m.log_time_ns, good);
                    good += 1
                }
                Err(e) => err = Some(e.reason()),
            }
        }
        assert!(err.is_some(), "cut at {cut}: no error after {good} messages");
    }
    // Flipped bytes: chunk CRCs catch them.
    let mut st = 3u64;
    for trial in 0..200 {
        let mut b = bytes.clone();
        st = st
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let i = 8 + (st >> 33) as usize % (b.len() - 16);
        b[i] ^= 1 << (trial % 8);
        let mut rd = reader_from_bytes(&b, ReplayOptions::default());
        for m in rd.by_ref().flatten() {
            assert!(m.log_time_ns < 400);
        }
    }
}

#[test]
fn a_metadata_record_claiming_a_huge_string_should_be_corrupt_not_an_allocation() {
    // The fuzzer's find, reduced: a metadata record of 17 bytes whose map
    // entry claims a 2.8 GB string.
    let mut b = b"\x89MCAP0\r\n".to_vec();
    let mut body = Vec::new();
    body.extend_from_slice(&4u32.to_le_bytes());
    body.extend_from_slice(b"name");
    body.extend_from_slice(&13u32.to_le_bytes()); // map of 13 bytes
    body.extend_from_slice(&2_818_572_296u32.to_le_bytes()); // a key "of 2.8 GB"
    body.extend_from_slice(&[0u8; 9]);
    b.push(OP_METADATA);
    b.extend_from_slice(&(body.len() as u64).to_le_bytes());
    b.extend_from_slice(&body);
    let mut rd = reader_from_bytes(&b, ReplayOptions::default());
    let r: Vec<_> = rd.by_ref().collect();
    assert!(
        matches!(r.as_slice(), [Err(SessionError::Corrupt { .. })]),
        "{r:?}"
    );
}

#[test]
fn a_hostile_record_length_should_not_allocate_beyond_the_limit() {
    // Magic, then a record claiming 2^60 bytes.
    let mut b = b"\x89MCAP0\r\n".to_vec();
    b.push(0x01);
    b.extend_from_slice(&(1u64 << 60).to_le_bytes());
    b.extend_from_slice(&[0u8; 64]);
    let mut rd = reader_from_bytes(&b, ReplayOptions::default());
    let r: Vec<_> = rd.by_ref().collect();
    assert!(matches!(r.last(), Some(Err(_))), "{r:?}");
}
