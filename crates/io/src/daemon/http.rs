//! The metrics endpoint: `GET /metrics` (Prometheus text, 0.0.4) and
//! `GET /healthz` (200 while the analysis thread is alive, 503 when it has
//! not published for [`Limits::stale_after`]), served by hyper's HTTP/1.1
//! server.
//!
//! What hyper leaves to its user, handled here:
//! - a connection cap ([`Limits::max_connections`]): a connection past it
//!   is closed at once, so idle or slow clients cannot use up the process's
//!   file descriptors (`LimitNOFILE`);
//! - accept errors (EMFILE, ENFILE, ECONNABORTED) back off for 100 ms
//!   instead of spinning the loop;
//! - a header read timeout (slow clients) and a whole-connection lifetime,
//!   so a held-open keep-alive connection is eventually closed.
//!
//! The scrape renders the analysis thread's last published snapshot: it
//! never waits on the core.

use super::metrics::MetricsSnapshot;
use bytes::Bytes;
use http_body_util::Full;
use hyper::{Method, Request, Response, StatusCode};
use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;

/// The endpoint's limits. 1024 connections fit the unit's
/// `LimitNOFILE=4096` with room for the MQTT socket, the recording and the
/// journal, and hold a flood of 1000 idle clients without refusing a
/// scrape; an idle client is dropped after `header_read_timeout`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub max_connections: usize,
    pub header_read_timeout: Duration,
    /// A connection is closed after this long, kept alive or not.
    pub max_connection_age: Duration,
    /// `/healthz` fails when the snapshot is older than this.
    pub stale_after: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_connections: 1024,
            header_read_timeout: Duration::from_secs(5),
            max_connection_age: Duration::from_secs(60),
            stale_after: Duration::from_secs(30),
        }
    }
}

/// Binds the listener (errors say which address failed).
pub async fn bind(addr: SocketAddr) -> std::io::Result<TcpListener> {
    TcpListener::bind(addr).await
}

fn text(status: StatusCode, ctype: &'static str, body: impl Into<Bytes>) -> Response<Full<Bytes>> {
    let mut r = Response::new(Full::new(body.into()));
    *r.status_mut() = status;
    r.headers_mut().insert(
        hyper::header::CONTENT_TYPE,
        hyper::header::HeaderValue::from_static(ctype),
    );
    r
}

/// One request's answer.
fn route(
    req: &Request<hyper::body::Incoming>,
    snapshot: &MetricsSnapshot,
    limits: &Limits,
) -> Response<Full<Bytes>> {
    if req.method() != Method::GET && req.method() != Method::HEAD {
        return text(StatusCode::METHOD_NOT_ALLOWED, "text/plain", "GET only\n");
    }
    match req.uri().path() {
        "/metrics" => text(
            StatusCode::OK,
            "text/plain; version=0.0.4; charset=utf-8",
            snapshot.render(),
        ),
        "/healthz" => match snapshot.age() {
            Some(a) if a <= limits.stale_after => text(StatusCode::OK, "text/plain", "ok\n"),
            Some(a) => text(
                StatusCode::SERVICE_UNAVAILABLE,
                "text/plain",
                format!("analysis thread silent for {:.0} s\n", a.as_secs_f64()),
            ),
            None => text(StatusCode::SERVICE_UNAVAILABLE, "text/plain", "starting\n"),
        },
        _ => text(StatusCode::NOT_FOUND, "text/plain", "try /metrics\n"),
    }
}

/// Serves until `stop` completes.
pub async fn serve<S>(listener: TcpListener, snapshot: MetricsSnapshot, limits: Limits, stop: S)
where
    S: Future<Output = ()>,
{
    let permits = Arc::new(Semaphore::new(limits.max_connections));
    tokio::pin!(stop);
    loop {
        let acc = tokio::select! {
            _ = &mut stop => break,
            acc = listener.accept() => acc,
        };
        let sock = match acc {
            Ok((sock, _)) => sock,
            Err(e) => {
                tracing::warn!(error = %e, "metrics endpoint: accept failed; retrying in 100 ms");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let Ok(permit) = permits.clone().try_acquire_owned() else {
            // Over the cap: closed at once (the client sees a reset or EOF).
            drop(sock);
            continue;
        };
        let snapshot = snapshot.clone();
        tokio::spawn(async move {
            let svc = hyper::service::service_fn(move |req| {
                let r = route(&req, &snapshot, &limits);
                async move { Ok::<_, std::convert::Infallible>(r) }
            });
            let conn = hyper::server::conn::http1::Builder::new()
                .timer(hyper_util::rt::TokioTimer::new())
                .header_read_timeout(limits.header_read_timeout)
                .serve_connection(hyper_util::rt::TokioIo::new(sock), svc);
            let _ = tokio::time::timeout(limits.max_connection_age, conn).await;
            drop(permit);
        });
    }
}

/// A blocking scrape, for tests and the CLI: returns the body of GET `path`.
pub fn get(addr: SocketAddr, path: &str) -> std::io::Result<String> {
    get_with_status(addr, path).map(|(_, body)| body)
}

/// As [`get`], with the status code.
pub fn get_with_status(addr: SocketAddr, path: &str) -> std::io::Result<(u16, String)> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect_timeout(&addr, Duration::from_secs(2))?;
    s.set_read_timeout(Some(Duration::from_secs(5)))?;
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )?;
    let mut out = String::new();
    s.read_to_string(&mut out)?;
    let status = out.split(' ').nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    Ok((
        status,
        out.split_once("\r\n\r\n")
            .map(|(_, b)| b.to_string())
            .unwrap_or_default(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    async fn started(
        limits: Limits,
        snapshot: MetricsSnapshot,
    ) -> (SocketAddr, tokio::sync::oneshot::Sender<()>) {
        let l = bind("127.0.0.1:0".parse().unwrap()).await.unwrap();
        let addr = l.local_addr().unwrap();
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        tokio::spawn(serve(l, snapshot, limits, async move {
            let _ = rx.await;
        }));
        (addr, tx)
    }

    fn blocking<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> tokio::task::JoinHandle<T> {
        tokio::task::spawn_blocking(f)
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn healthz_should_fail_until_the_analysis_thread_publishes_and_after_it_goes_silent() {
        let snap = MetricsSnapshot::default();
        let limits = Limits {
            stale_after: Duration::from_millis(300),
            ..Default::default()
        };
        let (addr, _stop) = started(limits, snap.clone()).await;
        let (code, body) = blocking(move || get_with_status(addr, "/healthz").unwrap())
            .await
            .unwrap();
        assert_eq!((code, body.as_str()), (503, "starting\n"));
        snap.publish(&crate::daemon::Metrics::default());
        let (code, _) = blocking(move || get_with_status(addr, "/healthz").unwrap())
            .await
            .unwrap();
        assert_eq!(code, 200);
        tokio::time::sleep(Duration::from_millis(400)).await;
        let (code, body) = blocking(move || get_with_status(addr, "/healthz").unwrap())
            .await
            .unwrap();
        assert_eq!(code, 503, "{body}");
        let (code, _) = blocking(move || get_with_status(addr, "/nope").unwrap())
            .await
            .unwrap();
        assert_eq!(code, 404);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn idle_connections_past_the_cap_should_be_closed_and_scrapes_still_served() {
        let snap = MetricsSnapshot::default();
        snap.publish(&crate::daemon::Metrics::default());
        let limits = Limits {
            max_connections: 8,
            ..Default::default()
        };
        let (addr, _stop) = started(limits, snap).await;
        let r = blocking(move || {
            use std::io::Read;
            // 20 idle clients that never send a request: 8 are held.
            let idle: Vec<std::net::TcpStream> = (0..20)
                .map(|_| std::net::TcpStream::connect(addr).unwrap())
                .collect();
            std::thread::sleep(Duration::from_millis(200));
            let mut closed = 0;
            for mut s in &idle {
                s.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
                let mut b = [0u8; 1];
                // EOF or a reset: the server closed it; a timeout: still held.
                let eof = match s.read(&mut b) {
                    Ok(0) => true,
                    Ok(_) => false,
                    Err(e) => e.kind() == std::io::ErrorKind::ConnectionReset,
                };
                closed += usize::from(eof);
            }
            // A scrape while 8 are held: refused (the cap is full) until one goes.
            let while_full = get_with_status(addr, "/metrics").map(|r| r.0).unwrap_or(0);
            drop(idle);
            std::thread::sleep(Duration::from_millis(200));
            let after = get_with_status(addr, "/metrics").unwrap().0;
            (closed, while_full, after)
        })
        .await
        .unwrap();
        let (closed, while_full, after) = r;
        assert!(closed >= 12, "only {closed} of the 12 over the cap were closed");
        assert_ne!(while_full, 200, "the cap holds");
        assert_eq!(after, 200);
    }
}
