//! The MQTT source: one task polls rumqttc's event loop (MQTT 5 or 3.1.1)
//! and forwards what arrives into a bounded channel.
//!
//! What rumqttc leaves to its user, handled here:
//! - it reconnects only because we keep polling after an error, with no
//!   backoff of its own: errors sleep with exponential backoff ([`Backoff`]);
//! - it does not restore subscriptions when the broker kept no session: on
//!   every ConnAck without `session_present` we subscribe again;
//! - a persistent session (fixed client id, clean session off; MQTT 5 with a
//!   session expiry) lets the broker keep QoS 1 messages while we are away;
//! - publishing from inside the polling task can deadlock: health and state
//!   are published from other tasks through [`Publisher`] with `try_publish`.
//!
//! Messages go into the channel with `send().await`: when the core falls
//! behind, the broker is back-pressured through TCP instead of data being
//! dropped.
//!
//! Acknowledgements are manual: a QoS 1 message carries its [`Ack`], and the
//! daemon sends it through [`Publisher::ack`] only once the message is
//! analysed and durably stored (docs/reliability.md). Until then the broker
//! keeps it, and resends it to a persistent session after a crash.

pub mod config;

use bytes::Bytes;
use std::time::Duration;
use tokio::sync::{mpsc, watch};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    V5,
    V311,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TlsSettings {
    /// PEM of the CA that signed the broker's certificate.
    pub ca_pem: Vec<u8>,
    /// PEM certificate chain and private key, for client-certificate auth.
    pub client_auth: Option<(Vec<u8>, Vec<u8>)>,
}

/// A secret (the broker password): kept as given, never shown by `Debug`,
/// so a logged settings struct does not carry it.
#[derive(Clone, PartialEq, Eq)]
pub struct Secret(pub String);

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("<redacted>")
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct MqttSettings {
    pub host: String,
    pub port: u16,
    pub protocol: Protocol,
    pub client_id: String,
    pub clean_session: bool,
    /// MQTT 5: how long the broker keeps the session after a disconnect.
    pub session_expiry_s: u32,
    pub keep_alive_s: u64,
    pub username: Option<String>,
    pub password: Option<Secret>,
    pub tls: Option<TlsSettings>,
    pub reconnect_initial_ms: u64,
    pub reconnect_max_ms: u64,
    pub max_packet_bytes: usize,
    /// The byte budget of received messages not yet analysed (0: none).
    pub queue_bytes: usize,
    /// MQTT 5: the Receive Maximum announced in CONNECT, the most QoS 1
    /// messages the broker may have sent us unacknowledged (0: none
    /// announced, the protocol's 65 535). The daemon sets its analysis
    /// queue's capacity: the broker then holds back what the queue could
    /// not take, instead of the polling task holding the acknowledgements.
    pub receive_maximum: u16,
    /// Sparkplug B host id, for the host's STATE (`MqttSection`).
    pub sparkplug_host_id: Option<String>,
}

/// What the source reports.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceEvent {
    Connected {
        session_present: bool,
    },
    Disconnected {
        error: String,
        retry_in_ms: u64,
    },
    Message {
        topic: String,
        payload: Bytes,
        /// When it was received, on the monotonic clock (the daemon puts it
        /// on the wall clock as that reads when the message is analysed, so
        /// that a step of the wall clock in between cannot give it a time
        /// from before).
        recv_at: std::time::Instant,
        /// The broker delivered it as a retained message (sent before this
        /// subscription, possibly long ago).
        retain: bool,
        /// What acknowledges it to the broker (None at QoS 0).
        ack: Option<Ack>,
        /// Its share of the queue's byte budget, given back when the event
        /// is dropped (after the analysis).
        budget: Budget,
    },
}

/// A share of the queue's byte budget ([`spawn`]'s `queue_bytes`): the
/// source waits for it before it forwards a message, so the messages
/// received but not analysed never hold more than the budget, whatever
/// their count. Equal to any other (it is bookkeeping, not data).
#[derive(Debug, Clone, Default)]
pub struct Budget(pub Option<std::sync::Arc<tokio::sync::OwnedSemaphorePermit>>);

impl PartialEq for Budget {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// On MQTT 3.1.1 a packet over the client's limit is a connection error,
/// and the broker resends it to the session on every reconnect: ingest
/// stops for good. MQTT 5 tells the broker the limit in CONNECT, and the
/// broker does not send such a packet. So on 3.1.1 the client reads packets
/// up to this size whatever `max_packet_bytes` says, and the decoder's
/// `max_payload_bytes` rejects the payload (counted, acknowledged). Above it
/// the loop remains: set the broker's `message_size_limit` below it.
pub const V311_READ_CEILING: usize = 64 << 20;

/// The acknowledgement a received QoS 1 or 2 message is owed: its packet id
/// and QoS, as the broker sent them. Acknowledgements go out in receive
/// order (MQTT 3.1.1 section 4.6, MQTT 5 section 4.6).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ack {
    pub pkid: u16,
    /// 1 or 2.
    pub qos: u8,
}

impl Ack {
    fn new(pkid: u16, qos: u8) -> Option<Ack> {
        (qos > 0).then_some(Ack { pkid, qos })
    }
}

/// Exponential reconnect backoff: initial, doubling, capped; reset on a
/// successful connection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    initial_ms: u64,
    max_ms: u64,
    next_ms: u64,
}

impl Backoff {
    pub fn new(initial_ms: u64, max_ms: u64) -> Self {
        let initial_ms = initial_ms.max(1);
        Backoff {
            initial_ms,
            max_ms: max_ms.max(initial_ms),
            next_ms: initial_ms,
        }
    }
    /// The delay before the next attempt; doubles the one after.
    pub fn next_delay_ms(&mut self) -> u64 {
        let d = self.next_ms;
        self.next_ms = (self.next_ms.saturating_mul(2)).min(self.max_ms);
        d
    }
    pub fn reset(&mut self) {
        self.next_ms = self.initial_ms;
    }
}

/// A publish the MQTT client did not take (its request queue is full or
/// closed); the message is not sent.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("MQTT publish on `{topic}` not queued: {reason}")]
pub struct PublishError {
    pub topic: String,
    pub reason: String,
}

/// Publishes from any task without blocking the polling task.
#[derive(Clone)]
pub enum Publisher {
    V5(rumqttc::v5::AsyncClient),
    V311(rumqttc::AsyncClient),
}

impl Publisher {
    /// QoS 1 publish; fails at once (without waiting) if the request queue
    /// is full, for instance while disconnected.
    pub fn try_publish(&self, topic: &str, payload: Vec<u8>, retain: bool) -> Result<(), PublishError> {
        self.try_publish_at(topic, payload, retain, true)
    }

    /// The same at QoS 0 (`qos1` false): sent once, never resent.
    pub fn try_publish_at(
        &self,
        topic: &str,
        payload: Vec<u8>,
        retain: bool,
        qos1: bool,
    ) -> Result<(), PublishError> {
        let r = match self {
            Publisher::V5(c) => {
                use rumqttc::v5::mqttbytes::QoS;
                let qos = if qos1 { QoS::AtLeastOnce } else { QoS::AtMostOnce };
                c.try_publish(topic, qos, retain, payload)
                    .map_err(|e| e.to_string())
            }
            Publisher::V311(c) => {
                use rumqttc::QoS;
                let qos = if qos1 { QoS::AtLeastOnce } else { QoS::AtMostOnce };
                c.try_publish(topic, qos, retain, payload)
                    .map_err(|e| e.to_string())
            }
        };
        r.map_err(|reason| PublishError {
            topic: topic.to_string(),
            reason,
        })
    }

    /// Publishes, waiting for room in the request queue (not for the ack).
    pub async fn publish(&self, topic: &str, payload: Vec<u8>, retain: bool) -> Result<(), PublishError> {
        let r = match self {
            Publisher::V5(c) => c
                .publish(topic, rumqttc::v5::mqttbytes::QoS::AtLeastOnce, retain, payload)
                .await
                .map_err(|e| e.to_string()),
            Publisher::V311(c) => c
                .publish(topic, rumqttc::QoS::AtLeastOnce, retain, payload)
                .await
                .map_err(|e| e.to_string()),
        };
        r.map_err(|reason| PublishError {
            topic: topic.to_string(),
            reason,
        })
    }

    /// Acknowledges a received message (PUBACK, or PUBREC at QoS 2),
    /// waiting for room in the request queue.
    pub async fn ack(&self, a: Ack) -> Result<(), PublishError> {
        let r = match self {
            Publisher::V5(c) => {
                use rumqttc::v5::mqttbytes::{v5::Publish, QoS};
                let qos = if a.qos >= 2 {
                    QoS::ExactlyOnce
                } else {
                    QoS::AtLeastOnce
                };
                let mut p = Publish::new("", qos, Vec::new(), None);
                p.pkid = a.pkid;
                c.ack(&p).await.map_err(|e| e.to_string())
            }
            Publisher::V311(c) => {
                use rumqttc::{Publish, QoS};
                let qos = if a.qos >= 2 {
                    QoS::ExactlyOnce
                } else {
                    QoS::AtLeastOnce
                };
                let mut p = Publish::new("", qos, Vec::new());
                p.pkid = a.pkid;
                c.ack(&p).await.map_err(|e| e.to_string())
            }
        };
        r.map_err(|reason| PublishError {
            topic: String::new(),
            reason,
        })
    }

    pub async fn disconnect(&self) {
        let _ = match self {
            Publisher::V5(c) => c.disconnect().await.map_err(|e| e.to_string()),
            Publisher::V311(c) => c.disconnect().await.map_err(|e| e.to_string()),
        };
    }
}

/// Disconnects and waits for the client's event loop (`task`, from
/// [`spawn`]) to end by itself, which it does once it has written the
/// DISCONNECT, and so everything queued before it. A broker that is away
/// never takes the DISCONNECT: after 3 s the loop is stopped through
/// `stop` (the receiver given to [`spawn`]).
pub async fn close(publisher: &Publisher, mut task: tokio::task::JoinHandle<()>, stop: &watch::Sender<bool>) {
    let _ = tokio::time::timeout(Duration::from_secs(3), publisher.disconnect()).await;
    if tokio::time::timeout(Duration::from_secs(3), &mut task)
        .await
        .is_err()
    {
        let _ = stop.send(true);
        let _ = tokio::time::timeout(Duration::from_secs(5), task).await;
    }
}

/// Installs the process-wide rustls crypto provider (ring) once; without it
/// rustls' `ClientConfig::builder()` panics.
///
/// ring rather than aws-lc-rs: it builds without cmake in a third of the
/// time. rustls 0.23 marks ring's provider deprecated only because it lacks
/// post-quantum key exchange, which a plant-floor broker does not offer.
pub fn install_crypto_provider() {
    #[allow(deprecated)]
    let _ = rustls::crypto::ring::default_provider().install_default();
}

/// After a connection error: report it, then wait out the backoff (or a
/// stop). Returns false when the source should end.
async fn after_error(
    tx: &mpsc::Sender<SourceEvent>,
    backoff: &mut Backoff,
    stop: &mut watch::Receiver<bool>,
    error: String,
) -> bool {
    let d = backoff.next_delay_ms();
    if tx
        .send(SourceEvent::Disconnected {
            error,
            retry_in_ms: d,
        })
        .await
        .is_err()
    {
        return false;
    }
    tokio::select! {
        _ = tokio::time::sleep(Duration::from_millis(d)) => true,
        // A dropped stop sender is a stop: nobody is left to send one.
        r = stop.changed() => r.is_ok() && !*stop.borrow(),
    }
}

fn transport(s: &MqttSettings) -> rumqttc::Transport {
    match &s.tls {
        None => rumqttc::Transport::Tcp,
        Some(t) => rumqttc::Transport::tls_with_config(rumqttc::TlsConfiguration::Simple {
            ca: t.ca_pem.clone(),
            alpn: None,
            client_auth: t.client_auth.clone(),
        }),
    }
}

/// One poll of an event loop, in protocol-neutral terms.
enum Polled {
    ConnAck {
        session_present: bool,
    },
    Publish {
        topic: String,
        payload: Bytes,
        retain: bool,
        ack: Option<Ack>,
    },
    /// Our own DISCONNECT went out: a deliberate end.
    Disconnected,
    Other,
    Error(String),
}

/// What the polling task needs of an MQTT 3.1.1 or 5 event loop.
trait EventLoop: Send {
    fn poll(&mut self) -> impl std::future::Future<Output = Polled> + Send;
    fn subscribe(&self, topic: &str);
}

struct V311Loop {
    el: rumqttc::EventLoop,
    client: rumqttc::AsyncClient,
}

impl EventLoop for V311Loop {
    async fn poll(&mut self) -> Polled {
        use rumqttc::{Event, Outgoing, Packet};
        match self.el.poll().await {
            Ok(Event::Incoming(Packet::ConnAck(ack))) => Polled::ConnAck {
                session_present: ack.session_present,
            },
            Ok(Event::Incoming(Packet::Publish(p))) => Polled::Publish {
                ack: Ack::new(p.pkid, p.qos as u8),
                topic: p.topic,
                payload: p.payload,
                retain: p.retain,
            },
            Ok(Event::Outgoing(Outgoing::Disconnect)) => Polled::Disconnected,
            Ok(_) => Polled::Other,
            Err(e) => Polled::Error(e.to_string()),
        }
    }
    fn subscribe(&self, topic: &str) {
        let _ = self.client.try_subscribe(topic, rumqttc::QoS::AtLeastOnce);
    }
}

struct V5Loop {
    el: rumqttc::v5::EventLoop,
    client: rumqttc::v5::AsyncClient,
}

impl EventLoop for V5Loop {
    async fn poll(&mut self) -> Polled {
        use rumqttc::v5::mqttbytes::v5::Packet;
        use rumqttc::v5::Event;
        use rumqttc::Outgoing;
        match self.el.poll().await {
            Ok(Event::Incoming(Packet::ConnAck(ack))) => Polled::ConnAck {
                session_present: ack.session_present,
            },
            Ok(Event::Incoming(Packet::Publish(p))) => Polled::Publish {
                ack: Ack::new(p.pkid, p.qos as u8),
                topic: String::from_utf8_lossy(&p.topic).into_owned(),
                payload: p.payload,
                retain: p.retain,
            },
            Ok(Event::Outgoing(Outgoing::Disconnect)) => Polled::Disconnected,
            Ok(_) => Polled::Other,
            Err(e) => Polled::Error(e.to_string()),
        }
    }
    fn subscribe(&self, topic: &str) {
        let _ = self
            .client
            .try_subscribe(topic, rumqttc::v5::mqttbytes::QoS::AtLeastOnce);
    }
}

/// The polling task, the same for both protocols: resubscribe on a ConnAck
/// without a session, forward messages, back off after errors, end on stop.
async fn drive<L: EventLoop>(
    mut el: L,
    s: MqttSettings,
    topics: Vec<String>,
    tx: mpsc::Sender<SourceEvent>,
    mut stop: watch::Receiver<bool>,
) {
    let mut backoff = Backoff::new(s.reconnect_initial_ms, s.reconnect_max_ms);
    let total_permits = (s.queue_bytes.min(u32::MAX as usize) as u32).max(1);
    let queue_bytes =
        (s.queue_bytes > 0).then(|| std::sync::Arc::new(tokio::sync::Semaphore::new(total_permits as usize)));
    loop {
        let ev = tokio::select! {
            ev = el.poll() => ev,
            // A dropped stop sender is a stop: without this the loop would
            // spin on the closed channel.
            r = stop.changed() => { if r.is_err() || *stop.borrow() { break } else { continue } }
        };
        let out = match ev {
            Polled::ConnAck { session_present } => {
                backoff.reset();
                if !session_present {
                    for t in &topics {
                        el.subscribe(t);
                    }
                }
                SourceEvent::Connected { session_present }
            }
            Polled::Publish {
                topic,
                payload,
                retain,
                ack,
            } => {
                let budget = match &queue_bytes {
                    Some(sem) => {
                        let want = (payload.len() as u32).clamp(1, total_permits);
                        match sem.clone().acquire_many_owned(want).await {
                            Ok(p) => Budget(Some(std::sync::Arc::new(p))),
                            Err(_) => break,
                        }
                    }
                    None => Budget(None),
                };
                SourceEvent::Message {
                    topic,
                    payload,
                    recv_at: std::time::Instant::now(),
                    retain,
                    ack,
                    budget,
                }
            }
            Polled::Disconnected => break,
            Polled::Other => continue,
            Polled::Error(e) => {
                if !after_error(&tx, &mut backoff, &mut stop, e).await {
                    break;
                }
                continue;
            }
        };
        if tx.send(out).await.is_err() {
            break;
        }
    }
}

/// A last will: `<will_topic>` gets `{"online":false}` retained if we vanish.
#[derive(Debug, Clone, PartialEq)]
pub struct Will {
    pub topic: String,
    pub payload: Vec<u8>,
}

/// Starts the source. Returns the publisher and the polling task; the task
/// ends when `stop` turns true or the receiver of `tx` is dropped.
pub fn spawn(
    s: MqttSettings,
    topics: Vec<String>,
    will: Option<Will>,
    tx: mpsc::Sender<SourceEvent>,
    stop: watch::Receiver<bool>,
) -> (Publisher, tokio::task::JoinHandle<()>) {
    install_crypto_provider();
    let cap = 256;
    match s.protocol {
        Protocol::V311 => {
            let (client, el) = rumqttc::AsyncClient::new(v311_options(&s, will), cap);
            let el = V311Loop {
                el,
                client: client.clone(),
            };
            let task = tokio::spawn(drive(el, s, topics, tx, stop));
            (Publisher::V311(client), task)
        }
        Protocol::V5 => {
            let (client, el) = rumqttc::v5::AsyncClient::new(v5_options(&s, will), cap);
            let el = V5Loop {
                el,
                client: client.clone(),
            };
            let task = tokio::spawn(drive(el, s, topics, tx, stop));
            (Publisher::V5(client), task)
        }
    }
}

/// The user name and password, when the config gives a user.
fn credentials(s: &MqttSettings) -> Option<(String, String)> {
    let password = s.password.as_ref().map(|p| p.0.clone()).unwrap_or_default();
    s.username.clone().map(|u| (u, password))
}

/// The MQTT 3.1.1 client's options: manual acks, and packets read up to
/// the 3.1.1 ceiling whatever `max_packet_bytes` says (the decoder refuses
/// the payload; a packet the client refused would loop through
/// redelivery).
fn v311_options(s: &MqttSettings, will: Option<Will>) -> rumqttc::MqttOptions {
    let mut o = rumqttc::MqttOptions::new(&s.client_id, &s.host, s.port);
    o.set_keep_alive(Duration::from_secs(s.keep_alive_s.max(5)))
        .set_clean_session(s.clean_session)
        .set_manual_acks(true)
        .set_max_packet_size(s.max_packet_bytes.max(V311_READ_CEILING), s.max_packet_bytes)
        .set_transport(transport(s));
    if let Some((user, password)) = credentials(s) {
        o.set_credentials(user, password);
    }
    if let Some(w) = will {
        o.set_last_will(rumqttc::LastWill::new(
            w.topic,
            w.payload,
            rumqttc::QoS::AtLeastOnce,
            true,
        ));
    }
    o
}

/// The MQTT 5 client's options: manual acks, the packet limit and the
/// Receive Maximum announced, the session kept for `session_expiry_s`.
fn v5_options(s: &MqttSettings, will: Option<Will>) -> rumqttc::v5::MqttOptions {
    use rumqttc::v5::mqttbytes::v5::LastWill;
    use rumqttc::v5::mqttbytes::QoS;
    let mut o = rumqttc::v5::MqttOptions::new(&s.client_id, &s.host, s.port);
    o.set_keep_alive(Duration::from_secs(s.keep_alive_s.max(5)))
        .set_clean_start(s.clean_session)
        .set_manual_acks(true)
        .set_max_packet_size(Some(s.max_packet_bytes as u32))
        .set_transport(transport(s));
    if !s.clean_session {
        o.set_session_expiry_interval(Some(s.session_expiry_s));
    }
    if s.receive_maximum > 0 {
        o.set_receive_maximum(Some(s.receive_maximum));
    }
    if let Some((user, password)) = credentials(s) {
        o.set_credentials(user, password);
    }
    if let Some(w) = will {
        o.set_last_will(LastWill::new(w.topic, w.payload, QoS::AtLeastOnce, true, None));
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_should_double_up_to_the_cap_and_reset_on_connect() {
        let mut b = Backoff::new(100, 1000);
        let d: Vec<u64> = (0..6).map(|_| b.next_delay_ms()).collect();
        assert_eq!(d, vec![100, 200, 400, 800, 1000, 1000]);
        b.reset();
        assert_eq!(b.next_delay_ms(), 100);
    }

    #[test]
    fn a_zero_backoff_should_still_wait_a_millisecond() {
        let mut b = Backoff::new(0, 0);
        assert_eq!((b.next_delay_ms(), b.next_delay_ms()), (1, 1));
    }

    /// An event loop that never yields an event.
    struct Silent;

    impl EventLoop for Silent {
        async fn poll(&mut self) -> Polled {
            std::future::pending().await
        }
        fn subscribe(&self, _topic: &str) {}
    }

    /// An event loop that delivers messages of 1 MB, one per poll.
    struct Burst;

    impl EventLoop for Burst {
        async fn poll(&mut self) -> Polled {
            Polled::Publish {
                topic: "t".into(),
                payload: Bytes::from(vec![0u8; 1_000_000]),
                retain: false,
                ack: None,
            }
        }
        fn subscribe(&self, _topic: &str) {}
    }

    #[tokio::test]
    async fn the_source_should_hold_no_more_unanalysed_bytes_than_its_budget_whatever_the_count() {
        let mut s = settings();
        s.queue_bytes = 3_500_000;
        // Room for 1000 messages by count: the bytes are what binds.
        let (tx, mut rx) = mpsc::channel(1000);
        let (_stop_tx, stop_rx) = watch::channel(false);
        let task = tokio::spawn(drive(Burst, s, vec![], tx, stop_rx));
        tokio::time::sleep(Duration::from_millis(200)).await;
        let mut held = Vec::new();
        while let Ok(ev) = rx.try_recv() {
            held.push(ev);
        }
        assert_eq!(held.len(), 3, "3 of 1 MB fit a 3.5 MB budget");
        // One analysed (dropped): one more comes.
        held.pop();
        tokio::time::sleep(Duration::from_millis(100)).await;
        assert!(rx.try_recv().is_ok());
        assert!(rx.try_recv().is_err());
        task.abort();
    }

    fn settings() -> MqttSettings {
        MqttSettings {
            host: "127.0.0.1".into(),
            port: 1,
            protocol: Protocol::V5,
            client_id: "t".into(),
            clean_session: true,
            session_expiry_s: 0,
            keep_alive_s: 5,
            username: None,
            password: None,
            tls: None,
            reconnect_initial_ms: 100,
            reconnect_max_ms: 100,
            max_packet_bytes: 1024,
            queue_bytes: 0,
            receive_maximum: 0,
            sparkplug_host_id: None,
        }
    }

    #[tokio::test]
    async fn the_polling_loop_should_end_when_its_stop_sender_is_dropped() {
        let s = settings();
        let (tx, _rx) = mpsc::channel(1);
        let (stop_tx, stop_rx) = watch::channel(false);
        let task = tokio::spawn(drive(Silent, s, vec![], tx, stop_rx));
        drop(stop_tx);
        tokio::time::timeout(Duration::from_secs(5), task)
            .await
            .expect("the loop ends, it does not spin")
            .unwrap();
    }

    /// MQTT 5: the CONNECT announces the analysis queue's capacity as the
    /// Receive Maximum, so the broker holds back what the queue could not
    /// take. Read from the packet a listener of the test's own receives.
    #[tokio::test]
    async fn an_mqtt_5_connect_should_announce_the_receive_maximum() {
        use rumqttc::v5::mqttbytes::v5::Packet;
        use tokio::io::AsyncReadExt;
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let mut s = settings();
        s.port = listener.local_addr().unwrap().port();
        s.receive_maximum = 4096;
        let (tx, _rx) = mpsc::channel(16);
        let (_stop_tx, stop_rx) = watch::channel(false);
        let (_publisher, task) = spawn(s, vec![], None, tx, stop_rx);
        let (mut sock, _) = tokio::time::timeout(Duration::from_secs(5), listener.accept())
            .await
            .unwrap()
            .unwrap();
        let mut buf = bytes::BytesMut::new();
        let connect = loop {
            let mut chunk = [0u8; 512];
            let n = tokio::time::timeout(Duration::from_secs(5), sock.read(&mut chunk))
                .await
                .unwrap()
                .unwrap();
            assert!(n > 0, "closed before a whole CONNECT");
            buf.extend_from_slice(&chunk[..n]);
            if let Ok(p) = Packet::read(&mut buf.clone(), None) {
                break p;
            }
        };
        let Packet::Connect(c, ..) = connect else {
            panic!("not a CONNECT: {connect:?}")
        };
        assert_eq!(c.properties.and_then(|p| p.receive_maximum), Some(4096));
        task.abort();
    }
}
