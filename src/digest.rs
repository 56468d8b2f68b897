//! Contents named by their SHA-256: what a sweep's key names its tables by, and what an
//! FMU's manifest names its files by, so that an edit is seen whatever the paths.

use sha2::{Digest, Sha256};
use shhs_compiler::codegen::Series;

/// The hex digest of a text.
pub fn text(s: &str) -> String {
    hex(Sha256::digest(s.as_bytes()).as_slice())
}

/// The hex digest of input tables as a run reads them: every sample's time and value
/// bits, each series with its length.
pub fn series(series: &[Series]) -> String {
    let mut h = Sha256::new();
    for s in series {
        h.update((s.times.len() as u64).to_le_bytes());
        for (t, v) in s.times.iter().zip(&s.values) {
            h.update(t.to_bits().to_le_bytes());
            h.update(v.to_bits().to_le_bytes());
        }
    }
    hex(h.finalize().as_slice())
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
