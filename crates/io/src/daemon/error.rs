//! What can stop the daemon from starting or running, each with what to do.

use crate::ingest::recording::SessionError;
use rotortwin_model::solve::SolveError;
use std::net::SocketAddr;
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error("{path} has no [mqtt] table; `run` needs a broker (add [mqtt] host = ..., or use `rotortwin replay` for recordings)")]
    NoBroker { path: PathBuf },
    #[error("the twin's model run failed for asset {asset}: {source}")]
    Map { asset: String, source: SolveError },
    #[error("cannot start the recording at {}: {source}", path.display())]
    Recording { path: PathBuf, source: SessionError },
    #[error("cannot create {}: {source}", path.display())]
    WindowsOut { path: PathBuf, source: std::io::Error },
    #[error("cannot listen for metrics on {addr}; change metrics.listen or free the port: {source}")]
    Listen {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("cannot start the analysis thread: {0}")]
    Thread(std::io::Error),
    #[error("the analysis thread panicked")]
    Panicked,
}
