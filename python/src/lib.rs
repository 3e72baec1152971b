//! `nashtrack._native`: the Rust side of the Python package, a thin driver
//! of the same core as the `nashtrack` binary.
//!
//! # Layout
//!
//! - Settings: a Python dict of run-file keys becomes a TOML table, then a
//!   [`RunFile`] (unknown keys and wrong types refused by serde, as in a run
//!   file), laid over an optional run file, read through
//!   [`RunFile::settings_with`] and validated by [`Settings::validate`]: the
//!   command line's path, so its messages. They raise `ValueError`.
//! - [`sim`]: the simulator, its rows as packed `f64`/`i64` bytes (numpy
//!   reads them without a Python object per row) and the `--summary-json`
//!   fields.
//! - [`theory`], [`predictors`], [`trials`], [`validate_game`], [`game_toml`].
//! - [`trials_plan`], [`trial_task`], [`trials_append`]: trials on a Python
//!   executor, one task per run carrying its settings and files' text.
//! - [`run_player`]: one networked player whose own gradient is a Python
//!   callable ([`PyCost`]); everything else is `nashtrack-net`'s player.
//!
//! Long calls release the GIL and take it back every ~50 ms to run Python's
//! signal handlers, so Ctrl-C stops them (`KeyboardInterrupt`).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nashtrack_core::game::{Game, PlayerCost};
use nashtrack_core::outcome::{RunReport, Summary};
use nashtrack_core::{Row, RunFile, RunSpec};
use nashtrack_sim::Simulation;
use pyo3::create_exception;

mod topy;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyBytes, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

// Named `nashtrack.RunError`, where Python code imports it from (a
// traceback prints this name, not the extension module's).
create_exception!(
    nashtrack,
    RunError,
    PyRuntimeError,
    "A run that started and failed: a divergence, a solver failure, a network error, a player's gradient that raised."
);

/// How often a long call takes the GIL back to run signal handlers.
const CHECK_EVERY: Duration = Duration::from_millis(50);

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn run_error(e: impl std::fmt::Display) -> PyErr {
    RunError::new_err(e.to_string())
}

/// A Python value as a TOML value: bool, int, float, str, list/tuple, dict.
fn to_toml(v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        let i: i64 = v
            .extract()
            .map_err(|_| value_error(format!("{v} does not fit a 64-bit integer")))?;
        return Ok(toml::Value::Integer(i));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        return Ok(toml::Value::Table(table(d)?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut a = Vec::new();
        for item in v.try_iter()? {
            a.push(to_toml(&item?)?);
        }
        return Ok(toml::Value::Array(a));
    }
    // numpy scalars and other numbers: as a float or an int if they say so.
    if let Ok(i) = v.call_method0("__index__").and_then(|i| i.extract::<i64>()) {
        return Ok(toml::Value::Integer(i));
    }
    if let Ok(f) = v.call_method0("__float__").and_then(|f| f.extract::<f64>()) {
        return Ok(toml::Value::Float(f));
    }
    Err(value_error(format!(
        "{} cannot be a setting's value (give a bool, int, float, str, list or dict)",
        v.get_type().name()?
    )))
}

/// A dict of str keys as a TOML table; `None` values are left out.
fn table(d: &Bound<'_, PyDict>) -> PyResult<toml::Table> {
    let mut t = toml::Table::new();
    for (k, v) in d.iter() {
        if v.is_none() {
            continue;
        }
        let key: String = k
            .extract()
            .map_err(|_| value_error(format!("setting names are strings, got {k}")))?;
        t.insert(key, to_toml(&v)?);
    }
    Ok(t)
}

/// The settings of `fields` over those of the run file `config`, as
/// `nashtrack sim --config FILE --key value` builds them, over `under`
/// (what a function's own keywords give where neither names it). `game` is
/// a game given as text (`nashtrack.Game`): its label, as
/// `fields["game"]` names it, and its TOML.
fn spec_of(
    config: Option<&str>,
    fields: &Bound<'_, PyDict>,
    game: Option<(String, String)>,
    under: &RunFile,
) -> PyResult<RunSpec> {
    let file = match config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| value_error(format!("cannot read run file {p}: {e}")))?;
            RunFile::from_toml(&text)
                .map_err(|e| value_error(format!("invalid run file {p}: {e}")))?
        }
        None => RunFile::default(),
    };
    let given: RunFile = toml::Value::Table(table(fields)?)
        .try_into()
        .map_err(|e: toml::de::Error| value_error(e.message()))?;
    let read = |p: &str| match &game {
        Some((label, text)) if label == p => Ok(text.clone()),
        _ => std::fs::read_to_string(p).map_err(|e| format!("cannot read it: {e}")),
    };
    let settings = given
        .over(&file.over(under))
        .settings_with(&read)
        .map_err(value_error)?;
    settings.validate().map_err(value_error)
}

fn f64_bytes(v: impl Iterator<Item = f64>) -> Vec<u8> {
    v.flat_map(f64::to_ne_bytes).collect()
}

/// Runs the simulator; returns a dict of `k`, `t`, `tracking_error`,
/// `consensus_error` (native-endian `i64`/`f64` bytes, one per row),
/// `violation` (a constrained game's, else `None`), `summary`,
/// `description`, `players` and `dim`; with `trace_strategies` (as
/// `nashtrack sim --trace-strategies`), also `equilibrium` (`x*(t_k)`) and
/// `strategies` (each player's own block of its report), `N d` per row.
#[pyfunction]
#[pyo3(signature = (config, fields, game=None, trace_strategies=false))]
fn sim<'py>(
    py: Python<'py>,
    config: Option<String>,
    fields: &Bound<'py, PyDict>,
    game: Option<(String, String)>,
    trace_strategies: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let spec = spec_of(config.as_deref(), fields, game, &RunFile::default())?;
    let ticks = spec.settings().ticks;
    let shape = spec.game().shape();
    let (rows, summary) = py.detach(|| {
        let mut sim = Simulation::new(&spec)
            .map_err(run_error)?
            .with_strategies(trace_strategies);
        let mut rows = Vec::with_capacity(ticks.saturating_add(1).min(1 << 20) as usize);
        let mut summary = Summary::new(ticks);
        let mut checked = Instant::now();
        loop {
            match sim.step() {
                // A tick `report_every` leaves out has no row.
                Ok(Some(r)) if !r.written => {}
                Ok(Some(r)) => {
                    summary.add(&r);
                    rows.push(r);
                }
                Ok(None) => break,
                Err(e) => return Err(run_error(e)),
            }
            if checked.elapsed() >= CHECK_EVERY {
                Python::attach(|py| py.check_signals())?;
                checked = Instant::now();
            }
        }
        Ok((rows, summary))
    })?;
    let k: Vec<u8> = rows
        .iter()
        .flat_map(|r| (r.k as i64).to_ne_bytes())
        .collect();
    let column = |f: fn(&Row) -> f64| PyBytes::new(py, &f64_bytes(rows.iter().map(f)));
    let d = PyDict::new(py);
    d.set_item("k", PyBytes::new(py, &k))?;
    d.set_item("t", column(|r| r.t))?;
    d.set_item("tracking_error", column(|r| r.tracking_error))?;
    d.set_item("consensus_error", column(|r| r.consensus_error))?;
    match spec.has_violation() {
        true => d.set_item("violation", column(|r| r.violation.unwrap_or(f64::NAN)))?,
        false => d.set_item("violation", py.None())?,
    }
    // The `--summary-json` of a lossless `nashtrack sim`, from the one type.
    d.set_item(
        "summary",
        topy::to_py(py, &RunReport::new("sim", &summary))?,
    )?;
    // The binary's warning, for the package to raise as a `RuntimeWarning`.
    d.set_item("blew_up", summary.blew_up().map(|b| b.to_string()))?;
    let columns = nashtrack_sim::trace::Columns {
        violation: spec.has_violation(),
        strategies: trace_strategies.then_some(shape),
        inputs: spec.game().input_names(),
    };
    d.set_item("columns", columns.names())?;
    d.set_item("input_names", &columns.inputs)?;
    // Each row's input values, `len(inputs)` per row (the trace's
    // `input_<name>` columns).
    let n_inputs = columns.inputs.len();
    let inputs = rows.iter().flat_map(|r| match r.inputs.as_deref() {
        Some(v) if v.len() == n_inputs => v.to_vec(),
        _ => vec![f64::NAN; n_inputs],
    });
    d.set_item("inputs", PyBytes::new(py, &f64_bytes(inputs)))?;
    d.set_item("description", spec.game().describe())?;
    if trace_strategies {
        // Each row's `strategies`: x*(t_k) (N d entries), then the own blocks.
        let half = shape.len();
        let part = |second: bool| {
            let values = rows.iter().flat_map(|r| {
                let s = r.strategies.as_deref().unwrap_or(&[]);
                let s = if second { s.get(half..) } else { s.get(..half) };
                s.unwrap_or(&[]).to_vec()
            });
            PyBytes::new(py, &f64_bytes(values))
        };
        d.set_item("equilibrium", part(false))?;
        d.set_item("strategies", part(true))?;
    }
    d.set_item("players", shape.players)?;
    d.set_item("dim", shape.dim)?;
    Ok(d)
}

/// Lemma 3 and Theorem 1 for these settings, as a dict (`nashtrack theory`).
#[pyfunction]
#[pyo3(signature = (config, fields, game=None))]
fn theory<'py>(
    py: Python<'py>,
    config: Option<String>,
    fields: &Bound<'py, PyDict>,
    game: Option<(String, String)>,
) -> PyResult<Bound<'py, PyDict>> {
    let spec = spec_of(config.as_deref(), fields, game, &RunFile::default())?;
    let t = py
        .detach(|| nashtrack_core::theory::analyse(&spec))
        .map_err(run_error)?;
    let d = PyDict::new(py);
    d.set_item("game", spec.game().describe())?;
    d.set_item("players", t.players)?;
    d.set_item("constants_exact", t.constants_exact)?;
    d.set_item("mu", t.mu)?;
    d.set_item("theta", t.theta)?;
    d.set_item("lambda_2", t.lambda_2)?;
    d.set_item("lambda_n", t.lambda_n)?;
    d.set_item("alpha_max", t.alpha_max)?;
    d.set_item("alpha", t.alpha)?;
    d.set_item("eps_terms", t.eps_terms.to_vec())?;
    d.set_item("eps", t.eps)?;
    d.set_item(
        "a_matrix",
        t.a_matrix.iter().map(|r| r.to_vec()).collect::<Vec<_>>(),
    )?;
    d.set_item("nu", t.nu)?;
    d.set_item("rho", t.rho)?;
    d.set_item("tau", t.tau)?;
    d.set_item("q", t.q)?;
    d.set_item("q_threshold", t.q_threshold)?;
    d.set_item("c1", t.c1)?;
    d.set_item("c2", t.c2)?;
    d.set_item("h", t.h)?;
    d.set_item("initial_error", t.initial_error)?;
    match t.bound {
        Some(b) => {
            let bd = PyDict::new(py);
            bd.set_item("gamma", b.gamma)?;
            bd.set_item("c1_const", b.c1_const)?;
            bd.set_item("c2_const", b.c2_const)?;
            d.set_item("bound", bd)?;
        }
        None => d.set_item("bound", py.None())?,
    }
    d.set_item("text", t.render())?;
    Ok(d)
}

/// `(name, what it does)` for every predictor `predictor=` accepts.
#[pyfunction]
fn predictors() -> Vec<(String, String)> {
    nashtrack_core::predictor::catalogue()
        .map(|(n, w)| (n, w.to_string()))
        .collect()
}

/// A dict (a game file's tables) as TOML text.
#[pyfunction]
fn game_toml(d: &Bound<'_, PyDict>) -> PyResult<String> {
    toml::to_string(&table(d)?).map_err(value_error)
}

/// Validates a game file's text as `--game` does; returns `(players, dim,
/// description)`.
#[pyfunction]
fn validate_game(label: &str, text: &str) -> PyResult<(usize, usize, String)> {
    let g = nashtrack_core::games::file::FileGame::parse(label, text).map_err(value_error)?;
    let shape = g.shape();
    Ok((shape.players, shape.dim, g.describe()))
}

/// Runs the grid file `config` as `nashtrack trials` does, appending to
/// `out`; calls `progress(done, total)` about every 50 ms. Returns `(ran,
/// skipped)`.
#[pyfunction]
#[pyo3(signature = (config, out, threads=None, progress=None))]
fn trials(
    py: Python<'_>,
    config: String,
    out: String,
    threads: Option<usize>,
    progress: Option<Py<PyAny>>,
) -> PyResult<(usize, usize)> {
    use nashtrack_report::trials::{run_grid, Grid};
    let text = std::fs::read_to_string(&config)
        .map_err(|e| value_error(format!("cannot read grid file {config}: {e}")))?;
    let grid = Grid::parse(&text).map_err(|e| value_error(format!("{config}: {e}")))?;
    let threads = threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let stop = AtomicBool::new(false);
    let (done, total) = (AtomicUsize::new(0), AtomicUsize::new(grid.trials.len()));
    let (outcome, interrupted) = py.detach(|| {
        std::thread::scope(|s| {
            let worker = s.spawn(|| {
                run_grid(
                    &grid,
                    std::path::Path::new(&out),
                    threads,
                    &|d, t| {
                        done.store(d, Ordering::Relaxed);
                        total.store(t, Ordering::Relaxed);
                    },
                    &stop,
                )
            });
            let mut interrupted: Option<PyErr> = None;
            let report = |py: Python<'_>| -> PyResult<()> {
                if let Some(p) = &progress {
                    let (d, t) = (done.load(Ordering::Relaxed), total.load(Ordering::Relaxed));
                    p.call1(py, (d, t))?;
                }
                Ok(())
            };
            while !worker.is_finished() {
                std::thread::sleep(CHECK_EVERY);
                Python::attach(|py| {
                    if let Err(e) = py.check_signals().and_then(|()| report(py)) {
                        stop.store(true, Ordering::Relaxed);
                        interrupted.get_or_insert(e);
                    }
                });
            }
            if interrupted.is_none() {
                let _ = Python::attach(report);
            }
            let outcome = worker
                .join()
                .unwrap_or_else(|p| std::panic::resume_unwind(p));
            (outcome, interrupted)
        })
    });
    let outcome = outcome.map_err(|e| run_error(format!("{config}: {e}")))?;
    if let Some(e) = interrupted {
        return Err(e);
    }
    Ok((outcome.ran, outcome.skipped))
}

/// A task of [`trials_plan`] and its row's settings columns.
type PlannedTask = (String, Vec<String>);

/// The grid file `config`'s runs that `out` does not hold yet, for an
/// executor (`nashtrack.trials(executor=...)`): `out` is opened as
/// `trials` opens it (created with its header, a cut-off last row
/// dropped, anything that is not a trials file refused as it is). Returns
/// `([(task, cells)], skipped)`: each task is the text [`trial_task`]
/// runs, `cells` its row's settings columns.
#[pyfunction]
fn trials_plan(config: String, out: String) -> PyResult<(Vec<PlannedTask>, usize)> {
    use nashtrack_report::trials::{plan, Grid};
    let text = std::fs::read_to_string(&config)
        .map_err(|e| value_error(format!("cannot read grid file {config}: {e}")))?;
    let grid = Grid::parse(&text).map_err(|e| value_error(format!("{config}: {e}")))?;
    let (tasks, skipped) =
        plan(&grid, std::path::Path::new(&out)).map_err(|e| run_error(e.to_string()))?;
    Ok((
        tasks.into_iter().map(|t| (t.text, t.cells)).collect(),
        skipped,
    ))
}

/// Runs one task of [`trials_plan`] (on a worker: it reads no file) and
/// returns its row as a CSV line. Releases the GIL.
#[pyfunction]
fn trial_task(py: Python<'_>, task: String) -> PyResult<String> {
    py.detach(|| nashtrack_report::trials::run_task(&task))
        .map_err(|e| value_error(e.to_string()))
}

/// Appends a row a worker returned for the run whose settings columns are
/// `cells` to `out`, after checking it.
#[pyfunction]
fn trials_append(out: String, cells: Vec<String>, line: String) -> PyResult<()> {
    nashtrack_report::trials::append_row(std::path::Path::new(&out), &cells, &line)
        .map_err(|e| run_error(e.to_string()))
}

/// Player `i`'s own gradient, computed by a Python callable `f(t, x_bytes)
/// -> bytes` (the package's wrapper of the user's `f(t, x)`). A call that
/// raises is recorded in `failed` (where and why, then the traceback) and
/// the gradient is NaN from then on, so the core reports a divergence at
/// once and the supervisor stops.
#[derive(Debug)]
struct PyCost {
    f: Arc<Py<PyAny>>,
    failed: Arc<Mutex<Option<String>>>,
    d: usize,
    /// The run's sampling period, to name the tick of a failed call.
    h: f64,
}

impl PlayerCost for PyCost {
    fn partial_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
        let lock = || self.failed.lock().unwrap_or_else(|e| e.into_inner());
        if lock().is_some() {
            out.fill(f64::NAN);
            return;
        }
        let result = Python::attach(|py| -> Result<(), String> {
            let xb = PyBytes::new(py, &f64_bytes(x.iter().copied()));
            // The exception's type and message first (`ZeroDivisionError:
            // ...`), then its traceback.
            let r = self
                .f
                .call1(py, (t, xb))
                .map_err(|e| format!("{e}\n{}", traceback(py, &e)))?;
            let b: Vec<u8> = r
                .extract(py)
                .map_err(|e| format!("the gradient's wrapper returned no bytes: {e}"))?;
            if b.len() != 8 * self.d {
                return Err(format!(
                    "it returned {} values, expected dim = {}",
                    b.len() / 8,
                    self.d
                ));
            }
            for (o, c) in out.iter_mut().zip(b.chunks_exact(8)) {
                let mut a = [0u8; 8];
                a.copy_from_slice(c);
                *o = f64::from_ne_bytes(a);
            }
            Ok(())
        });
        if let Err(why) = result {
            // The tick whose instant `t` is (or is nearest: a predictor's
            // differences call it a little off its ticks).
            let k = (t / self.h).round();
            *lock() = Some(format!("at tick {k} (t = {t}), so it left the run: {why}"));
            out.fill(f64::NAN);
        }
    }
}

/// A Python exception as Python prints it, traceback included.
fn traceback(py: Python<'_>, e: &PyErr) -> String {
    let formatted = py.import("traceback").and_then(|tb| {
        tb.call_method1(
            "format_exception",
            (e.get_type(py), e.value(py), e.traceback(py)),
        )
    });
    match formatted.and_then(|lines| lines.extract::<Vec<String>>()) {
        Ok(lines) => lines.concat().trim_end().to_string(),
        Err(_) => e.to_string(),
    }
}

/// Runs player `id` over Zenoh with its gradient computed by `gradient`
/// until the run ends; returns `(last_tick, drops)`, the drops the
/// player counted by reason (as the trace's `--summary-json`).
#[pyfunction]
#[pyo3(signature = (config, fields, game, id, gradient, mode=None, connect=Vec::new(), listen=Vec::new(), run_id=0, startup_timeout=None, step_deadline=None, zenoh_config=None))]
#[allow(clippy::too_many_arguments)]
fn run_player(
    py: Python<'_>,
    config: Option<String>,
    fields: &Bound<'_, PyDict>,
    game: Option<(String, String)>,
    id: u32,
    gradient: Py<PyAny>,
    mode: Option<String>,
    connect: Vec<String>,
    listen: Vec<String>,
    run_id: u64,
    startup_timeout: Option<f64>,
    step_deadline: Option<f64>,
    zenoh_config: Option<String>,
) -> PyResult<(Option<u64>, std::collections::BTreeMap<String, u64>)> {
    // The keywords are the run policy's `startup_timeout` and
    // `step_deadline`, where the run file and the settings' keywords do not
    // give them: part of the settings, so the other processes must have
    // the same (their fingerprint refuses this player by name if not).
    // Not given, they are the core's defaults, as every Rust process's.
    let keywords = RunFile {
        startup_timeout,
        step_deadline,
        ..RunFile::default()
    };
    let spec = spec_of(config.as_deref(), fields, game, &keywords)?;
    let opts = nashtrack_net::player::PlayerOptions { run: run_id };
    let zenoh = nashtrack_net::ZenohOptions {
        mode,
        connect,
        listen,
        config_file: zenoh_config.map(Into::into),
        connect_timeout_ms: Some(spec.settings().policy.startup().as_millis() as u64),
        ..nashtrack_net::ZenohOptions::default()
    };
    let me = spec.player_id(id).map_err(value_error)?;
    // Player `me`'s share of the run (no game to ask for another's cost),
    // its own cost the Python gradient.
    let share = spec.for_player(me).map_err(value_error)?;
    let failed = Arc::new(Mutex::new(None));
    let cost = PyCost {
        f: Arc::new(gradient),
        failed: failed.clone(),
        d: share.settings().dim,
        h: share.settings().h,
    };
    let player = share
        .with_own_cost(Box::new(cost))
        .and_then(|s| s.player_spec())
        .map_err(value_error)?;
    let interrupt: Mutex<Option<PyErr>> = Mutex::new(None);
    let result = py.detach(|| {
        // Ends the run when the gradient has failed or Python has a
        // signal to handle: polled by `block_on` on this (Python's main)
        // thread, where Python runs its signal handlers.
        let stop = || async {
            loop {
                tokio::time::sleep(CHECK_EVERY).await;
                if failed.lock().map_or(true, |f| f.is_some()) {
                    return;
                }
                if let Err(e) = Python::attach(|py| py.check_signals()) {
                    *interrupt.lock().unwrap_or_else(|e| e.into_inner()) = Some(e);
                    return;
                }
            }
        };
        // The binary's player process, with Python's stop.
        nashtrack_net::process::host(vec![player], &zenoh, &opts, stop)?
            .pop()
            .ok_or_else(|| anyhow::anyhow!("the host returned no outcome"))
    });
    if let Some(why) = failed.lock().unwrap_or_else(|e| e.into_inner()).take() {
        return Err(run_error(format!("{me}: its Python gradient failed {why}")));
    }
    if let Some(e) = interrupt.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(e);
    }
    let outcome = result.map_err(|e| run_error(format!("{me}: {e:#}")))?;
    let drops = outcome
        .drops
        .iter()
        .map(|(reason, n)| (reason.to_string(), n))
        .collect();
    Ok((outcome.last_tick, drops))
}

/// The Rust side of the `nashtrack` package.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("RunError", m.py().get_type::<RunError>())?;
    // The Zenoh thread layout of a player process, which the package puts
    // in the environment (the Rust libraries never change it).
    m.add("ZENOH_RUNTIME", nashtrack_net::ZENOH_RUNTIME)?;
    m.add_function(wrap_pyfunction!(sim, m)?)?;
    m.add_function(wrap_pyfunction!(theory, m)?)?;
    m.add_function(wrap_pyfunction!(predictors, m)?)?;
    m.add_function(wrap_pyfunction!(game_toml, m)?)?;
    m.add_function(wrap_pyfunction!(validate_game, m)?)?;
    m.add_function(wrap_pyfunction!(trials, m)?)?;
    m.add_function(wrap_pyfunction!(trials_plan, m)?)?;
    m.add_function(wrap_pyfunction!(trial_task, m)?)?;
    m.add_function(wrap_pyfunction!(trials_append, m)?)?;
    m.add_function(wrap_pyfunction!(run_player, m)?)?;
    Ok(())
}
