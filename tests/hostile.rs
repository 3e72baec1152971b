//! The property harness for every text a user can give: run files, game
//! files (formulas of any nesting and size, huge exponents, unknown names,
//! bytes that are not UTF-8), trials grids, `--graph`, `--predictor`,
//! `--crash/--restart/--cut` schedules and traces for `plot` and `watch
//! --trace` (`--ids` has its own in `crates/nashtrack/src/args.rs`). Each
//! input is taken or refused with an error that names the field or the
//! place; none panics, and none allocates past [`CAP`] (measured per
//! thread by the allocator below) or runs past proptest's per-case time.
//! The CLI-level corpus of nasty inputs is `tests/nasty/`.
#![allow(unsafe_code)] // a measuring global allocator needs `unsafe impl GlobalAlloc`

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use proptest::prelude::*;

use nashtrack_core::games::file::FileGame;
use nashtrack_core::graph::{Graph, GraphKind};
use nashtrack_core::predictor::PredictorKind;
use nashtrack_core::{formula, RunFile};

/// The most any one input may make its thread hold at once: the
/// derivative budget (`formula::MAX_DERIVATIVE_NODES` nodes) dominates.
const CAP: isize = 256 << 20;

struct Peak;

thread_local! {
    static NOW: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

fn track(delta: isize) {
    let _ = NOW.try_with(|n| {
        let v = n.get() + delta;
        n.set(v);
        let _ = PEAK.try_with(|p| p.set(p.get().max(v)));
    });
}

unsafe impl GlobalAlloc for Peak {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            track(layout.size() as isize);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        track(-(layout.size() as isize));
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new) };
        if !p.is_null() {
            track(new as isize - layout.size() as isize);
        }
        p
    }
}

#[global_allocator]
static GLOBAL: Peak = Peak;

/// Runs `f`, and how much more than at its start this thread held at most.
fn peak_of<R>(f: impl FnOnce() -> R) -> (R, isize) {
    let start = NOW.with(Cell::get);
    PEAK.with(|p| p.set(start));
    let r = f();
    (r, PEAK.with(Cell::get) - start)
}

/// Formula text: token soup, arbitrary text, and the shapes that broke
/// the old converter (deep nesting, long chains, sign runs, big numbers).
fn formula_text() -> impl Strategy<Value = String> {
    let token = prop::sample::select(vec![
        "x0", "x1", "x0_0", "x9", "t", "w", "beta", "1", "0", "1e308", "-1e-320", "nan", "inf",
        "+", "-", "*", "/", "^", "(", ")", ",", " ", "sin(", "cos(", "exp(", "log(", "sqrt(",
        "tanh(", "abs(", "min(", "max(", "foo(", "==", "&&", "\"s\"", "é", "\u{0}", ";", "=",
    ]);
    let nest = prop::sample::select(vec!["sin(", "(", "x0*(", "exp(", "min(x0,", "-", "- "]);
    let op = prop::sample::select(vec!["+", "-", "*", "/", "^"]);
    prop_oneof![
        prop::collection::vec(token, 0..200).prop_map(|v| v.concat()),
        "\\PC{0,300}",
        (nest, 0usize..3000).prop_map(|(w, k)| {
            let close = if w.ends_with('(') || w.ends_with(',') {
                ")"
            } else {
                ""
            };
            format!("{}x0{}", w.repeat(k), close.repeat(k))
        }),
        (
            op,
            0usize..6000,
            prop::sample::select(vec!["x0", "x1", "sin(x0)", "2"])
        )
            .prop_map(|(o, k, term)| format!("x0{}", format!("{o}{term}").repeat(k))),
        (0usize..300).prop_map(|k| format!("0.5*x0^2{}", " * sin(x0 + 1)".repeat(k))),
    ]
}

fn float() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<f64>(),
        prop::sample::select(vec![
            0.0,
            -1.0,
            1e300,
            -1e300,
            1e-300,
            f64::NAN,
            f64::INFINITY
        ]),
        -10.0f64..10.0,
    ]
}

/// A TOML float, including the ones TOML spells as words.
fn toml_float(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{v:?}")
    }
}

fn quoted(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// A game file: sometimes sane, sometimes not, in every field.
fn game_file() -> impl Strategy<Value = String> {
    (
        prop_oneof![
            1usize..4,
            prop::sample::select(vec![0usize, 1000, 1001, 5000])
        ],
        prop_oneof![1usize..3, prop::sample::select(vec![0usize, 64, 65])],
        prop::collection::vec(formula_text(), 0..4),
        prop::option::of((float(), 0usize..20_000)),
        prop::option::of((float(), float())),
        prop::collection::vec(("[a-z_]{1,6}", float()), 0..3),
    )
        .prop_map(|(players, dim, costs, check, init, params)| {
            let mut s = format!("players = {players}\ndim = {dim}\n");
            if !params.is_empty() {
                s.push_str("[params]\n");
                for (k, v) in &params {
                    s.push_str(&format!("{k} = {}\n", toml_float(*v)));
                }
            }
            if let Some((horizon, samples)) = check {
                s.push_str(&format!(
                    "[check]\nhorizon = {}\nsamples = {samples}\n",
                    toml_float(horizon)
                ));
            }
            if let Some((lo, hi)) = init {
                s.push_str(&format!(
                    "[init]\nlow = {}\nhigh = {}\n",
                    toml_float(lo),
                    toml_float(hi)
                ));
            }
            for (i, j) in costs.iter().enumerate() {
                s.push_str(&format!("[[cost]]\nplayer = {i}\nJ = {}\n", quoted(j)));
            }
            s
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn formulas_parse_or_are_refused_and_derivatives_stay_in_budget(text in formula_text()) {
        let var = |n: &str| match n { "t" => Some(formula::TIME), "x0" => Some(0), "x1" => Some(1), _ => None };
        let constant = |n: &str| (n == "w").then_some(0.5);
        let (_, peak) = peak_of(|| {
            if let Ok(e) = formula::parse(&text, &var, &constant) {
                let mut g = formula::Dag::new(formula::MAX_DERIVATIVE_NODES);
                if let Ok(d) = g.insert(&e).and_then(|e| g.diff(e, 0)) {
                    let _ = g.diff(d, 1).and_then(|dd| g.compile(dd));
                }
            }
        });
        prop_assert!(peak < CAP, "{} bytes for a formula of {} bytes", peak, text.len());
    }

    #[test]
    fn game_files_are_taken_or_refused_by_name(text in game_file()) {
        let (r, peak) = peak_of(|| FileGame::parse("g.toml", &text));
        if let Err(e) = r {
            prop_assert!(e.to_string().starts_with("g.toml: "), "{e}");
        }
        prop_assert!(peak < CAP, "{} bytes for a game file of {} bytes", peak, text.len());
    }

    #[test]
    fn run_files_are_taken_or_refused_naming_the_field(
        fields in prop::collection::vec((
            prop::sample::select([nashtrack_core::runfile::FIELDS.as_slice(), nashtrack_core::runfile::POLICY_FIELDS.as_slice()].concat()),
            prop_oneof![
                prop::sample::select(vec!["true", "false", "\"abort\"", "\"continue\"", "0.5", "-1.0", "1e300", "nan"]).prop_map(String::from),
                float().prop_map(toml_float),
                any::<i64>().prop_map(|v| v.to_string()),
                (0i64..400).prop_map(|v| v.to_string()),
                prop::sample::select(vec!["robots", "cournot", "quadratic", "chess", "ring", "edges:0-1,1-2", "edges:0-9999999999", "damped:2", "newton:100000", "/dev/null"]).prop_map(quoted),
                "\\PC{0,20}".prop_map(|s| quoted(&s)),
            ],
        ), 0..6)
    ) {
        let mut text = String::new();
        for (k, v) in &fields {
            // Not too many players to build and validate many times.
            let v = if *k == "players" && v.parse::<i64>().is_ok_and(|n| (300..=10_000).contains(&n)) { "300" } else { v };
            text.push_str(&format!("{k} = {v}\n"));
        }
        let (r, peak) = peak_of(|| -> Result<(), String> {
            let file = RunFile::from_toml(&text).map_err(|e| e.to_string())?;
            let read = |_: &str| Err("no files in this test".to_string());
            let s = file.settings_with(&read).map_err(|e| e.to_string())?;
            s.validate().map(|_| ()).map_err(|e| e.to_string())
        });
        if let Err(e) = r {
            let named = nashtrack_core::fingerprint::fields().any(|f| e.contains(&format!("`{f}`")) || e.contains(&format!("{f} = ")) || e.contains(&format!("`{f}")))
                || e.starts_with("TOML parse error") || e.contains("the run would hold") || e.contains("invalid `");
            prop_assert!(named, "{e}\n{text}");
        }
        prop_assert!(peak < CAP, "{} bytes", peak);
    }

    #[test]
    fn graphs_and_predictors_parse_or_are_refused(text in prop_oneof![
        "\\PC{0,40}",
        "edges:[0-9:,.-]{0,40}",
        "(damped|taylor|newton|dpca|none):[0-9e.-]{0,12}",
    ], n in 2usize..40) {
        if let Ok(kind) = GraphKind::parse(&text) {
            let _ = Graph::new(&kind, n);
        }
        let _ = PredictorKind::parse(&text);
    }

    #[test]
    fn fault_schedules_parse_or_are_refused(
        specs in prop::collection::vec((0usize..3, "[0-9]{0,3}@[0-9]{0,4}(\\.\\.[0-9]{0,4})?|\\PC{0,12}"), 0..6),
        players in 2usize..6,
        ticks in 0u64..2000,
    ) {
        use nashtrack_sim::faults::{Fault, FaultSchedule};
        let mut faults = Vec::new();
        for (kind, text) in &specs {
            let f = match kind {
                0 => Fault::parse_at("crash", text).map(|(player, at)| Fault::Crash { player, at }),
                1 => Fault::parse_at("restart", text).map(|(player, at)| Fault::Restart { player, at }),
                _ => Fault::parse_cut(text),
            };
            match f {
                Ok(f) => faults.push(f),
                Err(e) => prop_assert!(e.to_string().starts_with("invalid `"), "{e}"),
            }
        }
        if let Err(e) = FaultSchedule::new(&faults, players, ticks) {
            prop_assert!(e.to_string().starts_with("invalid fault"), "{e}");
        }
    }

    #[test]
    fn traces_read_or_are_refused_by_line(bytes in prop_oneof![
        prop::collection::vec(any::<u8>(), 0..400),
        prop::collection::vec(prop::sample::select(vec![
            "k,t,tracking_error,consensus_error\n", "0,0,1,1\n", "1,0.1,0.5,nan\n", "x,y\n", ",,,\n",
            "18446744073709551616,0,0,0\n", "1,1e999,0,0\n", "\"", "\r\n", "\u{0}", "\u{ff}",
        ]), 0..40).prop_map(|v| v.concat().into_bytes()),
    ]) {
        let (r, peak) = peak_of(|| nashtrack_sim::trace::read(&bytes[..]));
        if let Err(e) = r {
            let e = e.to_string();
            prop_assert!(e.starts_with("line ") || e.starts_with("io: "), "{e}");
            prop_assert!(!e.contains("Position {"), "{e}");
        }
        prop_assert!(peak < 1 << 20, "{} bytes for a trace of {} bytes", peak, bytes.len());
    }

    #[test]
    fn trials_grids_expand_or_are_refused(
        entries in prop::collection::vec((
            prop::sample::select(vec!["q", "tau", "seeds", "seed", "eps", "alpha", "h", "ticks", "players", "scenario", "grid", "taus", "predictor"]),
            prop_oneof![
                prop::collection::vec(0i64..4, 0..4).prop_map(|v| format!("{v:?}")),
                (0i64..1_000_000).prop_map(|v| v.to_string()),
                Just("[]".to_string()),
                Just("[[1], 2]".to_string()),
                prop::sample::select(vec!["\"robots\"", "\"dpca\"", "nan", "-1e300", "[{ tau = 1 }]"]).prop_map(String::from),
            ],
        ), 0..5)
    ) {
        let mut text = String::from("ticks = 3\n");
        let mut seen = std::collections::BTreeSet::new();
        for (k, v) in &entries {
            if seen.insert(*k) && *k != "ticks" {
                text.push_str(&format!("{k} = {v}\n"));
            }
        }
        let (r, peak) = peak_of(|| nashtrack_report::trials::Grid::parse(&text).map(|g| g.trials.len()));
        if let Err(e) = r {
            let e = e.to_string();
            prop_assert!(e.starts_with("invalid grid file") || e.starts_with("the grid is empty"), "{e}\n{text}");
        }
        prop_assert!(peak < CAP, "{} bytes", peak);
    }
}

/// The formulas that grew without bound when derivatives copied trees:
/// those that parse now differentiate twice and compile, in a few
/// megabytes; those past the depth limit are refused by it.
#[test]
fn the_nastiest_formulas_differentiate_or_are_refused_quickly_in_bounded_memory() {
    let var = |n: &str| (n == "x0").then_some(0);
    let constant = |_: &str| None;
    let mut worst = 0;
    for (what, text, parses) in [
        (
            "500 nested sin",
            format!("{}x0{}", "sin(".repeat(500), ")".repeat(500)),
            true,
        ),
        (
            "200 factors",
            format!("x0{}", " * sin(x0 + 1)".repeat(200)),
            true,
        ),
        ("a 5000-term sum", "+x0".repeat(5000), false),
        (
            "1000 nested products",
            format!("{}1{}", "x0*(".repeat(1000), ")".repeat(1000)),
            false,
        ),
        (
            "900 nested products",
            format!("{}1{}", "x0*(".repeat(900), ")".repeat(900)),
            true,
        ),
        (
            "10^5 minus signs",
            format!("{}x0", "-".repeat(100_000)),
            false,
        ),
        ("998 minus signs", format!("{}x0", "-".repeat(998)), true),
    ] {
        let began = std::time::Instant::now();
        let (outcome, peak) = peak_of(|| {
            let e = formula::parse(&text, &var, &constant).map_err(|e| e.to_string())?;
            let mut g = formula::Dag::new(formula::MAX_DERIVATIVE_NODES);
            g.insert(&e)
                .and_then(|e| g.diff(e, 0))
                .and_then(|d| g.diff(d, 0))
                .and_then(|dd| g.compile(dd))
                .map(|p| p.depth())
                .map_err(|_| "too large".to_string())
        });
        worst = worst.max(peak);
        match outcome {
            Ok(_) => assert!(parses, "{what} was taken"),
            Err(e) => assert!(
                !parses && e.contains("over the limit") || e.contains("deeper than"),
                "{what}: {e}"
            ),
        }
        assert!(peak < CAP, "{what}: {peak} bytes");
        assert!(
            began.elapsed().as_secs() < 10,
            "{what}: {:?}",
            began.elapsed()
        );
    }
    println!("nastiest formulas: at most {worst} bytes");
}
