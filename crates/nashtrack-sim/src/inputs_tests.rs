//! Games with inputs in the simulator (docs/inputs.md): a recording is
//! what the costs and the referee read at each tick, to the bit.

use nashtrack_core::{Row, RunFile, RunSpec};

use crate::run_rows;

const TARGETS: &str = include_str!("../../../examples/games/robots-targets.toml");
const RECORDING: &str = include_str!("../../../examples/inputs/robots-targets.csv");
const RUN: &str = "eps = 0.05\ntau = 10\nq = 20\nticks = 400\n";

/// The robots with their target from inputs, read from `recording` if any.
fn spec(recording: Option<&str>, run: &str) -> RunSpec {
    let inputs = match recording {
        Some(_) => "inputs = \"r.csv\"\n",
        None => "",
    };
    RunFile::from_toml(&format!("game = \"g.toml\"\n{inputs}{run}"))
        .unwrap()
        .settings_with(&|p| match p {
            "g.toml" => Ok(TARGETS.to_string()),
            _ => Ok(recording.unwrap_or_default().to_string()),
        })
        .unwrap()
        .validate()
        .unwrap()
}

use crate::row_bits as bits;

#[test]
fn a_recording_of_the_default_at_every_tick_gives_the_default_s_rows_to_the_bit() {
    let plain = run_rows(&spec(None, RUN)).unwrap();
    // The defaults at t_k = k h, as the program computes t_k, printed in
    // their shortest exact form: a row's own instant gives its value.
    let h = 0.1;
    let mut csv = String::from("t,bx,by\n");
    for k in 0..=400u64 {
        let t = k as f64 * h;
        let bx = 10.0 + 2.5 * (t / 20.0).cos();
        let by = 10.0 + 2.5 * (t / 10.0).sin();
        csv.push_str(&format!("{t:?},{bx:?},{by:?}\n"));
    }
    let recorded = run_rows(&spec(Some(&csv), RUN)).unwrap();
    assert_eq!(bits(&recorded), bits(&plain));
    // The rows carry the values used.
    let last = recorded.last().unwrap().inputs.clone().unwrap();
    let t = 400.0 * h;
    assert_eq!(
        last.to_vec(),
        vec![10.0 + 2.5 * (t / 20.0).cos(), 10.0 + 2.5 * (t / 10.0).sin()]
    );
}

#[test]
fn a_noisy_recording_moves_the_equilibrium_and_the_players_follow() {
    let run = RUN.replace("ticks = 400", "ticks = 1200");
    let plain = run_rows(&spec(None, &run)).unwrap();
    let noisy = run_rows(&spec(Some(RECORDING), &run)).unwrap();
    assert_ne!(bits(&noisy), bits(&plain));
    let tail = |rows: &[Row]| {
        let t = &rows[rows.len() / 2..];
        t.iter().map(|r| r.tracking_error).sum::<f64>() / t.len() as f64
    };
    let (a, b) = (tail(&plain), tail(&noisy));
    // The players track the recorded target: the error stays at the
    // noise's scale (0.2 per coordinate, moved by the players' steps),
    // far below the initial error.
    assert!(b < 0.05 * noisy[0].tracking_error, "{b}");
    assert!(b > a, "noise costs something: {a} vs {b}");
    // Input values are the recording's, interpolated: at t = 0.5 (tick 5)
    // the second row exactly.
    let row5 = noisy[5].inputs.clone().unwrap();
    assert_eq!(row5.to_vec(), vec![12.103715, 10.095514]);
}
