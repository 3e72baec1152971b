//! `nashtrack watch`: a passive observer of a live run (or a trace
//! replayed) behind the web view of `nashtrack-watch`.

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use nashtrack_net::observer::{run_observer, Observed};
use nashtrack_net::process::runtime;
use nashtrack_watch::view::{Observation, Phase, Snapshot};
use nashtrack_watch::Watched;

use crate::args::NetArgs;

pub fn watch(
    net: &NetArgs,
    startup_timeout: f64,
    http: &str,
    trace: Option<&Path>,
    speed: f64,
) -> anyhow::Result<()> {
    if trace.is_some() && !(speed.is_finite() && speed > 0.0) {
        bail!(
            "invalid `speed`: must be a positive number of run seconds per second, got {}",
            nashtrack_core::settings::shown(speed)
        );
    }
    let startup = crate::args::seconds("startup-timeout", startup_timeout)?;
    let rows = match trace {
        Some(p) => {
            let rows = crate::read_trace(p)?;
            if rows.is_empty() {
                bail!("invalid trace {}: it has no rows", p.display());
            }
            if let Some(why) = unreplayable(&rows) {
                bail!("invalid trace {}: {why}", p.display());
            }
            Some(rows)
        }
        None => None,
    };
    let source = match trace {
        Some(p) => format!("trace {}", p.display()),
        None => format!("run {}", crate::args::show_run_id(net.run_id)),
    };
    runtime()?.block_on(async {
        let listener = tokio::net::TcpListener::bind(http)
            .await
            .with_context(|| format!("cannot serve the page on {http}"))?;
        let addr = listener.local_addr()?;
        let w = Watched::new(source.clone());
        // The handlers are in place before the page is announced, and one
        // signal stops everything: the server, a replay, the observer.
        let stopped = stop_on_signals()?;
        println!("watching {source} at http://{addr}/ (Ctrl-C to stop)");
        let server = tokio::spawn(nashtrack_watch::serve(listener, w.clone(), stopped()));
        let narrate = tokio::spawn(narrate(w.clone(), source));
        match rows {
            // A replay stops on Ctrl-C or SIGTERM like everything else
            // (the page server below has its own handler, which would
            // otherwise swallow the signal until the replay's end).
            Some(rows) => {
                tokio::select! {
                    () = replay(&w, rows, speed) => {}
                    () = stopped() => {
                        narrate.abort();
                        server.abort();
                        return Ok(());
                    }
                }
            }
            None => observe(net, startup, &w, stopped()).await?,
        }
        server.await??;
        narrate.abort();
        Ok(())
    })
}

/// Says on the terminal what the page shows of the run's course: that it
/// cannot be reached, that it started, how it ended.
async fn narrate(w: Arc<Watched>, source: String) {
    let mut said_unreached = false;
    let mut said_running = false;
    loop {
        tokio::time::sleep(Duration::from_millis(250)).await;
        let Some((phase, unreached)) = w.with(|v, now| (v.phase().clone(), v.unreached(now)))
        else {
            return;
        };
        if unreached && !said_unreached {
            said_unreached = true;
            tracing::warn!(
                "nothing of {source} seen after {} s: is the run id right, and does --connect reach its router or its coordinator?",
                nashtrack_watch::view::REACH_TIMEOUT.as_secs()
            );
        }
        match phase {
            Phase::Running if !said_running => {
                said_running = true;
                println!("{source} is running");
            }
            Phase::Ended { ok, reason } => {
                println!(
                    "{source} {}: {reason}; the page keeps showing it (Ctrl-C to stop)",
                    if ok { "ended" } else { "failed" }
                );
                return;
            }
            Phase::CoordinatorGone => {
                println!("{source}: the coordinator went away without a stop message");
                return;
            }
            _ => {}
        }
    }
}

/// Installs the SIGINT and SIGTERM handlers now, and gives futures that
/// end once either has arrived.
fn stop_on_signals(
) -> anyhow::Result<impl Fn() -> std::pin::Pin<Box<dyn std::future::Future<Output = ()> + Send>>> {
    use tokio::signal::unix::{signal, SignalKind};
    let mut int = signal(SignalKind::interrupt()).context("cannot handle SIGINT")?;
    let mut term = signal(SignalKind::terminate()).context("cannot handle SIGTERM")?;
    let (tx, rx) = tokio::sync::watch::channel(false);
    tokio::spawn(async move {
        tokio::select! {
            _ = int.recv() => {}
            _ = term.recv() => {}
        }
        let _ = tx.send(true);
    });
    Ok(move || {
        let mut rx = rx.clone();
        Box::pin(async move {
            let _ = rx.wait_for(|stop| *stop).await;
        }) as std::pin::Pin<Box<dyn std::future::Future<Output = ()> + Send>>
    })
}

async fn observe(
    net: &NetArgs,
    startup: Duration,
    w: &Arc<Watched>,
    stopped: impl std::future::Future<Output = ()>,
) -> anyhow::Result<()> {
    // The watcher opens no port of its own unless told to: it connects.
    let opts = nashtrack_net::ZenohOptions {
        listen: net.listen.clone(),
        ..net.zenoh(0, startup)
    };
    let session = nashtrack_net::open(&opts).await.with_context(|| {
        format!(
            "the watcher cannot reach run {} through {:?}",
            crate::args::show_run_id(net.run_id),
            net.connect
        )
    })?;
    let sink = {
        let w = w.clone();
        Arc::new(move |o: Observed| match o {
            Observed::Observation(o) => {
                if let Err(e) = w.handle(o) {
                    tracing::debug!("refused an observation: {e}");
                }
            }
            Observed::Malformed(why) => {
                tracing::debug!("refused bytes on the run's keys: {why}");
                w.malformed();
            }
        })
    };
    let result = run_observer(&session, net.run_id, sink, stopped).await;
    let _ = session.close().await;
    Ok(result?)
}

/// Why a replay, which plays each row at its `t`, could not play these
/// rows: a `t` that is not a finite number (NaN would never come due), or
/// one before the row above's. `None` when every row can be played.
fn unreplayable(rows: &[nashtrack_core::Row]) -> Option<String> {
    let mut before = f64::NEG_INFINITY;
    for (i, r) in rows.iter().enumerate() {
        // Row i is on line i + 2, under the header.
        if !r.t.is_finite() {
            return Some(format!(
                "line {} (k = {}): t = {} is not a finite time: a replay plays each row at its t",
                i + 2,
                r.k,
                r.t
            ));
        }
        if r.t < before {
            return Some(format!(
                "line {} (k = {}): t = {} comes before the row above's ({before}): a replay plays the rows in time order",
                i + 2,
                r.k,
                r.t
            ));
        }
        before = r.t;
    }
    None
}

/// Feeds a trace's rows to the view at `speed` run seconds per second.
async fn replay(w: &Watched, rows: Vec<nashtrack_core::Row>, speed: f64) {
    let began = Instant::now();
    let t0 = rows[0].t;
    let total = rows.len();
    let mut rows = rows.into_iter().peekable();
    let mut tick = tokio::time::interval(Duration::from_millis(20));
    while rows.peek().is_some() {
        tick.tick().await;
        let upto = t0 + began.elapsed().as_secs_f64() * speed;
        let mut batch = Vec::new();
        while let Some(r) = rows.next_if(|r| r.t <= upto) {
            batch.push(Snapshot {
                k: r.k,
                t: r.t,
                tracking_error: r.tracking_error,
                consensus_error: r.consensus_error,
                degraded: false,
                lost: Vec::new(),
                own: Vec::new(),
                target: Vec::new(),
                sets: Vec::new(),
                inputs: Vec::new(),
                aggregate: None,
            });
        }
        if !batch.is_empty() {
            if let Err(e) = w.handle(Observation::Rows(batch)) {
                tracing::warn!("the trace has a row the view refuses: {e}");
            }
        }
    }
    let _ = w.handle(Observation::Stop {
        ok: true,
        reason: format!("end of the trace ({total} rows)"),
    });
}

#[cfg(test)]
mod tests {
    use super::unreplayable;
    use nashtrack_core::Row;

    fn row(k: u64, t: f64) -> Row {
        Row {
            k,
            t,
            tracking_error: 1.0,
            consensus_error: 1.0,
            violation: None,
            strategies: None,
            inputs: None,
            equilibrium_norm: None,
            written: true,
        }
    }

    proptest::proptest! {
        /// Rows of any times, from every bit pattern: refused, naming the
        /// line, exactly when some `t` is not finite or goes back; a
        /// replay of the others reaches every row in turn.
        #[test]
        fn any_times_are_replayable_or_refused_by_line(
            bits in proptest::collection::vec(proptest::num::u64::ANY, 1..8),
            sorted in proptest::bool::ANY,
        ) {
            let mut ts: Vec<f64> = bits.into_iter().map(f64::from_bits).collect();
            if sorted {
                ts.retain(|t| t.is_finite());
                ts.sort_by(f64::total_cmp);
            }
            let rows: Vec<Row> = ts.iter().enumerate().map(|(k, &t)| row(k as u64, t)).collect();
            let bad = ts.iter().position(|t| !t.is_finite())
                .into_iter()
                .chain((1..ts.len()).find(|&i| ts[i] < ts[i - 1]))
                .min();
            match (unreplayable(&rows), bad) {
                (None, None) => {}
                (Some(why), Some(i)) => proptest::prop_assert!(why.starts_with(&format!("line {} ", i + 2)), "{}", why),
                (got, want) => proptest::prop_assert!(false, "{:?} for a bad row at {:?}: {:?}", got, want, ts),
            }
        }
    }
}
