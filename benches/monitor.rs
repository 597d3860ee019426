//! Ingest and DSP throughput (issue 4): decode JSON blocks, run the
//! per-sensor pipeline and the window indicators, in samples per second on
//! one core. Run: `cargo bench --bench monitor`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rotortwin::ingest::{Decoded, Decoder, JsonV1};
use rotortwin::monitor::defects::DefectFrequencies;
use rotortwin::monitor::indicators::{indicators, IndicatorConfig};
use rotortwin::monitor::iso::{Foundation, MachineGroup};
use rotortwin::monitor::pipeline::{Event, PipelineConfig, SensorPipeline};
use std::hint::black_box;

fn payloads(blocks: usize, n: usize) -> Vec<Vec<u8>> {
    (0..blocks)
        .map(|s| {
            let x: Vec<String> = (0..n).map(|i| format!("{:.5}", ((s * n + i) as f64 * 0.37).sin())).collect();
            format!(
                r#"{{"sensor":"A302-0017","seq":{s},"t0_ns":{},"fs_hz":2560.0,"unit":"g","x":[{}],"y":[{}]}}"#,
                (s * n) as u64 * 390_625,
                x.join(","),
                x.join(",")
            )
            .into_bytes()
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let (blocks, n) = (40, 256);
    let p = payloads(blocks, n);
    let samples = (blocks * n * 2) as u64;
    let cfg = IndicatorConfig {
        group: MachineGroup::Group2,
        foundation: Foundation::Rigid,
        gear_teeth: 120,
        envelope_band_hz: (500.0, 1200.0),
        search_bins: 3,
    };
    let d = DefectFrequencies {
        ftf_hz: 2.1128,
        bpfo_hz: 40.143,
        bpfi_hz: 54.857,
        bsf_hz: 15.754,
    };
    let mut g = c.benchmark_group("ingest");
    g.throughput(Throughput::Elements(samples));
    g.bench_function("decode JSON v1 (2 axes x 256 samples a block)", |b| {
        b.iter(|| {
            for q in &p {
                black_box(JsonV1::default().decode("t", q).unwrap());
            }
        })
    });
    g.bench_function(
        "decode + pipeline + indicators (windows of 4096, 50 % overlap)",
        |b| {
            b.iter(|| {
                let mut pipe = SensorPipeline::new(PipelineConfig::default());
                for q in &p {
                    if let Ok(Decoded::Accel(blk)) = JsonV1::default().decode("t", q) {
                        for e in pipe.push(blk) {
                            if let Event::Window(w) = e {
                                for a in w.axes.iter().flatten() {
                                    black_box(indicators(a, w.fs_hz, 5.0, &d, &cfg));
                                }
                            }
                        }
                    }
                }
            })
        },
    );
    g.finish();
}

/// MCAP replay speed: read a zstd recording of `blocks` JSON blocks (two
/// axes of 256 samples at 2560 Hz), alone and through the daemon's core
/// (decode, pipeline, indicators), in samples per second on one core. The
/// recorded span divided by the wall time is the real-time factor.
fn replay(c: &mut Criterion) {
    use rotortwin::daemon::{config, Core, Incoming, Input};
    use rotortwin::ingest::recording::reader_from_bytes;
    use rotortwin::ingest::{ChannelKind, Recorder, RecorderOptions, ReplayOptions, SessionHeader};
    let (blocks, n) = (400, 256);
    let p = payloads(blocks, n);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bench.mcap");
    let topic = "bs951/gw-01/A302-0017/accel";
    let kinds = std::collections::HashMap::from([(topic.to_string(), ChannelKind::AccelJsonV1)]);
    let mut r = Recorder::create(&path, RecorderOptions::default(), SessionHeader::default(), kinds).unwrap();
    for (i, q) in p.iter().enumerate() {
        r.write(topic, i as u64 * 100_000_000, q).unwrap();
    }
    r.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let cfg_path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/rotortwin.toml");
    let settings = config::load(&cfg_path).unwrap();
    let samples = (blocks * n * 2) as u64;
    let mut g = c.benchmark_group("replay");
    g.throughput(Throughput::Elements(samples));
    g.sample_size(20);
    g.bench_function("read MCAP (zstd), 400 blocks = 40 s of 2 axes at 2560 Hz", |b| {
        b.iter(|| {
            let mut rd = reader_from_bytes(&bytes, ReplayOptions::default());
            black_box(rd.by_ref().map(|m| m.unwrap().payload.len()).sum::<usize>())
        })
    });
    g.bench_function(
        "replay MCAP through the core (decode, windows of 4096, indicators)",
        |b| {
            b.iter(|| {
                let mut core = Core::new(&settings);
                let mut rd = reader_from_bytes(&bytes, ReplayOptions::default());
                let mut w = 0;
                for m in rd.by_ref() {
                    let m = m.unwrap();
                    let t = m.log_time_ns as i64;
                    let incoming = Incoming {
                        topic: &m.topic,
                        payload: &m.payload,
                        recv_ns: t,
                        retain: false,
                    };
                    w += core.handle(Input::Message(incoming), t).len();
                }
                black_box(w)
            })
        },
    );
    g.finish();
}

/// Replay with the twin (issue 5): the bundled clearance-wear session (60
/// captures of 4096 samples on two axes at 2560 Hz = 96 s of data) through
/// the core with the twin's fit, filters, conformance and alarms. The real-
/// time factor is 96 s over the time per iteration.
fn twin(c: &mut Criterion) {
    use rotortwin::daemon::replay::{replay_with, ReplaySettings};
    use rotortwin::daemon::{config, Core};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("configs/rotortwin.toml")).unwrap();
    let cache = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("twin-cache");
    let state = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("bench-state");
    let text = text.replacen(
        "[daemon]",
        &format!(
            "[daemon]\nstate_dir = \"{}\"\ncache_dir = \"{}\"",
            state.display(),
            cache.display()
        ),
        1,
    );
    let settings = config::from_text(&text, &root.join("configs/rotortwin.toml")).unwrap();
    let maps = rotortwin::daemon::twin::maps(&settings, &rotortwin::daemon::twin::Quiet).unwrap();
    let session = root.join("replay/clearance-wear.mcap");
    let mut g = c.benchmark_group("twin");
    g.throughput(Throughput::Elements(60 * 4096 * 2));
    g.sample_size(20);
    g.bench_function(
        "replay the clearance-wear session with the twin (96 s of 2-axis data at 2560 Hz)",
        |b| {
            b.iter(|| {
                let core = Core::with_twins(&settings, maps.clone());
                let r = replay_with(core, &session, &ReplaySettings::default(), |_, _| {}).unwrap();
                black_box(r.windows)
            })
        },
    );
    g.finish();
}

criterion_group!(monitor, bench, replay, twin);
criterion_main!(monitor);
