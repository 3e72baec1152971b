//! The wire format: a versioned envelope, bincode-encoded.
//!
//! Every message carries the run id, tick `k`, step `s`, the sender and a
//! payload. Decoding is bounded before allocation: the byte length is
//! checked against the run's vector length first, and bincode's limit caps
//! any length prefix, so arbitrary bytes cannot make a process allocate
//! more than one message's worth.

use serde::{Deserialize, Serialize};

/// Bumped on any incompatible change to [`Envelope`] or [`Payload`]
/// (3: iterates of constrained games carry the multipliers; 6: traffic
/// per host, docs/protocol.md).
pub const VERSION: u16 = 6;

/// `sender` of messages from the coordinator.
pub const COORDINATOR: u32 = u32::MAX;

/// Hard cap on one message, whatever the run: room for the `N d` floats of
/// the largest run (`MAX_PLAYERS * MAX_DIM`), with its multipliers.
pub const MAX_MESSAGE_BYTES: usize = 8 << 20;
const _: () = assert!(
    MAX_MESSAGE_BYTES
        >= 8 * nashtrack_core::settings::MAX_PLAYERS * nashtrack_core::settings::MAX_DIM
            + (1 << 20)
);
// A host's report of many seats fits as well.
const _: () =
    assert!(MAX_MESSAGE_BYTES >= 8 * nashtrack_core::session::host::MAX_REPORT_WORDS + (1 << 20));

/// One message: who sent it for which run, tick and step, and what.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    /// The wire version ([`VERSION`]).
    pub version: u16,
    /// The run id.
    pub run: u64,
    /// The sender (a player id, or the coordinator's).
    pub sender: u32,
    /// The tick.
    pub k: u64,
    /// The step within the tick.
    pub s: u32,
    /// What the message carries.
    pub payload: Payload,
}

/// What a message carries.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Payload {
    /// Sampling instant `t_k` (coordinator to players).
    Tick {
        /// The sampling instant.
        t: f64,
    },
    /// `hat x^{i,s}_k` (player to neighbours). In a game with `m` shared
    /// constraints (version 3 on) the vector is followed by the sender's
    /// multipliers `lambda_i` and auxiliaries `z_i`: `N d + 2 m` entries.
    Iterate {
        /// The vector.
        x: Vec<f64>,
    },
    /// `x^i_k` (player to coordinator), with the messages the player has
    /// dropped so far as `(reason code, count)` pairs
    /// ([`nashtrack_core::drops::DropReason`]), non-zero counts only.
    Report {
        /// The corrected estimate.
        x: Vec<f64>,
        /// Drops so far by reason code.
        dropped: Vec<(u16, u64)>,
    },
    /// The player's estimate diverged at `(k, s)`.
    Diverged,
    /// The run is over (`ok`) or aborted, with the reason.
    Stop {
        /// Whether the run completed.
        ok: bool,
        /// Why it stopped.
        reason: String,
    },
    /// Coordinator to a player coming back into a running game: restart
    /// from estimate `x` (its last report) at tick `k` of the envelope.
    Rejoin {
        /// The estimate to restart from.
        x: Vec<f64>,
    },
    /// Completed ticks, for observers (coordinator to watchers), in order.
    Rows {
        /// One snapshot per tick.
        rows: Vec<nashtrack_core::observe::Snapshot>,
    },
    /// How the run is going, for observers (coordinator to watchers).
    Status(nashtrack_core::observe::RunStatus),
    /// Sampling instant `t_k` with the values of the live inputs this
    /// player reads, in the order of its inputs (coordinator to one player,
    /// on its own tick key; docs/inputs.md).
    TickInputs {
        /// The sampling instant.
        t: f64,
        /// The inputs' values.
        inputs: Vec<f64>,
    },
    /// A host's report (version 6 on): its seats' reports of a tick in
    /// one message, on the host's report key (host to coordinator).
    Reports {
        /// One per seat.
        items: Vec<SeatReport>,
    },
    /// Sampling instant `t_k` again, for the players listed only: a
    /// repeat of an overdue tick on the common tick key (version 6 on;
    /// coordinator to every host, each seat listed taking it).
    TickTo {
        /// The sampling instant.
        t: f64,
        /// The players it is for.
        players: Vec<u32>,
    },
}

/// One seat's report in a host's [`Payload::Reports`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum SeatReport {
    /// `x^i_k` of player `player`, with its drop counts so far (as in
    /// [`Payload::Report`]).
    Estimate {
        /// The seat's player.
        player: u32,
        /// The tick.
        k: u64,
        /// The corrected estimate.
        x: Vec<f64>,
        /// Drops so far by reason code.
        dropped: Vec<(u16, u64)>,
    },
    /// Player `player`'s estimate diverged at `(k, s)`.
    Diverged {
        /// The seat's player.
        player: u32,
        /// The tick.
        k: u64,
        /// The step.
        s: u32,
    },
}

/// Why bytes were not accepted as a message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    /// Larger than the run allows: (got, limit).
    #[error("message of {0} bytes is over the limit of {1}")]
    TooLarge(usize, usize),
    /// Not a message.
    #[error("undecodable message: {0}")]
    Decode(String),
    /// Bytes after the message.
    #[error("trailing bytes after the message")]
    Trailing,
    /// Another wire version.
    #[error("wire version {0}, expected {VERSION}")]
    Version(u16),
    #[error("message for run 0x{got:016x}, this is run 0x{want:016x}")]
    /// For another run.
    Run {
        /// The message's run.
        got: u64,
        /// This run.
        want: u64,
    },
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard()
        .with_little_endian()
        .with_fixed_int_encoding()
        .with_limit::<MAX_MESSAGE_BYTES>()
}

/// Encodes a message.
pub fn encode(e: &Envelope) -> Vec<u8> {
    // Encoding a plain struct into a Vec cannot fail.
    bincode::serde::encode_to_vec(e, config()).unwrap_or_default()
}

/// Decodes one message of a run whose vectors have `len` entries.
pub fn decode(bytes: &[u8], run: u64, len: usize) -> Result<Envelope, WireError> {
    // Envelope header, enum tags, length prefixes, a short reason or the
    // drop counts (at most 10 bytes per reason).
    let bound = len
        .saturating_mul(8)
        .saturating_add(512 + 10 * nashtrack_core::drops::DropReason::ALL.len());
    decode_within(bytes, run, bound)
}

/// Decodes one message on the tick key of a run of `players` players
/// whose vectors have `len` entries: a repeat there lists up to every
/// player.
pub fn decode_tick(
    bytes: &[u8],
    run: u64,
    len: usize,
    players: usize,
) -> Result<Envelope, WireError> {
    decode(bytes, run, len.max(players.saturating_mul(4).div_ceil(8)))
}

/// Decodes one message on a report key of a run whose vectors have `len`
/// entries: a host's report holds up to
/// [`nashtrack_core::session::host::MAX_REPORT_WORDS`] words, or one
/// seat's report however long.
pub fn decode_report(bytes: &[u8], run: u64, len: usize) -> Result<Envelope, WireError> {
    use nashtrack_core::session::host::{MAX_REPORT_WORDS, REPORT_ITEM_WORDS};
    let words = MAX_REPORT_WORDS.max(len.saturating_add(REPORT_ITEM_WORDS));
    decode_within(bytes, run, words.saturating_mul(8).saturating_add(512))
}

/// Decodes one message of at most `bound` bytes (and at most
/// [`MAX_MESSAGE_BYTES`]): for observers, which do not know the run's
/// vector length before its first status.
pub fn decode_within(bytes: &[u8], run: u64, bound: usize) -> Result<Envelope, WireError> {
    let bound = bound.min(MAX_MESSAGE_BYTES);
    if bytes.len() > bound {
        return Err(WireError::TooLarge(bytes.len(), bound));
    }
    let (e, used): (Envelope, usize) = bincode::serde::decode_from_slice(bytes, config())
        .map_err(|e| WireError::Decode(e.to_string()))?;
    if used != bytes.len() {
        return Err(WireError::Trailing);
    }
    if e.version != VERSION {
        return Err(WireError::Version(e.version));
    }
    if e.run != run {
        return Err(WireError::Run {
            got: e.run,
            want: run,
        });
    }
    Ok(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(payload: Payload) -> Envelope {
        Envelope {
            version: VERSION,
            run: 7,
            sender: 2,
            k: 11,
            s: 1,
            payload,
        }
    }

    /// The byte layout docs/protocol.md documents, built by hand: an
    /// outside implementation can rely on it.
    #[test]
    fn the_documented_layout_is_the_encoding() {
        let mut want = Vec::new();
        want.extend(VERSION.to_le_bytes());
        want.extend(7u64.to_le_bytes()); // run
        want.extend(2u32.to_le_bytes()); // sender
        want.extend(11u64.to_le_bytes()); // k
        want.extend(1u32.to_le_bytes()); // s
        want.extend(2u32.to_le_bytes()); // Payload::Report
        want.extend(2u64.to_le_bytes()); // x: length, then the floats
        want.extend(0.5f64.to_le_bytes());
        want.extend((-1.0f64).to_le_bytes());
        want.extend(1u64.to_le_bytes()); // dropped: length, then (u16, u64)
        want.extend(3u16.to_le_bytes());
        want.extend(9u64.to_le_bytes());
        let got = encode(&env(Payload::Report {
            x: vec![0.5, -1.0],
            dropped: vec![(3, 9)],
        }));
        assert_eq!(got, want);
        let stop = encode(&env(Payload::Stop {
            ok: true,
            reason: "ab".into(),
        }));
        let tail: Vec<u8> = [
            4u32.to_le_bytes().as_slice(),
            &[1],
            &2u64.to_le_bytes(),
            b"ab",
        ]
        .concat();
        assert_eq!(&stop[26..], tail.as_slice());
        let tick = encode(&env(Payload::Tick { t: 0.25 }));
        let tail: Vec<u8> = [0u32.to_le_bytes().as_slice(), &0.25f64.to_le_bytes()].concat();
        assert_eq!(&tick[26..], tail.as_slice());
    }

    #[test]
    fn round_trips_bit_for_bit() {
        let x = vec![1.0 / 3.0, -0.0, 1e-310, f64::MAX];
        for p in [
            Payload::Tick { t: 0.1 },
            Payload::Iterate { x: x.clone() },
            Payload::Report {
                x: x.clone(),
                dropped: vec![(3, 7)],
            },
            Payload::Diverged,
            Payload::Stop {
                ok: false,
                reason: "player 3 died".into(),
            },
            Payload::Reports {
                items: vec![
                    SeatReport::Estimate {
                        player: 4,
                        k: 11,
                        x: x.clone(),
                        dropped: vec![],
                    },
                    SeatReport::Diverged {
                        player: 5,
                        k: 11,
                        s: 0,
                    },
                ],
            },
        ] {
            let e = env(p);
            assert_eq!(decode(&encode(&e), 7, 4).unwrap(), e);
        }
    }

    #[test]
    fn foreign_and_broken_messages_are_refused() {
        let mut e = env(Payload::Tick { t: 1.0 });
        assert_eq!(
            decode(&encode(&e), 8, 4),
            Err(WireError::Run { got: 7, want: 8 })
        );
        e.version = 9;
        assert_eq!(decode(&encode(&e), 7, 4), Err(WireError::Version(9)));
        assert!(matches!(
            decode(b"garbage!", 7, 4),
            Err(WireError::Decode(_))
        ));
        assert!(matches!(
            decode(&vec![0xff; 10_000], 7, 4),
            Err(WireError::TooLarge(..))
        ));
        let mut bytes = encode(&env(Payload::Diverged));
        bytes.push(0);
        assert_eq!(decode(&bytes, 7, 4), Err(WireError::Trailing));
    }

    #[test]
    fn arbitrary_bytes_never_panic() {
        // A deterministic sweep of random byte strings and of every
        // truncation and single-byte corruption of valid messages.
        let valid = encode(&env(Payload::Report {
            x: vec![1.0, 2.0, 3.0, 4.0],
            dropped: vec![(0, 1)],
        }));
        for cut in 0..valid.len() {
            let _ = decode(&valid[..cut], 7, 4);
            for b in [0u8, 1, 0x7f, 0x80, 0xff] {
                let mut v = valid.clone();
                v[cut] = b;
                let _ = decode(&v, 7, 4);
            }
        }
        let mut s = nashtrack_core::seed::SeedStream::new(1, 9, 9);
        for _ in 0..200_000 {
            let len = (s.next_u64() % 96) as usize;
            let bytes: Vec<u8> = (0..len).map(|_| s.next_u64() as u8).collect();
            let _ = decode(&bytes, 7, 4);
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(20_000))]

        /// Arbitrary bytes: an error or a message, never a panic, and a
        /// decoded message re-encodes to the same bytes.
        #[test]
        fn decoding_arbitrary_bytes_never_panics(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..600), len in 0usize..64) {
            if let Ok(e) = decode(&bytes, 7, len) {
                proptest::prop_assert_eq!(encode(&e), bytes);
            }
        }

        /// Valid messages with bytes flipped, cut or appended.
        #[test]
        fn damaged_messages_never_panic(x in proptest::collection::vec(proptest::prelude::any::<f64>(), 0..16), at in 0usize..400, byte in proptest::prelude::any::<u8>(), cut in 0usize..400) {
            let mut b = encode(&env(Payload::Iterate { x }));
            let n = b.len();
            b[at % n] = byte;
            b.truncate(cut.max(1).min(n));
            let _ = decode(&b, 7, 16);
        }
    }
}
