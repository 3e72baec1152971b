//! Numbers as people read them, for every layer's error messages.

/// A number as people read it in an error: as Rust prints it when that is
/// short, in scientific notation otherwise (`1e300`, not 301 digits).
pub fn shown(v: f64) -> String {
    let plain = v.to_string();
    if plain.len() <= 12 {
        plain
    } else {
        format!("{v:e}")
    }
}
