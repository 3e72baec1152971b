//! Bounded reads of the text files a user names (run files, game files,
//! trials grids, traces): a file is read up to its limit and no further,
//! so `/dev/zero` or a huge file is refused at once instead of filling
//! memory (docs/games.md lists the limits).

use std::io::Read;
use std::path::Path;

/// The largest run file, game file or trials grid read, in bytes (1 MiB).
pub const MAX_TEXT_BYTES: u64 = 1 << 20;

/// The largest trace `plot` and `watch --trace` read, in bytes (256 MiB:
/// about five million rows).
pub const MAX_TRACE_BYTES: u64 = 256 << 20;

/// Reads `path` as UTF-8 text of at most `limit` bytes. The error says
/// why for people (no path of the build machine, no Debug dump) and does
/// not name the file: the caller does.
pub fn read_text(path: &Path, limit: u64) -> Result<String, String> {
    let file = std::fs::File::open(path).map_err(|e| format!("cannot read it: {e}"))?;
    let mut bytes = Vec::new();
    file.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| format!("cannot read it: {e}"))?;
    if bytes.len() as u64 > limit {
        return Err(format!(
            "it is larger than {limit} bytes, the limit for this file"
        ));
    }
    String::from_utf8(bytes).map_err(|e| {
        format!(
            "it is not UTF-8 text (byte {} is not)",
            e.utf8_error().valid_up_to()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_endless_or_binary_file_is_refused_quickly() {
        let e = read_text(Path::new("/dev/zero"), MAX_TEXT_BYTES).unwrap_err();
        assert_eq!(
            e,
            "it is larger than 1048576 bytes, the limit for this file"
        );
        let dir = std::env::temp_dir().join(format!("nashtrack-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("bin");
        std::fs::write(&p, b"ab\xffc").unwrap();
        assert_eq!(
            read_text(&p, 100).unwrap_err(),
            "it is not UTF-8 text (byte 2 is not)"
        );
        std::fs::write(&p, b"abc").unwrap();
        assert_eq!(read_text(&p, 3).unwrap(), "abc");
        assert!(read_text(&p, 2).is_err());
        assert!(read_text(&dir.join("missing"), 2)
            .unwrap_err()
            .starts_with("cannot read it: "));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
