//! File-system probes shared by config validation and the recorder.

use std::path::Path;

/// Whether files can be created in the existing directory `dir`: what the OS
/// says (a probe file written and removed), not the mode bits — root writes
/// into a 0555 directory, nobody into a read-only mount.
pub fn probe_writable(dir: &Path) -> std::io::Result<()> {
    let probe = dir.join(format!(".forcegate-write-test-{}", std::process::id()));
    std::fs::write(&probe, b"forcegate")?;
    std::fs::remove_file(&probe)
}
