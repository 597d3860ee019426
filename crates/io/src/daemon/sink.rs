//! The `--windows-out` / `--twin-out` JSON-lines files.

use super::core::WindowReport;
use super::DaemonError;
use std::io::Write;
use std::path::Path;

/// A JSON-lines file of window reports (or twin steps). Each line goes to
/// the file whole, in one write, as it is made: a daemon killed at any point
/// leaves every window before it and no half line (a buffer held them until
/// a clean stop).
pub struct WindowSink {
    file: std::fs::File,
    line: Vec<u8>,
}

impl WindowSink {
    pub fn create(p: &Path) -> Result<Self, DaemonError> {
        let file = std::fs::File::create(p).map_err(|source| DaemonError::WindowsOut {
            path: p.to_path_buf(),
            source,
        })?;
        Ok(WindowSink {
            file,
            line: Vec::with_capacity(4096),
        })
    }
    pub fn write(&mut self, r: &WindowReport) -> std::io::Result<()> {
        self.write_json(r)
    }
    /// Any report as one JSON line.
    pub fn write_json<T: serde::Serialize>(&mut self, r: &T) -> std::io::Result<()> {
        self.line.clear();
        serde_json::to_writer(&mut self.line, r)?;
        self.line.push(b'\n');
        self.file.write_all(&self.line)
    }
    /// Nothing is held back; kept for callers that end with it.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

#[cfg(test)]
#[test]
fn a_window_line_should_be_in_the_file_as_soon_as_it_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("w.jsonl");
    let mut sink = WindowSink::create(&p).unwrap();
    for i in 0..3 {
        sink.write_json(&serde_json::json!({"window": i})).unwrap();
        // Read back before any flush or drop: every line so far is there,
        // whole.
        let text = std::fs::read_to_string(&p).unwrap();
        assert_eq!(text.lines().count(), i + 1, "{text}");
        assert!(text.ends_with('\n'));
    }
}
