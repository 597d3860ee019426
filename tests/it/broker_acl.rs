//! The bundled Mosquitto ACL (configs/mosquitto/rotortwin.acl) keeps each
//! role to its topics: the gateway cannot send alarm commands, an operator
//! can, and neither can write the sensors' or the daemon's topics for the
//! other. Checked against a real broker with a password file.

use crate::common::*;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const PASSWORD: &str = "acl-test-only";
const NCMD: &str = "spBv1.0/plant/NCMD/bs951-01";

struct Broker {
    child: std::process::Child,
    port: u16,
    _dir: tempfile::TempDir,
}

impl Drop for Broker {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn passwd(bin: &Path, file: &Path, user: &str, create: bool) {
    let tool = ["mosquitto_passwd"]
        .iter()
        .map(|t| bin.with_file_name(t))
        .find(|p| p.is_file())
        .unwrap_or_else(|| "mosquitto_passwd".into());
    let mut c = Command::new(tool);
    if create {
        c.arg("-c");
    }
    let st = c
        .arg("-b")
        .arg(file)
        .args([user, PASSWORD])
        .status()
        .expect("mosquitto_passwd");
    assert!(st.success());
}

fn start() -> Option<Broker> {
    let Some(bin) = find_mosquitto() else {
        skip("mosquitto not found (apt-get install mosquitto; .ci/run installs it)");
        return None;
    };
    let dir = tempfile::tempdir().unwrap();
    let pw = dir.path().join("passwd");
    for (i, u) in ["rotortwin", "gateway", "plc", "operator"].iter().enumerate() {
        passwd(&bin, &pw, u, i == 0);
    }
    let acl = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/mosquitto/rotortwin.acl");
    let port = free_port();
    let me = String::from_utf8(Command::new("id").arg("-un").output().unwrap().stdout).unwrap();
    let conf = dir.path().join("mosquitto.conf");
    std::fs::write(
        &conf,
        format!(
            "user {}\npersistence false\nlog_dest stderr\nlog_type error\nlistener {port} 127.0.0.1\n\
             allow_anonymous false\npassword_file {}\nacl_file {}\n",
            me.trim(),
            pw.display(),
            acl.display()
        ),
    )
    .unwrap();
    let child = Command::new(&bin)
        .arg("-c")
        .arg(&conf)
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    assert!(wait_port(port, Duration::from_secs(10)));
    Some(Broker {
        child,
        port,
        _dir: dir,
    })
}

/// Publishes `payload` on `topic` as `publisher` while `reader` listens on
/// `filter`; whether the reader got it within a second.
fn delivered(port: u16, reader: &str, filter: &str, publisher: &str, topic: &str) -> bool {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let client = |user: &str| {
            let mut o = rumqttc::MqttOptions::new(format!("{user}-{}", free_port()), "127.0.0.1", port);
            o.set_credentials(user, PASSWORD)
                .set_keep_alive(Duration::from_secs(30));
            rumqttc::AsyncClient::new(o, 16)
        };
        let (sub, mut sub_el) = client(reader);
        sub.subscribe(filter, rumqttc::QoS::AtLeastOnce).await.unwrap();
        // Until the subscription is granted.
        loop {
            match sub_el.poll().await.expect("the reader connects") {
                rumqttc::Event::Incoming(rumqttc::Packet::SubAck(_)) => break,
                _ => continue,
            }
        }
        let (publ, mut pub_el) = client(publisher);
        publ.publish(topic, rumqttc::QoS::AtLeastOnce, false, b"{}".to_vec())
            .await
            .unwrap();
        let deadline = Instant::now() + Duration::from_secs(1);
        let mut got = false;
        while Instant::now() < deadline {
            tokio::select! {
                ev = sub_el.poll() => {
                    if let Ok(rumqttc::Event::Incoming(rumqttc::Packet::Publish(p))) = ev {
                        got |= p.topic == topic;
                    }
                }
                ev = pub_el.poll() => { ev.expect("the publisher connects"); }
                _ = tokio::time::sleep_until(deadline.into()) => {}
            }
        }
        got
    })
}

#[test]
fn the_bundled_acl_should_let_only_operators_send_commands_and_each_role_write_its_own_topics() {
    let Some(b) = start() else {
        return;
    };
    let ack = "rotortwin/mill-1/alarms/ack";
    let accel = "bs951/gw-01/A302-0017/accel";
    let cases = [
        // (reader, filter, publisher, topic, allowed)
        ("rotortwin", "rotortwin/+/alarms/+", "operator", ack, true),
        ("rotortwin", "rotortwin/+/alarms/+", "gateway", ack, false),
        ("rotortwin", "rotortwin/+/alarms/+", "plc", ack, false),
        ("rotortwin", "bs951/#", "gateway", accel, true),
        ("rotortwin", "bs951/#", "operator", accel, false),
        ("rotortwin", "plant/+/speed", "plc", "plant/mill-1/speed", true),
        (
            "rotortwin",
            "plant/+/speed",
            "gateway",
            "plant/mill-1/speed",
            false,
        ),
        (
            "operator",
            "rotortwin/#",
            "rotortwin",
            "rotortwin/mill-1/health",
            true,
        ),
        (
            "operator",
            "rotortwin/#",
            "gateway",
            "rotortwin/mill-1/health",
            false,
        ),
        // The gateway cannot listen in on commands either.
        ("gateway", "rotortwin/#", "operator", ack, false),
        // The daemon reads its own events back (their confirmation).
        (
            "rotortwin",
            "rotortwin/+/alarms/events",
            "rotortwin",
            "rotortwin/mill-1/alarms/events",
            true,
        ),
        // Only the daemon, the Sparkplug host, asks the edge node for a
        // rebirth; the gateway cannot forge the host's commands.
        ("gateway", "spBv1.0/+/NCMD/#", "rotortwin", NCMD, true),
        ("gateway", "spBv1.0/+/NCMD/#", "operator", NCMD, false),
        ("rotortwin", "spBv1.0/#", "gateway", SP_TOPIC, true),
        ("rotortwin", "spBv1.0/#", "gateway", NCMD, false),
    ];
    for (reader, filter, publisher, topic, allowed) in cases {
        let got = delivered(b.port, reader, filter, publisher, topic);
        assert_eq!(got, allowed, "{publisher} -> {topic} seen by {reader}");
    }
}
