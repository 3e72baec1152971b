//! A passive observer of a run (`nashtrack watch`): it subscribes to what
//! the coordinator publishes for watchers and to the coordinator's
//! liveliness, and declares nothing the run waits for or reads, so the run
//! does not know it is there.
//!
//! What arrives is decoded, bounded, and handed on as
//! [`nashtrack_core::observe::Observation`]s; checking them is the core's
//! the watcher's view's job (`nashtrack_watch::view::View`) (undecodable bytes arrive as
//! [`Observed::Malformed`], so they are counted too).

use std::future::Future;
use std::sync::Arc;

use nashtrack_core::observe::Observation;
use tracing::debug;
use zenoh::sample::{Sample, SampleKind};

use crate::keys::{Key, Keys};
use crate::wire::{self, Payload, COORDINATOR, MAX_MESSAGE_BYTES};
use crate::zerr;

/// What an observer hands on.
#[derive(Clone, Debug, PartialEq)]
pub enum Observed {
    /// A well-formed message of the run.
    Observation(Observation),
    /// Bytes on the run's keys that are not a message of the coordinator's,
    /// and why.
    Malformed(String),
}

/// What a sample on the run's keys means to an observer.
fn observe(keys: &Keys, run: u64, sample: &Sample) -> Option<Observed> {
    let key = sample.key_expr().as_str();
    let what = keys.classify(key)?;
    if what == Key::AliveCoordinator {
        let alive = sample.kind() == SampleKind::Put;
        return Some(Observed::Observation(Observation::Coordinator(alive)));
    }
    if !matches!(what, Key::Rows | Key::Status | Key::Control) {
        return None;
    }
    let bytes = sample.payload().to_bytes();
    let env = match wire::decode_within(&bytes, run, MAX_MESSAGE_BYTES) {
        Ok(e) => e,
        Err(e) => return Some(Observed::Malformed(e.to_string())),
    };
    if env.sender != COORDINATOR {
        return Some(Observed::Malformed(format!(
            "a message on {key} from sender {}, not the coordinator",
            env.sender
        )));
    }
    let o = match (what, env.payload) {
        (Key::Rows, Payload::Rows { rows }) => Observation::Rows(rows),
        (Key::Status, Payload::Status(s)) => Observation::Status(s),
        (Key::Control, Payload::Stop { ok, reason }) => Observation::Stop { ok, reason },
        (_, p) => {
            return Some(Observed::Malformed(format!(
                "an unexpected payload on {key}: {}",
                match p {
                    Payload::Tick { .. } => "tick",
                    Payload::Iterate { .. } => "iterate",
                    Payload::Report { .. } => "report",
                    Payload::Diverged => "diverged",
                    Payload::Stop { .. } => "stop",
                    Payload::Rejoin { .. } => "rejoin",
                    Payload::Rows { .. } => "rows",
                    Payload::Status(_) => "status",
                    Payload::TickInputs { .. } => "tick with inputs",
                    Payload::Reports { .. } => "reports",
                    Payload::TickTo { .. } => "tick to players",
                }
            )))
        }
    };
    Some(Observed::Observation(o))
}

/// Observes run `run` on `session` until `shutdown`: every row batch,
/// status, stop message and change of the coordinator's liveliness goes to
/// `sink`, from Zenoh's callbacks (keep it short: fold into a view under a
/// lock).
pub async fn run_observer(
    session: &zenoh::Session,
    run: u64,
    sink: Arc<dyn Fn(Observed) + Send + Sync>,
    shutdown: impl Future<Output = ()>,
) -> crate::NetResult<()> {
    let keys = Keys::new(run);
    let callback = || {
        let keys = keys.clone();
        let sink = sink.clone();
        move |s: Sample| match observe(&keys, run, &s) {
            Some(o) => sink(o),
            None => debug!("ignored {}", s.key_expr()),
        }
    };
    let mut subscribers = Vec::new();
    for key in [keys.rows(), keys.status(), keys.control()] {
        subscribers.push(zerr(
            session.declare_subscriber(key).callback(callback()).await,
        )?);
    }
    let _coordinator = zerr(
        session
            .liveliness()
            .declare_subscriber(keys.alive_coordinator_any())
            .history(true)
            .callback(callback())
            .await,
    )?;
    shutdown.await;
    Ok(())
}
