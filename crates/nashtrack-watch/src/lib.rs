//! The watcher's web view of a run: one self-contained page (HTML, CSS
//! and JS compiled into the binary; no CDN), a live stream of updates
//! (server-sent events) and `GET /state`.
//!
//! The view itself is the core's [`nashtrack_core::observe::View`], fed by
//! whoever drives it (a Zenoh observer, or a trace replayed); this crate
//! only serves it. Each page's stream is built from the view every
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

use std::convert::Infallible;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::extract::State as Extract;
use axum::http::{header, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use futures_util::stream::{self, Stream};
use nashtrack_core::observe::{Cursor, Observation, Refused, View};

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
        let now = self.now();
        if let Ok(mut v) = self.view.lock() {
            v.count_refused(now);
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

/// One page's stream: an update every period with what it has not seen.
fn updates(w: Arc<Watched>) -> impl Stream<Item = Result<Event, Infallible>> {
    let mut tick = tokio::time::interval(PERIOD);
    // A page that reads slowly skips beats rather than queueing them.
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    stream::unfold(
        (w, Cursor::default(), tick, 0u64),
        |(w, mut cursor, mut tick, beat)| async move {
            loop {
                tick.tick().await;
                let many = w
                    .with(|v, _| v.state(Duration::ZERO).players.len() > MANY)
                    .unwrap_or(false);
                if many && beat % 5 != 0 {
                    continue;
                }
                break;
            }
            let json = w
                .with(|v, now| serde_json::to_string(&v.update(&mut cursor, now)))
                .and_then(Result::ok)
                .unwrap_or_else(|| "{}".into());
            Some((Ok(Event::default().data(json)), (w, cursor, tick, beat + 1)))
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
