//! What the coordinator publishes for watchers: batches of snapshots and
//! the run's status, from the supervisor, never from the data path.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

use super::{CoordinatorOptions, Driver};
use crate::keys::Keys;
use crate::wire::{self, Envelope, Payload, COORDINATOR, VERSION};
use crate::zerr;
use tracing::debug;

/// What the coordinator publishes for watchers (docs/protocol.md): the
/// snapshots of completed ticks, in batches, and the run's status every
/// [`STATUS_EVERY`]. Both go out with `CongestionControl::Drop` and a low
/// priority from the supervisor, never from the data path, so a slow or
/// absent watcher cannot hold up a tick.
pub(super) struct Watch {
    rows: Publisher<'static>,
    status: Publisher<'static>,
    run: u64,
    last_status: Mutex<Option<Instant>>,
}

/// How often the status goes out.
const STATUS_EVERY: Duration = Duration::from_millis(500);

/// Largest batch of snapshots in one message, in bytes (estimated).
const BATCH_BYTES: usize = 1 << 20;

impl Watch {
    pub(super) async fn declare(
        session: &zenoh::Session,
        keys: &Keys,
        opts: &CoordinatorOptions,
    ) -> crate::NetResult<Watch> {
        let declare = |key: String| {
            session
                .declare_publisher(key)
                .congestion_control(CongestionControl::Drop)
                .priority(zenoh::qos::Priority::DataLow)
        };
        Ok(Watch {
            rows: zerr(declare(keys.rows()).await)?,
            status: zerr(declare(keys.status()).await)?,
            run: opts.run,
            last_status: Mutex::new(None),
        })
    }

    fn envelope(&self, payload: Payload) -> Vec<u8> {
        wire::encode(&Envelope {
            version: VERSION,
            run: self.run,
            sender: COORDINATOR,
            k: 0,
            s: 0,
            payload,
        })
    }

    /// Publishes the snapshots `d` holds, and the status when it is due
    /// or the run is over. A failed put is a watcher's loss, not the run's:
    /// it is only logged. Whether anyone watches is asked of Zenoh here:
    /// without a watcher the data path takes no snapshot.
    pub(super) fn publish(&self, d: &mut Driver) {
        let matching = |p: &Publisher<'static>| {
            p.matching_status()
                .wait()
                .map(|m| m.matching())
                .unwrap_or(false)
        };
        let was = d.watched;
        d.watched = matching(&self.rows);
        d.session.set_snapshots(d.watched);
        if !d.watched {
            d.snapshots.clear();
        }
        // A watcher has just come: it gets tick 0 first, unless tick 0 is
        // in what follows anyway.
        if d.watched && !was && d.snapshots.first().is_none_or(|s| s.k != 0) {
            if let Some(first) = d.first.clone() {
                self.put(&self.rows, Payload::Rows { rows: vec![first] });
            }
        }
        let mut batch = Vec::new();
        let mut bytes = 0;
        for s in d.snapshots.drain(..) {
            bytes += 64 + 8 * (s.lost.len() + s.own.len() + s.target.len());
            batch.push(s);
            if bytes >= BATCH_BYTES {
                self.put(
                    &self.rows,
                    Payload::Rows {
                        rows: std::mem::take(&mut batch),
                    },
                );
                bytes = 0;
            }
        }
        if !batch.is_empty() {
            self.put(&self.rows, Payload::Rows { rows: batch });
        }
        let Ok(mut last) = self.last_status.lock() else {
            return;
        };
        if last.is_some_and(|t| t.elapsed() < STATUS_EVERY) && !d.session.is_over() {
            return;
        }
        *last = Some(Instant::now());
        if !matching(&self.status) {
            return;
        }
        let status = d.session.status();
        self.put(&self.status, Payload::Status(status));
    }

    fn put(&self, publisher: &Publisher<'static>, payload: Payload) {
        if let Err(e) = publisher.put(self.envelope(payload)).wait() {
            debug!("could not publish for watchers: {e}");
        }
    }
}
