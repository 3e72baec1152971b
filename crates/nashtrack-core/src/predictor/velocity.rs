//! The model-based predictor: the equilibrium's velocity, tracked by the
//! players together over prediction rounds (`newton`, `taylor`).

use super::{History, Predictor, PredictorSetup, Received, RoundInput};
use crate::graph::Graph;
use crate::ids::PlayerId;

/// The equilibrium's velocity, tracked by the players together.
///
/// Along `x*(t)`, `F^t(x*(t)) = 0`, so its velocity `v = dx*/dt` solves
/// `J v = -d/dt F` with `J` the pseudo-gradient's Jacobian. Player `i`
/// knows its own rows of both: `J_i = d grad_i J_i / dx` and
/// `d/dt grad_i J_i` ([`crate::game::PlayerCost::jacobian_row`],
/// [`crate::game::PlayerCost::gradient_rate`]), evaluated at its own estimate
/// `x^i_{k-1}`. Each player keeps an estimate `v^i` of the whole velocity.
/// Its own block it computes from its own rows, given the others' blocks;
/// every other block `j` it takes from the neighbour nearest to player `j`
/// in the graph (player `j` itself when it is a neighbour), so the
/// velocities travel one hop per round and no player needs another's cost:
///
/// ```text
/// v^i_j <- v^m_j  (m: the neighbour nearest to j)        for j != i (the exchange)
/// r_i    = J_i(x^i_{k-1}) v^i + d/dt grad_i J_i(x^i_{k-1})   (own rows' residual)
/// v^i_i <- v^i_i - P_i r_i
/// x_{k|k-1} = x^i_{k-1} + h v^i
/// ```
///
/// `v` is kept from tick to tick (it moves slowly), so with one round per
/// tick a block `D` hops away is `D - 1` ticks old. The prediction moves
/// every block, the other players' too, with the equilibrium's velocity, so
/// the lag a correction step leaves (`O(h)` without a model, and what
/// DPCA's difference of lagging iterates estimates late) is gone up to the
/// velocity's own change. This is the prediction step of Simonetto,
/// Mokhtari, Koppel, Leus and Ribeiro (IEEE TSP 2016, `x_{k+1|k} = x_k - h
/// (grad_xx f)^{-1} grad_tx f`), with the inverse replaced by a
/// warm-started block iteration, since no player knows the whole Jacobian.
///
/// `newton` takes `P_i = J_ii^{-1}` (a block-Jacobi step: exact for the own
/// rows in one round; it converges when each player's own block dominates
/// its coupling, `|J_ii^{-1} J_{i,-i}| < 1`, and diverges when it does not).
/// `taylor` takes `P_i = eps I`, the correction's own step (no solve; it
/// converges when `eps` is small against `J`, more slowly).
///
/// With no rounds (`newton:0`) the other blocks come from the player's own
/// iterates instead, `(x_{k-1} - x_{k-1-q}) / (q h)` as in eq. `yuce`, and
/// only the own block from the model.
#[derive(Clone, Debug)]
pub struct VelocityTracker {
    h: f64,
    q: usize,
    rounds: u32,
    /// `None`: `P_i = J_ii^{-1}`; `Some(eps)`: `P_i = eps I`.
    step: Option<f64>,
    dim: usize,
    /// For every player `j`, the neighbour whose copy of block `j` is
    /// taken (`None` for the own block).
    source: Vec<Option<PlayerId>>,
    /// `v^i` (`N * d` entries).
    v: Vec<f64>,
    /// `v^i` as the previous tick's prediction used it, if there was one.
    v_prev: Vec<f64>,
    has_prev: bool,
    /// Per player `j`: how far back, in ticks, block `j` of `v^i` reaches
    /// after the rounds, plus one half (see [`VelocityTracker::predict`]).
    lead: Vec<f64>,
    /// Scratch: own Jacobian rows (`d x N d`), rate and residual (`d`), `J_ii` (`d x d`).
    jac: Vec<f64>,
    rate: Vec<f64>,
    resid: Vec<f64>,
    own: Vec<f64>,
}

impl VelocityTracker {
    /// `P_i = eps I` (the correction's step), `rounds` exchanges per tick.
    pub fn taylor(setup: &PredictorSetup<'_>, rounds: u32) -> Self {
        Self::build(setup, Some(setup.eps), rounds)
    }

    /// `P_i = J_ii^{-1}`, `rounds` exchanges per tick.
    pub fn newton(setup: &PredictorSetup<'_>, rounds: u32) -> Self {
        Self::build(setup, None, rounds)
    }

    fn build(setup: &PredictorSetup<'_>, step: Option<f64>, rounds: u32) -> Self {
        let (n, d) = (setup.shape.len(), setup.shape.dim);
        VelocityTracker {
            h: setup.h,
            q: setup.q.max(1),
            rounds,
            step,
            dim: d,
            source: relay_sources(setup.graph, setup.id),
            lead: relay_ages(setup.graph, setup.id, rounds)
                .into_iter()
                .map(|a| a as f64 + 0.5)
                .collect(),
            v: vec![0.0; n],
            v_prev: vec![0.0; n],
            has_prev: false,
            jac: vec![0.0; d * n],
            rate: vec![0.0; d],
            resid: vec![0.0; d],
            own: vec![0.0; d * d],
        }
    }

    /// The velocity estimate `v^i`.
    pub fn velocity(&self) -> &[f64] {
        &self.v
    }

    /// Moves the own block of `v` towards the solution of the own rows of
    /// `J v = -d/dt F`, the other blocks held.
    fn own_step(&mut self, input: &RoundInput<'_>) {
        let (n, d) = (self.v.len(), self.dim);
        input.cost.jacobian_row(input.t, input.x, &mut self.jac);
        input.cost.gradient_rate(input.t, input.x, &mut self.rate);
        for r in 0..d {
            let row = &self.jac[r * n..(r + 1) * n];
            let jv: f64 = row.iter().zip(&self.v).map(|(a, b)| a * b).sum();
            self.resid[r] = jv + self.rate[r];
        }
        match self.step {
            Some(eps) => {
                for (v, r) in self.v[input.block.clone()].iter_mut().zip(&self.resid) {
                    *v -= eps * r;
                }
            }
            None => {
                for r in 0..d {
                    for c in 0..d {
                        self.own[r * d + c] = self.jac[r * n + input.block.start + c];
                    }
                }
                // A singular own block gives non-finite values, which stop
                // the player as diverged.
                solve_in_place(&mut self.own, &mut self.resid, d);
                for (v, r) in self.v[input.block.clone()].iter_mut().zip(&self.resid) {
                    *v -= r;
                }
            }
        }
    }
}

/// Hop distances from `from` to every player.
fn hops(graph: &Graph, from: PlayerId) -> Vec<u32> {
    let mut dist = vec![u32::MAX; graph.len()];
    let mut queue = std::collections::VecDeque::from([from]);
    dist[from.index()] = 0;
    while let Some(a) = queue.pop_front() {
        for &(b, _) in graph.neighbours(a) {
            if dist[b.index()] == u32::MAX {
                dist[b.index()] = dist[a.index()] + 1;
                queue.push_back(b);
            }
        }
    }
    dist
}

/// How many ticks old each block of `v^i` is after a tick's `rounds`
/// relay rounds: a block `D` hops away left its owner `D - 1` rounds
/// before the last one, so it is fresh when `D <= rounds` and
/// `ceil(D / rounds) - 1` ticks old otherwise. With no rounds the other
/// blocks do not come from the owners: their age is not counted (0).
fn relay_ages(graph: &Graph, me: PlayerId, rounds: u32) -> Vec<u32> {
    if rounds == 0 {
        return vec![0; graph.len()];
    }
    hops(graph, me)
        .into_iter()
        .map(|d| d.div_ceil(rounds).saturating_sub(1))
        .collect()
}

/// For every player `j`, the neighbour of `me` nearest to `j` in hops
/// (lowest id on ties; `j` itself when it is a neighbour), `None` for `me`.
fn relay_sources(graph: &Graph, me: PlayerId) -> Vec<Option<PlayerId>> {
    let n = graph.len();
    let near: Vec<(PlayerId, Vec<u32>)> = graph
        .neighbours(me)
        .iter()
        .map(|&(m, _)| (m, hops(graph, m)))
        .collect();
    (0..n)
        .map(|j| {
            if j == me.index() {
                return None;
            }
            near.iter()
                .min_by_key(|(m, d)| (d[j], m.0))
                .map(|(m, _)| *m)
        })
        .collect()
}

impl Predictor for VelocityTracker {
    /// `q + 1` iterates without rounds (the other blocks' velocity comes
    /// from them), the latest only with rounds.
    fn memory(&self) -> usize {
        match self.rounds {
            0 => self.q + 1,
            _ => 1,
        }
    }

    fn rounds(&self) -> u32 {
        self.rounds
    }

    fn shared(&self) -> &[f64] {
        &self.v
    }

    /// With no rounds, seeds the other blocks from the iterates; then takes
    /// one own-block step.
    fn begin(&mut self, input: &RoundInput<'_>, history: &History) {
        self.v_prev.copy_from_slice(&self.v);
        if self.rounds == 0 {
            if let (Some(now), Some(old)) = (history.get(0), history.get(self.q)) {
                let qh = self.q as f64 * self.h;
                for ((v, a), b) in self.v.iter_mut().zip(now).zip(old) {
                    *v = (a - b) / qh;
                }
            }
        }
        self.own_step(input);
    }

    fn round(&mut self, input: &RoundInput<'_>, received: &Received<'_>) {
        let d = self.dim;
        for (j, src) in self.source.iter().enumerate() {
            let Some(m) = src else { continue };
            if let Some(y) = received.get(*m) {
                self.v[j * d..(j + 1) * d].copy_from_slice(&y[j * d..(j + 1) * d]);
            }
        }
        self.own_step(input);
    }

    /// `x_{k|k-1} = x_{k-1} + h w` where `w_j` extrapolates block `j`'s
    /// velocity to the middle of the tick (the second-order
    /// Adams–Bashforth step, exact for a constant acceleration),
    /// `w_j = v_j + (age_j + 1/2) (v_j - v_j^prev)` with `age_j` the ticks
    /// block `j` is behind. Blocks seeded from the iterates (no rounds) use `w_j = v_j`:
    /// differencing them again feeds the correction's errors back.
    fn predict(&self, history: &History, out: &mut [f64]) {
        let Some(now) = history.get(0) else { return };
        let d = self.dim;
        for (j, lead) in self.lead.iter().enumerate() {
            let modelled = self.rounds > 0 || self.source[j].is_none();
            let c = if self.has_prev && modelled {
                *lead
            } else {
                0.0
            };
            for r in j * d..(j + 1) * d {
                let w = self.v[r] + c * (self.v[r] - self.v_prev[r]);
                out[r] = now[r] + self.h * w;
            }
        }
    }

    fn finish(&mut self) {
        self.has_prev = true;
    }

    fn reset(&mut self) {
        self.v.fill(0.0);
        self.has_prev = false;
    }
}

/// Solves `a y = b` (`a` is `d x d`, row-major) by Gaussian elimination
/// with partial pivoting, leaving `y` in `b`. `a` is destroyed. A zero
/// pivot divides by zero, so a singular block gives non-finite values.
fn solve_in_place(a: &mut [f64], b: &mut [f64], d: usize) {
    for c in 0..d {
        let p = (c..d)
            .max_by(|&i, &j| a[i * d + c].abs().total_cmp(&a[j * d + c].abs()))
            .unwrap_or(c);
        if p != c {
            for k in 0..d {
                a.swap(c * d + k, p * d + k);
            }
            b.swap(c, p);
        }
        for r in c + 1..d {
            let f = a[r * d + c] / a[c * d + c];
            for k in c..d {
                a[r * d + k] -= f * a[c * d + k];
            }
            b[r] -= f * b[c];
        }
    }
    for c in (0..d).rev() {
        let mut acc = b[c];
        for k in c + 1..d {
            acc -= a[c * d + k] * b[k];
        }
        b[c] = acc / a[c * d + c];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::PlayerCost;
    use crate::ids::Shape;

    /// Two scalar players on one edge with `grad_i J_i = a_i x_i + b_i
    /// x_j - c_i(t)`, `c_i(t) = w_i t`: `J v = -dF/dt` is `a_i v_i + b_i v_j
    /// = w_i`.
    #[derive(Debug)]
    struct Linear {
        i: usize,
        a: f64,
        b: f64,
        w: f64,
    }

    impl PlayerCost for Linear {
        fn partial_gradient(&self, t: f64, x: &[f64], out: &mut [f64]) {
            out[0] = self.a * x[self.i] + self.b * x[1 - self.i] - self.w * t;
        }
        fn gradient_rate(&self, _t: f64, _x: &[f64], out: &mut [f64]) {
            out[0] = -self.w;
        }
        fn jacobian_row(&self, _t: f64, _x: &[f64], out: &mut [f64]) {
            out[self.i] = self.a;
            out[1 - self.i] = self.b;
        }
    }

    fn pair() -> (Graph, [Linear; 2]) {
        let g = Graph::new(&crate::graph::GraphKind::Path, 2).unwrap();
        let costs = [
            Linear {
                i: 0,
                a: 2.0,
                b: 0.5,
                w: 1.0,
            },
            Linear {
                i: 1,
                a: 4.0,
                b: -1.0,
                w: 2.0,
            },
        ];
        (g, costs)
    }

    fn setup(g: &Graph, id: u32) -> PredictorSetup<'_> {
        PredictorSetup {
            shape: Shape { players: 2, dim: 1 },
            id: PlayerId(id),
            graph: g,
            q: 1,
            h: 0.1,
            eps: 0.25,
        }
    }

    #[test]
    fn newton_solves_its_own_row_and_relays_the_neighbours_block() {
        let (g, costs) = pair();
        let mut p = VelocityTracker::newton(&setup(&g, 0), 1);
        let x = [0.3, -0.2];
        let input = RoundInput {
            cost: &costs[0],
            block: 0..1,
            t: 0.0,
            x: &x,
        };
        let mut h = History::new(2, p.memory());
        h.push(&x);
        // Begin: v = 0, own row 2 v_0 + 0.5 v_1 = 1 gives v_0 = 1/2.
        p.begin(&input, &h);
        assert_eq!(p.velocity(), &[0.5, 0.0]);
        // Player 1 sends v^1 = [9, 0.75]: block 1 is taken, block 0 is ours,
        // then v_0 = (1 - 0.5 * 0.75) / 2.
        let v1 = [9.0, 0.75];
        p.round(&input, &Received::fake(PlayerId(1), &v1));
        assert_eq!(p.velocity(), &[(1.0 - 0.5 * 0.75) / 2.0, 0.75]);
        // First prediction: no previous tick, so x + h v.
        let mut out = [0.0; 2];
        p.predict(&h, &mut out);
        let v = p.velocity().to_vec();
        assert_eq!(out, [0.3 + 0.1 * v[0], -0.2 + 0.1 * v[1]]);
        p.finish();
        // Next tick: the same velocity again, so w = v (no change to lead).
        p.begin(&input, &h);
        p.round(&input, &Received::fake(PlayerId(1), &v1));
        p.predict(&h, &mut out);
        assert_eq!(out, [0.3 + 0.1 * v[0], -0.2 + 0.1 * v[1]]);
    }

    #[test]
    fn taylor_moves_its_own_block_by_eps_times_the_residual() {
        let (g, costs) = pair();
        let mut p = VelocityTracker::taylor(&setup(&g, 1), 1);
        let x = [0.0, 0.0];
        let input = RoundInput {
            cost: &costs[1],
            block: 1..2,
            t: 0.0,
            x: &x,
        };
        let mut h = History::new(2, p.memory());
        h.push(&x);
        p.begin(&input, &h);
        // Residual of row 1 at v = 0: -1 * 0 + 4 * 0 - 2 = -2 (rate is -w).
        assert_eq!(p.velocity(), &[0.0, 0.25 * 2.0]);
    }

    #[test]
    fn the_velocity_is_the_equilibrium_s_once_the_rounds_settle() {
        // Exact solution of [2 0.5; -1 4] v = [1; 2].
        let (g, costs) = pair();
        let det = 2.0 * 4.0 + 0.5;
        let exact = [(4.0 - 0.5 * 2.0) / det, (2.0 * 2.0 + 1.0) / det];
        let mut p: Vec<VelocityTracker> = (0..2)
            .map(|i| VelocityTracker::newton(&setup(&g, i), 1))
            .collect();
        let x = [0.0, 0.0];
        let h = {
            let mut h = History::new(2, 1);
            h.push(&x);
            h
        };
        for _ in 0..40 {
            let sent: Vec<Vec<f64>> = p.iter().map(|p| p.shared().to_vec()).collect();
            for (i, pi) in p.iter_mut().enumerate() {
                let input = RoundInput {
                    cost: &costs[i],
                    block: i..i + 1,
                    t: 0.0,
                    x: &x,
                };
                pi.begin(&input, &h);
                pi.round(
                    &input,
                    &Received::fake(PlayerId(1 - i as u32), &sent[1 - i]),
                );
            }
        }
        for pi in &p {
            for (v, e) in pi.velocity().iter().zip(&exact) {
                assert!((v - e).abs() < 1e-12, "{v} vs {e}");
            }
        }
    }

    #[test]
    fn relayed_blocks_come_from_the_nearest_neighbour_and_age_by_hops() {
        let g = Graph::new(&crate::graph::GraphKind::Ring, 5).unwrap();
        // Player 0 on a ring of five: neighbours 1 and 4; 2 via 1, 3 via 4.
        let s = relay_sources(&g, PlayerId(0));
        let ids: Vec<Option<u32>> = s.iter().map(|m| m.map(|m| m.0)).collect();
        assert_eq!(ids, vec![None, Some(1), Some(1), Some(4), Some(4)]);
        assert_eq!(relay_ages(&g, PlayerId(0), 1), vec![0, 0, 1, 1, 0]);
        assert_eq!(relay_ages(&g, PlayerId(0), 2), vec![0, 0, 0, 0, 0]);
    }

    #[test]
    fn the_block_solve_pivots() {
        let mut a = [0.0, 2.0, 3.0, 1.0];
        let mut b = [4.0, 5.0];
        solve_in_place(&mut a, &mut b, 2);
        // [0 2; 3 1] y = [4; 5]: y = [1, 2].
        assert!((b[0] - 1.0).abs() < 1e-15 && (b[1] - 2.0).abs() < 1e-15);
    }
}
