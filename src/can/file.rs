//! Reading a whole input file (DBC here; the daemon's config and the emulator's scenarios
//! above) with a size cap checked before the read, so a wrong path to a disk image or a
//! runaway log is refused at once with one line instead of being loaded into memory and
//! parsed for minutes.

use std::io::{self, Read};
use std::path::Path;

/// Largest DBC file read, bytes. Vehicle DBCs run to a few MB; 16 MiB leaves room (and
/// the parser takes tens of seconds on that much).
pub const MAX_DBC_BYTES: u64 = 16 << 20;
/// Largest configuration or scenario file read, bytes. Ours are a few KB.
pub const MAX_TOML_BYTES: u64 = 1 << 20;

/// Reads `path` whole, refusing a directory and anything larger than `max_bytes`. The size is
/// checked on the metadata first and again while reading (a FIFO or a `/proc` file reports
/// no size). The error text is one line, without the path (callers name it).
pub fn read_capped(path: &Path, max_bytes: u64) -> io::Result<Vec<u8>> {
    let file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    if meta.is_dir() {
        return Err(io::Error::other("is a directory, not a file"));
    }
    if meta.len() > max_bytes {
        return Err(too_large(Some(meta.len()), max_bytes));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(max_bytes + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_large(None, max_bytes));
    }
    Ok(bytes)
}

/// Like [`read_capped`], for text that must be UTF-8.
pub fn read_capped_to_string(path: &Path, max_bytes: u64) -> io::Result<String> {
    let bytes = read_capped(path, max_bytes)?;
    String::from_utf8(bytes).map_err(|e| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!(
                "not UTF-8 text (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ),
        )
    })
}

fn too_large(len: Option<u64>, max_bytes: u64) -> io::Error {
    let size = match len {
        Some(n) => format!("{n} bytes"),
        None => "larger".to_string(),
    };
    io::Error::new(
        io::ErrorKind::InvalidData,
        format!("file is too large ({size}; the limit is {max_bytes} bytes)"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn caps_size_refuses_directories_and_non_utf8() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f");
        std::fs::write(&p, b"0123456789").unwrap();
        assert_eq!(read_capped(&p, 10).unwrap(), b"0123456789");
        let e = read_capped(&p, 9).unwrap_err().to_string();
        assert_eq!(e, "file is too large (10 bytes; the limit is 9 bytes)");
        let e = read_capped(dir.path(), 9).unwrap_err().to_string();
        assert!(e.contains("directory"), "{e}");
        std::fs::write(&p, b"ab\xffc").unwrap();
        let e = read_capped_to_string(&p, 10).unwrap_err().to_string();
        assert_eq!(e, "not UTF-8 text (invalid byte at offset 2)");
    }
}
