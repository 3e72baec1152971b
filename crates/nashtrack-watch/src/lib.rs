//! The watcher's web view of a run: one self-contained page (HTML, CSS
//! and JS compiled into the binary; no CDN), a live stream of updates
//! (server-sent events) and `GET /state`.
//!
//! The view itself is [`view::View`], a pure state machine fed by whoever
//! drives it (a Zenoh observer, or a trace replayed) with what the
//! coordinator publishes (`nashtrack_core::observe`); the rest of this
//! crate only serves it. Each page's stream is built from the view every
//! [`PERIOD`] with what that page has not yet been sent, so a page that
//! reads slowly gets fewer, larger updates and one that is closed costs
//! nothing: neither can slow the view's driver, let alone the run.
//!
//! ```text
//!   GET /         the page
//!   GET /state    the latest state, JSON (k, t, errors, players, phase)
//!   GET /events   text/event-stream: one JSON `Update` per event
//! ```

#![warn(missing_docs)]

pub mod view;

use std::convert::Infallible;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::view::{Cursor, Observation, Refused, View};
use axum::extract::State as Extract;
use axum::http::{header, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use futures_util::stream::{self, Stream};

/// The page, served at `/`.
pub const PAGE: &str = include_str!("page.html");

/// How often a page is sent an update (runs of at most [`MANY`] players).
pub const PERIOD: Duration = Duration::from_millis(100);

/// Above this many players, pages are updated every `5 PERIOD`.
pub const MANY: usize = 200;

/// The view and the clock it runs on, shared by the driver and the pages.
#[derive(Debug)]
pub struct Watched {
    view: Mutex<View>,
    epoch: Instant,
}

impl Watched {
    /// A view of `source` (e.g. `run 0000000000000001`), opened now.
    pub fn new(source: impl Into<String>) -> Arc<Watched> {
        Arc::new(Watched {
            view: Mutex::new(View::new(source, Duration::ZERO)),
            epoch: Instant::now(),
        })
    }

    /// The clock reading the view is given.
    pub fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    /// Folds an observation into the view.
    pub fn handle(&self, o: Observation) -> Result<(), Refused> {
        let now = self.now();
        match self.view.lock() {
            Ok(mut v) => v.handle(o, now),
            Err(_) => Err(Refused::Invalid("the view's lock is poisoned")),
        }
    }

    /// Counts bytes that were not a message of the run.
    pub fn malformed(&self) {
        if let Ok(mut v) = self.view.lock() {
            v.count_refused();
        }
    }

    /// Runs `f` on the view.
    pub fn with<T>(&self, f: impl FnOnce(&View, Duration) -> T) -> Option<T> {
        let now = self.now();
        self.view.lock().ok().map(|v| f(&v, now))
    }
}

async fn page() -> impl IntoResponse {
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        PAGE,
    )
}

async fn state(Extract(w): Extract<Arc<Watched>>) -> Response {
    match w.with(|v, now| serde_json::to_string(&v.state(now))) {
        Some(Ok(json)) => (
            [
                (header::CONTENT_TYPE, "application/json"),
                (header::CACHE_CONTROL, "no-store"),
            ],
            json,
        )
            .into_response(),
        _ => (StatusCode::INTERNAL_SERVER_ERROR, "the view is unavailable").into_response(),
    }
}

/// One page's stream: an update every period (every fifth above [`MANY`]
/// players) with what it has not seen.
fn updates(w: Arc<Watched>) -> impl Stream<Item = Result<Event, Infallible>> {
    let mut tick = tokio::time::interval(PERIOD);
    // A page that reads slowly skips beats rather than queueing them.
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    stream::unfold(
        (w, Cursor::default(), tick, 0u64),
        |(w, mut cursor, mut tick, mut beat)| async move {
            loop {
                tick.tick().await;
                beat += 1;
                let many = w.with(|v, _| v.players() > MANY).unwrap_or(false);
                if !many || beat % 5 == 1 {
                    break;
                }
            }
            let json = w
                .with(|v, now| serde_json::to_string(&v.update(&mut cursor, now)))
                .and_then(Result::ok)
                .unwrap_or_else(|| "{}".into());
            Some((Ok(Event::default().data(json)), (w, cursor, tick, beat)))
        },
    )
}

async fn events(
    Extract(w): Extract<Arc<Watched>>,
) -> Sse<impl Stream<Item = Result<Event, Infallible>>> {
    Sse::new(updates(w)).keep_alive(KeepAlive::default())
}

/// The routes: `/`, `/state`, `/events`.
pub fn router(w: Arc<Watched>) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/index.html", get(page))
        .route("/state", get(state))
        .route("/events", get(events))
        .with_state(w)
}

/// Serves `w` on `listener` until `shutdown`.
pub async fn serve(
    listener: tokio::net::TcpListener,
    w: Arc<Watched>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    axum::serve(listener, router(w))
        .with_graceful_shutdown(shutdown)
        .await?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use futures_util::StreamExt;
    use nashtrack_core::observe::RunStatus;

    /// The view tests' status, for a short run not yet started.
    fn status(players: u32) -> RunStatus {
        RunStatus {
            ticks: 100,
            h: 0.1,
            steps: 1,
            settings: String::new(),
            ready: 0,
            started: false,
            ..crate::view::tests::status(players)
        }
    }

    /// A page keeps getting updates, every period for a small run and
    /// every fifth period above `MANY` players (it once got one and then
    /// none: the beat was counted only when an update went out).
    #[tokio::test]
    async fn a_page_keeps_getting_updates_for_small_and_large_runs() {
        for (players, period) in [(5, PERIOD), (MANY as u32 + 1, PERIOD * 5)] {
            let w = Watched::new("run 1");
            w.handle(Observation::Status(status(players))).unwrap();
            let mut s = Box::pin(updates(w));
            let _first: Event = s.next().await.unwrap().unwrap();
            let start = tokio::time::Instant::now();
            for _ in 0..3 {
                let _update: Event = tokio::time::timeout(period * 3, s.next())
                    .await
                    .expect("no update came")
                    .unwrap()
                    .unwrap();
            }
            let took = start.elapsed();
            assert!(took >= period * 3 - PERIOD / 2, "{players}: {took:?}");
        }
    }
}
