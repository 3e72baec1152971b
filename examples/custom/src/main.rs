//! A game and a predictor of your own, outside nashtrack's crates.
//!
//! The game: three firms on a ring choose outputs `x_i`; each pays a
//! softplus production cost, earns a price that falls with the total, and
//! follows a demand that swings in time:
//!
//! ```text
//! J_i^t(x) = 0.5 (x_i - a_i(t))^2 + 0.2 x_i x_{i+1} + 0.3 ln(1 + e^{x_i})
//! a_i(t)  = 2 sin(0.3 t + 2 i)
//! ```
//!
//! The predictor ("smoothed"): the mean of the last three steps of the
//! iterates, `x_k + (x_k - x_{k-3}) / 3`, with no exchange.
//!
//! Run it:
//!
//! ```text
//! custom-game sim                        # the simulator
//! custom-game launch --base-port 24000   # coordinator and 3 players as processes over Zenoh
//! ```
//!
//! `launch` starts this same binary as `coordinator` and `player --id I`,
//! every process in peer mode on 127.0.0.1, then checks that the networked
//! trace equals the simulator's bit for bit.

use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context};
use nashtrack_core::game::{Game, MonotonicityConstants, PlayerCost};
use nashtrack_core::predictor::{History, Predictor, PredictorSetup};
use nashtrack_core::settings::CustomPredictor;
use nashtrack_core::{PlayerId, Row, RunSpec, Settings, Shape};
use nashtrack_net::coordinator::CoordinatorOptions;
use nashtrack_net::player::PlayerOptions;
use nashtrack_net::ZenohOptions;

const PLAYERS: usize = 3;

/// Player `i`'s own cost: its index, and nothing of the others' costs.
#[derive(Debug)]
struct Firm {
    i: usize,
}

impl Firm {
    fn target(&self, t: f64) -> f64 {
        2.0 * (0.3 * t + 2.0 * self.i as f64).sin()
    }
}

impl PlayerCost for Firm {
    fn partial_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
        let (xi, next) = (x[self.i], x[(self.i + 1) % PLAYERS]);
        let softplus_slope = 1.0 / (1.0 + (-xi).exp());
        out[0] = xi - self.target(t) + 0.2 * next + 0.3 * softplus_slope;
    }
}

/// The whole game, as the referee sees it.
#[derive(Debug)]
struct Market;

impl Game for Market {
    fn shape(&self) -> Shape {
        Shape {
            players: PLAYERS,
            dim: 1,
        }
    }

    fn cost(&self, i: PlayerId) -> Box<dyn PlayerCost> {
        Box::new(Firm { i: i.index() })
    }

    fn pseudo_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            Firm { i }.partial_gradient(t, x, std::slice::from_mut(o));
        }
    }

    /// `mu >= 1 - 0.1` (the symmetric part of the coupling is 0.1 per
    /// neighbour and the softplus only adds), `theta_i <= 1.075`,
    /// `theta_{-i} = 0.2`.
    fn constants(&self) -> MonotonicityConstants {
        MonotonicityConstants {
            mu: 0.8,
            theta_own: vec![1.075; PLAYERS],
            theta_others: vec![0.2; PLAYERS],
        }
    }

    fn initial_estimate(&self, i: PlayerId, _seed: u64) -> Vec<f64> {
        (0..PLAYERS)
            .map(|j| (i.index() + j) as f64 * 0.5 - 1.0)
            .collect()
    }

    fn describe(&self) -> String {
        "custom market: 3 firms, softplus costs, demand 2 sin(0.3 t + 2 i)".into()
    }
}

/// The predictor of your own: `x_k + (x_k - x_{k-3}) / 3` once three ticks
/// are held, `x_k` before.
#[derive(Debug)]
struct Smoothed;

impl Predictor for Smoothed {
    fn memory(&self) -> usize {
        4
    }

    fn predict(&self, history: &History, out: &mut [f64]) {
        let Some(now) = history.get(0) else { return };
        match history.get(3) {
            Some(old) => {
                for ((o, a), b) in out.iter_mut().zip(now).zip(old) {
                    *o = a + (a - b) / 3.0;
                }
            }
            None => out.copy_from_slice(now),
        }
    }
}

/// The run: the game and predictor above, the rest from nashtrack's settings.
fn spec() -> anyhow::Result<RunSpec> {
    let mut s = Settings::paper();
    s.eps = 0.2;
    s.alpha = 0.1;
    s.tau = 3;
    s.ticks = 400;
    let spec = s.validate_with(Arc::new(Market))?;
    Ok(spec.with_predictor(CustomPredictor {
        name: "smoothed".into(),
        rounds: 0,
        build: Arc::new(|_: &PredictorSetup<'_>| Box::new(Smoothed) as Box<dyn Predictor>),
    }))
}

/// Every row of a run, in order.
fn sim_rows(spec: &RunSpec) -> anyhow::Result<Vec<Row>> {
    Ok(nashtrack_sim::run_rows(spec)?)
}

fn endpoint(base: u16, i: u16) -> String {
    format!("tcp/127.0.0.1:{}", base + i)
}

/// Peer mode as `nashtrack launch` sets it up: the coordinator listens on
/// `base`, player `i` on `base + 1 + i` and connects to the coordinator
/// and its lower-numbered neighbours.
fn zenoh(spec: &RunSpec, role: Option<u32>, base: u16) -> ZenohOptions {
    let timeout = Duration::from_secs(60);
    match role {
        None => ZenohOptions::peer(&endpoint(base, 0), &[], timeout),
        Some(i) => {
            let mut connect = vec![endpoint(base, 0)];
            for &(j, _) in spec.graph().neighbours(PlayerId(i)) {
                if j.0 < i {
                    connect.push(endpoint(base, 1 + j.0 as u16));
                }
            }
            ZenohOptions::peer(&endpoint(base, 1 + i as u16), &connect, timeout)
        }
    }
}

fn arg<T: std::str::FromStr>(args: &[String], name: &str) -> anyhow::Result<T> {
    let at = args
        .iter()
        .position(|a| a == name)
        .with_context(|| format!("missing {name}"))?;
    let v = args
        .get(at + 1)
        .with_context(|| format!("{name} needs a value"))?;
    v.parse()
        .ok()
        .with_context(|| format!("invalid {name}: {v}"))
}

const RUN: u64 = 0xc057;

fn main() -> anyhow::Result<()> {
    // Zenoh's thread layout of a nashtrack process, set before any thread
    // starts (the library never changes the environment).
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        std::env::set_var("ZENOH_RUNTIME", nashtrack_net::ZENOH_RUNTIME);
    }
    let args: Vec<String> = std::env::args().skip(1).collect();
    let spec = spec()?;
    match args.first().map(String::as_str) {
        Some("sim") => {
            let rows = sim_rows(&spec)?;
            let tail = &rows[rows.len() / 2..];
            let mean = tail.iter().map(|r| r.tracking_error).sum::<f64>() / tail.len() as f64;
            println!("{}", spec.game().describe());
            println!("predictor {}, {} ticks, tail tracking error {mean:.6e}", spec.predictor_name(), rows.len() - 1);
        }
        Some("player") => {
            let id: u32 = arg(&args, "--id")?;
            let base: u16 = arg(&args, "--base-port")?;
            nashtrack_net::process::player(&spec, PlayerId(id), &zenoh(&spec, Some(id), base), &PlayerOptions::new(RUN))?;
        }
        Some("coordinator") => {
            let base: u16 = arg(&args, "--base-port")?;
            let mut rows = Vec::new();
            let outcome = nashtrack_net::process::coordinator(&spec, &zenoh(&spec, None, base), &CoordinatorOptions::new(RUN), &mut |r: &Row| rows.push(r.clone()))?;
            if let Some(f) = outcome.failure {
                bail!("the run failed: {f}");
            }
            let same = rows.len() == sim_rows(&spec)?.len()
                && rows.iter().zip(sim_rows(&spec)?).all(|(a, b)| {
                    a.tracking_error.to_bits() == b.tracking_error.to_bits()
                        && a.consensus_error.to_bits() == b.consensus_error.to_bits()
                });
            println!("networked rows {}, equal to sim bit for bit: {same}", rows.len());
            if !same {
                bail!("the networked trace differs from the simulator's");
            }
        }
        Some("launch") => {
            let base: u16 = arg(&args, "--base-port")?;
            let me = std::env::current_exe()?;
            let base_arg = base.to_string();
            let mut players = Vec::new();
            for i in 0..PLAYERS {
                players.push(
                    std::process::Command::new(&me)
                        .args(["player", "--id", &i.to_string(), "--base-port", &base_arg])
                        .spawn()?,
                );
            }
            let status = std::process::Command::new(&me)
                .args(["coordinator", "--base-port", &base_arg])
                .status()?;
            for mut p in players {
                p.wait()?;
            }
            if !status.success() {
                bail!("the coordinator failed");
            }
        }
        _ => bail!("usage: custom-game sim | launch --base-port P | player --id I --base-port P | coordinator --base-port P"),
    }
    Ok(())
}
