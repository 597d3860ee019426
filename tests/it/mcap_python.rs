//! The recordings open in an independent reader: the PyPI `mcap` package
//! (`pip install mcap==1.6.0`; .ci/run installs it). Without Python or the
//! package the test says so and returns; CI has both.

use rotortwin::ingest::sparkplug::encode_block;
use rotortwin::ingest::{AccelBlock, ChannelKind, Recorder, RecorderOptions, SessionHeader};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::process::Command;

#[test]
fn a_recording_should_open_in_the_python_mcap_reader_with_its_channels_metadata_and_attachment() {
    let ok = Command::new("python3")
        .args(["-c", "import mcap.reader"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok {
        let why = "python3 with the `mcap` package not found (pip install mcap==1.6.0)";
        assert!(
            std::env::var_os("ROTORTWIN_REQUIRE_E2E").is_none(),
            "ROTORTWIN_REQUIRE_E2E is set but {why}"
        );
        eprintln!("SKIPPED: {why}");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.mcap");
    let header = SessionHeader {
        metadata: BTreeMap::from([(
            "rotortwin.session".to_string(),
            BTreeMap::from([("config".to_string(), "[daemon]".to_string())]),
        )]),
        attachments: vec![(
            "machine/mill-1.toml".into(),
            "application/toml".into(),
            b"name = \"x\"".to_vec(),
        )],
    };
    let kinds = HashMap::from([
        ("accel".to_string(), ChannelKind::AccelJsonV1),
        ("speed".to_string(), ChannelKind::SpeedJsonV1),
        ("spBv1.0/g/DDATA/e/d".to_string(), ChannelKind::SparkplugB),
    ]);
    let mut r = Recorder::create(&out, RecorderOptions::default(), header, kinds).unwrap();
    for i in 0..300u64 {
        let topic = ["accel", "speed", "spBv1.0/g/DDATA/e/d"][i as usize % 3];
        let payload = if i % 3 == 2 {
            let b = AccelBlock {
                sensor: "d".into(),
                seq: i,
                t0_ns: 0,
                fs_hz: 2560.0,
                axes: [Some(vec![1.0, 2.0]), None, None],
            };
            encode_block(&b, 0, true)
        } else {
            format!("{{\"i\":{i}}}").into_bytes()
        };
        r.write(topic, 1_000 + i, &payload).unwrap();
    }
    r.finish().unwrap();
    // `ROTORTWIN_FUZZ_SEEDS=fuzz/corpus cargo test --test it mcap_python::` refreshes
    // the fuzzers' seed inputs from this recording.
    if let Some(seeds) = std::env::var_os("ROTORTWIN_FUZZ_SEEDS") {
        let seeds = Path::new(&seeds);
        std::fs::copy(&out, seeds.join("replay_mcap/seed.mcap")).unwrap();
        let b = AccelBlock {
            sensor: "dev".into(),
            seq: 7,
            t0_ns: 1,
            fs_hz: 2560.0,
            axes: [Some(vec![1.0, 2.0]), Some(vec![0.5, 0.25]), None],
        };
        std::fs::write(
            seeds.join("decode_sparkplug_b/ddata.pb"),
            encode_block(&b, 1, false),
        )
        .unwrap();
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/mcap_reader_check.py");
    let o = Command::new("python3").arg(script).arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["message_count"], 300);
    assert_eq!(v["topics"]["accel"], 100);
    assert_eq!(v["channels"]["accel"]["schema_encoding"], "jsonschema");
    assert_eq!(v["channels"]["accel"]["message_encoding"], "json");
    assert_eq!(
        v["channels"]["spBv1.0/g/DDATA/e/d"]["schema_encoding"],
        "protobuf"
    );
    assert_eq!(
        v["channels"]["spBv1.0/g/DDATA/e/d"]["schema_name"],
        "org.eclipse.tahu.protobuf.Payload"
    );
    assert_eq!(v["metadata"]["rotortwin.session"]["config"], "[daemon]");
    assert_eq!(v["attachments"][0]["name"], "machine/mill-1.toml");
    // With the `protobuf` package, the recorded FileDescriptorSet decodes the
    // Sparkplug payload (first one: seq 2 % 256).
    if !v["decoded"].is_null() {
        assert_eq!(v["decoded"]["metrics"][0], "accel/x");
        assert_eq!(v["decoded"]["seq"], 2);
    } else {
        assert!(
            std::env::var_os("ROTORTWIN_REQUIRE_E2E").is_none(),
            "the protobuf package is missing"
        );
        eprintln!("protobuf decode skipped: pip install protobuf");
    }
}
