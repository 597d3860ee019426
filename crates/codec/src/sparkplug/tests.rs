use super::*;

const TOPIC: &str = "spBv1.0/plant/DDATA/bs951-01/A302-0017";

fn block() -> AccelBlock {
    AccelBlock {
        sensor: "A302-0017".into(),
        seq: 77,
        t0_ns: 1_700_000_000_123_456_789,
        fs_hz: 2560.0,
        axes: [Some(vec![0.5, -1.25, 3.0]), Some(vec![0.0, 2.0, -4.5]), None],
    }
}

#[test]
fn a_double_array_block_should_round_trip_exactly() {
    let b = block();
    let bytes = encode_block(&b, 1_700_000_000_123, false);
    let d = SparkplugB::default().decode(TOPIC, &bytes).unwrap();
    assert_eq!(d, Decoded::Accel(b));
}

#[test]
fn a_float_array_block_should_decode_to_f32_precision() {
    let mut b = block();
    b.axes[0] = Some(vec![0.1, 0.2, 0.3]);
    let bytes = encode_block(&b, 0, true);
    let Decoded::Accel(d) = SparkplugB::default().decode(TOPIC, &bytes).unwrap() else {
        panic!()
    };
    let x = d.axes[0].as_ref().unwrap();
    assert_eq!(x[0], 0.1f32 as f64);
    assert!((x[2] - 0.3).abs() < 1e-7);
}

#[test]
fn aliases_declared_in_dbirth_should_name_ddata_metrics() {
    let mut dec = SparkplugB::default();
    let birth = Payload {
        timestamp: Some(1),
        metrics: vec![
            Metric {
                name: Some("accel/x".into()),
                alias: Some(1),
                datatype: Some(datatype::DOUBLE_ARRAY),
                value: Some(metric::Value::BytesValue(vec![])),
                ..Default::default()
            },
            Metric {
                name: Some("fs_hz".into()),
                alias: Some(2),
                datatype: Some(datatype::DOUBLE),
                value: Some(metric::Value::DoubleValue(1.0)),
                ..Default::default()
            },
            Metric {
                name: Some("block_seq".into()),
                alias: Some(3),
                datatype: Some(datatype::UINT64),
                value: Some(metric::Value::LongValue(0)),
                ..Default::default()
            },
        ],
        seq: Some(0),
        ..Default::default()
    };
    let btopic = TOPIC.replace("DDATA", "DBIRTH");
    assert_eq!(
        dec.decode(&btopic, &birth.encode_to_vec()).unwrap(),
        Decoded::Control(Control::DeviceBirth)
    );
    let data = Payload {
        timestamp: Some(5),
        metrics: vec![
            Metric {
                alias: Some(1),
                datatype: Some(datatype::DOUBLE_ARRAY),
                value: Some(metric::Value::BytesValue(
                    [1.0f64, 2.0].iter().flat_map(|v| v.to_le_bytes()).collect(),
                )),
                ..Default::default()
            },
            Metric {
                alias: Some(2),
                datatype: Some(datatype::DOUBLE),
                value: Some(metric::Value::DoubleValue(1000.0)),
                ..Default::default()
            },
            Metric {
                alias: Some(3),
                datatype: Some(datatype::UINT64),
                value: Some(metric::Value::LongValue(9)),
                ..Default::default()
            },
        ],
        seq: Some(1),
        ..Default::default()
    };
    let Decoded::Accel(b) = dec.decode(TOPIC, &data.encode_to_vec()).unwrap() else {
        panic!()
    };
    // No t0_ns: the samples end at the payload timestamp (5 ms).
    assert_eq!((b.seq, b.fs_hz, b.t0_ns), (9, 1000.0, 3_000_000));
    assert_eq!(b.axes[0].as_ref().unwrap(), &vec![1.0, 2.0]);
}

/// A birth declaring accel/x (alias 1), fs_hz (2) and block_seq (3) with
/// their datatypes, and a DDATA that names them by alias only and carries
/// no datatype (Sparkplug 3.0 DDATA), sent at `sent_ms`.
fn birth_and_bare_data(seq: u64, sent_ms: u64) -> (Vec<u8>, Vec<u8>) {
    let declared = |alias, name: &str, dt| Metric {
        name: Some(name.into()),
        alias: Some(alias),
        datatype: Some(dt),
        ..Default::default()
    };
    let birth = Payload {
        timestamp: Some(0),
        metrics: vec![
            declared(1, "accel/x", datatype::FLOAT_ARRAY),
            declared(2, "fs_hz", datatype::DOUBLE),
            declared(3, "block_seq", datatype::UINT64),
        ],
        seq: Some(0),
        ..Default::default()
    };
    let bare = |alias, value| Metric {
        alias: Some(alias),
        value: Some(value),
        ..Default::default()
    };
    let data = Payload {
        timestamp: Some(sent_ms),
        metrics: vec![
            bare(
                1,
                metric::Value::BytesValue([0.5f32; 4].iter().flat_map(|v| v.to_le_bytes()).collect()),
            ),
            bare(2, metric::Value::DoubleValue(1000.0)),
            bare(3, metric::Value::LongValue(seq)),
        ],
        seq: Some(1),
        ..Default::default()
    };
    (birth.encode_to_vec(), data.encode_to_vec())
}

#[test]
fn ddata_without_datatypes_should_take_them_from_the_birth() {
    let mut dec = SparkplugB::default();
    let (birth, data) = birth_and_bare_data(0, 100);
    // Before any birth the float width is unknown: a rebirth is needed.
    let e = dec.decode(TOPIC, &data).unwrap_err();
    assert_eq!(e.reason(), "unknown_alias");
    assert!(e.needs_rebirth());
    dec.decode(&TOPIC.replace("DDATA", "DBIRTH"), &birth).unwrap();
    let Decoded::Accel(b) = dec.decode(TOPIC, &data).unwrap() else {
        panic!()
    };
    assert_eq!(b.axes[0].as_deref(), Some(&[0.5; 4][..]));
}

#[test]
fn a_device_or_node_death_should_forget_the_aliases_of_the_birth() {
    let (birth, data) = birth_and_bare_data(0, 100);
    for death in [
        TOPIC.replace("DDATA", "DDEATH"),
        "spBv1.0/plant/NDEATH/bs951-01".to_string(),
        "spBv1.0/plant/NBIRTH/bs951-01".to_string(),
    ] {
        let mut dec = SparkplugB::default();
        dec.decode(&TOPIC.replace("DDATA", "DBIRTH"), &birth).unwrap();
        assert!(dec.decode(TOPIC, &data).is_ok());
        assert!(matches!(dec.decode(&death, &[]).unwrap(), Decoded::Control(_)));
        assert_eq!(
            dec.decode(TOPIC, &data).unwrap_err().reason(),
            "unknown_alias",
            "{death}"
        );
    }
    // Another node's death leaves this device's birth in place.
    let mut dec = SparkplugB::default();
    dec.decode(&TOPIC.replace("DDATA", "DBIRTH"), &birth).unwrap();
    dec.decode("spBv1.0/plant/NDEATH/bs951-02", &[]).unwrap();
    assert!(dec.decode(TOPIC, &data).is_ok());
}

#[test]
fn blocks_without_t0_should_be_timed_by_block_seq_not_by_the_send_jitter() {
    // 4 samples at 1 kHz: 4 ms a block. Sent with 0-2 ms of jitter; block 3
    // is lost on the way.
    let mut dec = SparkplugB::default();
    let (birth, _) = birth_and_bare_data(0, 0);
    dec.decode(&TOPIC.replace("DDATA", "DBIRTH"), &birth).unwrap();
    let mut t0 = Vec::new();
    for (seq, sent_ms) in [(0u64, 1_000u64), (1, 1_006), (2, 1_008), (4, 1_017), (5, 1_020)] {
        let (_, data) = birth_and_bare_data(seq, sent_ms);
        let Decoded::Accel(b) = dec.decode(TOPIC, &data).unwrap() else {
            panic!()
        };
        t0.push(b.t0_ns / 1_000_000);
    }
    // The first ends at its send time; the rest follow 4 ms apart.
    assert_eq!(t0, vec![996, 1_000, 1_004, 1_012, 1_016]);
    // A renumbered block (a restarted sensor) or one sent far from where
    // the clock puts it is anchored on its own send time again.
    let (_, data) = birth_and_bare_data(0, 5_000);
    let Decoded::Accel(b) = dec.decode(TOPIC, &data).unwrap() else {
        panic!()
    };
    assert_eq!(b.t0_ns, 4_996_000_000);
    let (_, data) = birth_and_bare_data(1, 60_000);
    let Decoded::Accel(b) = dec.decode(TOPIC, &data).unwrap() else {
        panic!()
    };
    assert_eq!(b.t0_ns, 59_996_000_000);
}

#[test]
fn bad_payloads_should_give_their_reasons() {
    let mut dec = SparkplugB::default();
    assert_eq!(
        dec.decode(TOPIC, b"\xff\xff\xff").unwrap_err().reason(),
        "protobuf"
    );
    assert_eq!(
        dec.decode("spBv1.0/g/DDATA", &[]).unwrap_err().reason(),
        "bad_topic"
    );
    assert_eq!(dec.decode("plant/x/y/z", &[]).unwrap_err().reason(), "bad_topic");
    let mut b = block();
    b.axes[0] = Some(vec![f64::NAN, 0.0, 0.0]);
    assert_eq!(
        dec.decode(TOPIC, &encode_block(&b, 0, false))
            .unwrap_err()
            .reason(),
        "non_finite"
    );
    let mut b = block();
    b.fs_hz = 0.0;
    assert_eq!(
        dec.decode(TOPIC, &encode_block(&b, 0, false))
            .unwrap_err()
            .reason(),
        "bad_sample_rate"
    );
    let mut b = block();
    b.axes[1] = Some(vec![1.0]);
    assert_eq!(
        dec.decode(TOPIC, &encode_block(&b, 0, false))
            .unwrap_err()
            .reason(),
        "unequal_axes"
    );
    let mut small = SparkplugB::new(DecodeLimits {
        max_payload_bytes: 1 << 20,
        max_samples_per_axis: 2,
    });
    assert_eq!(
        small
            .decode(TOPIC, &encode_block(&block(), 0, false))
            .unwrap_err()
            .reason(),
        "too_many_samples"
    );
    // A packed array whose length is not a whole number of floats.
    let p = Payload {
        metrics: vec![Metric {
            name: Some("accel/x".into()),
            datatype: Some(datatype::FLOAT_ARRAY),
            value: Some(metric::Value::BytesValue(vec![0, 0, 0])),
            ..Default::default()
        }],
        ..Default::default()
    };
    assert_eq!(
        dec.decode(TOPIC, &p.encode_to_vec()).unwrap_err().reason(),
        "bad_metric"
    );
}

#[test]
fn a_speed_metric_should_decode_as_a_speed_reading() {
    let p = Payload {
        timestamp: Some(2_000),
        metrics: vec![Metric {
            name: Some("speed_rpm".into()),
            datatype: Some(datatype::DOUBLE),
            value: Some(metric::Value::DoubleValue(301.5)),
            ..Default::default()
        }],
        ..Default::default()
    };
    assert_eq!(
        SparkplugB::default()
            .decode("spBv1.0/plant/DDATA/e/drive", &p.encode_to_vec())
            .unwrap(),
        Decoded::Speed(SpeedSample {
            t_ns: 2_000_000_000,
            speed_rpm: 301.5
        })
    );
}

#[test]
fn arbitrary_bytes_should_never_panic() {
    let mut st = 7u64;
    let mut dec = SparkplugB::default();
    let good = encode_block(&block(), 1, false);
    for len in 0..400 {
        let mut bytes: Vec<u8> = good.clone();
        bytes.truncate(len.min(good.len()));
        for _ in 0..(len % 7) {
            st = st
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let i = (st >> 33) as usize % bytes.len().max(1);
            if let Some(b) = bytes.get_mut(i) {
                *b = (st >> 17) as u8;
            }
        }
        let _ = dec.decode(TOPIC, &bytes);
    }
}

#[test]
fn the_metric_count_should_match_prost_and_bound_a_flood_of_empty_metrics() {
    let bytes = encode_block(&block(), 1_700_000_000_123, false);
    let p = Payload::decode(bytes.as_slice()).unwrap();
    assert_eq!(count_metrics(&bytes), Some(p.metrics.len()));
    // 100 000 empty metrics (0x12 0x00 each): 200 kB that would decode to
    // about 12 MB; refused before decoding.
    let flood: Vec<u8> = std::iter::repeat_n([0x12u8, 0x00], 100_000).flatten().collect();
    let e = SparkplugB::default().decode(TOPIC, &flood).unwrap_err();
    assert!(e.to_string().contains("100000 metrics"), "{e}");
    // A cut length prefix is not counted; prost reports it.
    assert_eq!(count_metrics(&[0x12, 0x05, 0x01]), None);
    assert!(SparkplugB::default().decode(TOPIC, &[0x12, 0x05, 0x01]).is_err());
}
