//! File-system probes shared by config validation and the recorder.

use std::path::Path;

/// Whether files can be created in the existing directory `dir`: what the OS
/// says (a probe file written and removed), not the mode bits — root writes
/// into a 0555 directory, nobody into a read-only mount.
pub(crate) fn probe_writable(dir: &Path) -> std::io::Result<()> {
    let probe = dir.join(format!(".forcegate-write-test-{}", std::process::id()));
    std::fs::write(&probe, b"forcegate")?;
    std::fs::remove_file(&probe)
}

/// The largest config or controller XML read, bytes (the shipped ones are a
/// few KiB).
pub const MAX_TEXT_FILE: u64 = 1 << 20;

/// Reads a config file as text: a regular file of at most
/// [`MAX_TEXT_FILE`] bytes (a FIFO, a device like `/dev/zero` or a huge file
/// is refused instead of read forever).
pub(crate) fn read_text(path: &Path) -> std::io::Result<String> {
    use std::io::{Error, ErrorKind, Read};
    let file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(Error::new(
            ErrorKind::InvalidInput,
            if meta.is_dir() {
                "is a directory"
            } else {
                "not a regular file"
            },
        ));
    }
    if meta.len() > MAX_TEXT_FILE {
        return Err(Error::new(
            ErrorKind::InvalidData,
            format!(
                "{} bytes, larger than any config ({MAX_TEXT_FILE} at most)",
                meta.len()
            ),
        ));
    }
    let mut text = String::new();
    file.take(MAX_TEXT_FILE + 1).read_to_string(&mut text)?;
    Ok(text)
}

/// Whether `ip` is an address of this host (or the wildcard): a UDP socket
/// can be bound to it on an ephemeral port. Nothing is sent.
pub(crate) fn is_local_ip(ip: std::net::IpAddr) -> bool {
    ip.is_unspecified() || std::net::UdpSocket::bind((ip, 0)).is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_addresses_are_told_from_foreign_ones_without_sending() {
        assert!(is_local_ip("127.0.0.1".parse().unwrap()));
        assert!(is_local_ip("0.0.0.0".parse().unwrap()));
        // TEST-NET-3 (RFC 5737): documentation only, never a host's address.
        assert!(!is_local_ip("203.0.113.77".parse().unwrap()));
    }

    #[test]
    fn only_small_regular_files_are_read_as_text() {
        assert!(read_text(Path::new("/dev/zero")).is_err());
        assert!(read_text(Path::new("/")).is_err());
        assert!(
            read_text(Path::new(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/Cargo.toml"
            )))
            .is_ok()
        );
    }
}
