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
    // A byte-order mark, which some editors write at the start of UTF-8
    // text, is not part of the text: it would be an invisible first
    // character no parser takes.
    let text = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(&bytes);
    std::str::from_utf8(text).map(str::to_string).map_err(|e| {
        format!(
            "it is not UTF-8 text (byte {} is not)",
            e.valid_up_to() + (bytes.len() - text.len())
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A UTF-8 byte-order mark is dropped; the rest is the text, and a
    /// BOM alone is an empty file.
    #[test]
    fn a_byte_order_mark_is_not_part_of_the_text() {
        let dir = std::env::temp_dir().join(format!("nashtrack-bom-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("g.toml");
        for (bytes, want) in [
            (&b"\xef\xbb\xbfplayers = 2\n"[..], Ok("players = 2\n")),
            (b"\xef\xbb\xbf", Ok("")),
            (b"players = 2\n", Ok("players = 2\n")),
            (
                b"\xef\xbb\xbf\xff",
                Err("it is not UTF-8 text (byte 3 is not)"),
            ),
        ] {
            std::fs::write(&p, bytes).unwrap();
            assert_eq!(
                read_text(&p, MAX_TEXT_BYTES).as_deref(),
                want.map_err(String::from).as_deref()
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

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
