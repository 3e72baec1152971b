//! Many runs at once: a grid of settings times a list of seeds, run on
//! every core, one tidy CSV row per (setting, seed), resumable, and a
//! summary with a mean and a 95 % interval per setting.
//!
//! A grid file is a run file ([`RunFile`]) in which any value may be a
//! list; the lists expand into their Cartesian product, in the run file's
//! field order with the last field varying fastest, and `seeds = [..]`
//! (innermost) lists the seeds. `seed` may be given instead, as a number or
//! a list.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use nashtrack_core::outcome::{Summary, TrialStatus};
use nashtrack_core::{Coordinator, Row, RunFile, Settings};
use nashtrack_sim::Simulation;

use crate::figures::{self, Lines, Panel, Series};

/// Why a grid could not be read or run.
#[derive(Debug, thiserror::Error)]
pub enum TrialsError {
    /// The file is not TOML.
    #[error("invalid grid file: {0}")]
    Toml(String),
    /// A point of the grid is not valid settings.
    #[error("invalid grid file: point {index} ({point}): {why}")]
    Point {
        /// Its number in the grid.
        index: usize,
        /// Its settings.
        point: String,
        /// What is wrong with them.
        why: String,
    },
    /// A list without values.
    #[error("the grid is empty (a list has no values)")]
    Empty,
    #[error("{path}: {why}")]
    /// The output cannot be read or written.
    Output {
        /// The file.
        path: String,
        /// What went wrong.
        why: String,
    },
    /// Shard files that do not make one whole grid.
    #[error("{0}")]
    Merge(String),
    /// The summary's figure could not be drawn.
    #[error(transparent)]
    Draw(#[from] figures::DrawError),
}

/// One point of the grid, validated.
#[derive(Clone, Debug)]
pub struct Trial {
    /// The point's settings, seed included.
    pub settings: Settings,
}

/// The most trials one grid file may hold.
pub const MAX_TRIALS: usize = 1_000_000;

/// The settings columns of the CSV, in order: every run-file field (the
/// game file by its path, empty for a scenario).
pub const SETTING_COLUMNS: &[&str] = &nashtrack_core::runfile::FIELDS;

/// The measured columns of the CSV, after the settings.
pub const RESULT_COLUMNS: &[&str] = &[
    "exchanges_per_tick",
    "initial_tracking",
    "initial_consensus",
    "tail_mean_tracking",
    "tail_max_tracking",
    "final_tracking",
    "final_consensus",
    "wall_s",
    "status",
];

mod grid;
mod merge;
mod runner;
mod shard;
mod summary;
mod task;

pub use grid::Grid;
pub use merge::{check_outputs, merge, rows_text, write_merged, Merged};
pub use runner::{
    parallel, read_rows, run_grid, run_many, run_trial, run_trial_until, setting_cells, Outcome,
    TrialRow,
};
pub use shard::{
    grid_fingerprint, in_grid_order, read_shard_rows, run_shard, Shard, ShardRow, PROGRAM,
    SHARD_COLUMNS,
};
pub use summary::{best_over, summarise, t_975, write_summary, Estimate, Group};
pub use task::{append_row, plan, run_task, task_of, task_settings, Task};
