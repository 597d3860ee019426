//! Generated sessions kept by content key in `target/tmp/sessions`, so a
//! validation run synthesises a plant's sessions once (docs/testing.md,
//! "Caches"). The key covers everything the messages depend on: the
//! scenario as written, the machine file, and the source of the model and
//! of the synthesiser (crates/model/src and crates/monitor/src/synth), so
//! an edit to either never reads a stale session.

use super::sessions::{generate, root, sorted_entries};
use rotortwin::synth::Scenario;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Every file under `dir`, in path order, into `h` (name and bytes).
fn hash_tree(h: &mut Sha256, dir: &Path) {
    for p in sorted_entries(dir) {
        if p.is_dir() {
            hash_tree(h, &p);
        } else {
            h.update(p.strip_prefix(root()).unwrap().to_string_lossy().as_bytes());
            h.update(std::fs::read(&p).unwrap());
        }
    }
}

/// The hash of the code that writes a session (read once per run).
fn code_key() -> &'static [u8] {
    static KEY: OnceLock<Vec<u8>> = OnceLock::new();
    KEY.get_or_init(|| {
        let mut h = Sha256::new();
        hash_tree(&mut h, &root().join("crates/model/src"));
        hash_tree(&mut h, &root().join("crates/monitor/src/synth"));
        h.update(std::fs::read(root().join("configs/szlh420.toml")).unwrap());
        h.finalize().to_vec()
    })
}

/// The session of `sc` (synthesised from the bundled machine file by
/// [`generate`]), from the cache when its key is there. Written under a
/// temporary name and renamed, so a second process never reads half a
/// file.
pub fn generate_cached(sc: &Scenario) -> PathBuf {
    let mut h = Sha256::new();
    h.update(code_key());
    h.update(toml::to_string(sc).unwrap().as_bytes());
    let key: String = h.finalize()[..8].iter().map(|b| format!("{b:02x}")).collect();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("sessions");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{}-{key}.mcap", sc.name));
    if path.exists() {
        return path;
    }
    let tmp = tempfile::tempdir_in(&dir).unwrap();
    let written = generate(sc, tmp.path());
    std::fs::rename(written, &path).unwrap();
    path
}
