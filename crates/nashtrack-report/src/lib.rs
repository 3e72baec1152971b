//! Figures and the reproduction report of nashtrack.
//!
//! # Layout
//!
//! - [`figures`]: plotters drawing, generic over the backend, each figure
//!   written as SVG and PNG (text in PNGs uses the bundled DejaVu Sans).
//! - [`reproduce`]: runs the paper's Section 5 at the printed settings and
//!   at settings where the theory holds, sweeps h and tau, and writes the
//!   figures, `report.md`, `report.html` and the claims table; also
//!   [`reproduce::plot_traces`] for `nashtrack plot`.
//! - [`trials`]: grids of settings times seeds on every core, a tidy CSV,
//!   resumable, and a summary with 95 % intervals (`nashtrack trials`).
//!
//! This crate drives the simulator only; it never touches the network.

#![warn(missing_docs)]

pub mod figures;
pub mod reproduce;
pub mod trials;
