//! K × H rollouts as plain structure-of-arrays data, separate from the algorithm.
//!
//! Each array is indexed by `k * H + t` (rollout k, horizon step t). Entry t holds the robot
//! action a_R^t applied at step t, the predicted human action a_H^t, and everything *after*
//! the step: s^{t+1}, φ̂^{t+1}, b_y^{t+1}, ẑ^{t+1} and I_int(s^{t+1}). The shared start
//! state s^t is kept once. All arrays are allocated in [`Rollouts::new`] and only
//! overwritten afterwards.

use super::surrogate::{Surrogate, SurrogateState};
use crate::human::features::FeatureTable;
use crate::sim::{Control, JointState};
use std::sync::{Mutex, MutexGuard, PoisonError};

/// K rollouts of H steps.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollouts {
    k: usize,
    h: usize,
    /// The shared start of every rollout.
    pub start: SurrogateState,
    /// Robot actions a_R^t (the sampled sequences), K × H.
    pub actions: Vec<Control>,
    /// Predicted human actions a_H^t, K × H.
    pub human_actions: Vec<Control>,
    /// Physical states s^{t+1}, K × H.
    pub states: Vec<JointState>,
    /// Belief estimates φ̂^{t+1}, K × H.
    pub phi: Vec<f64>,
    /// Yield beliefs b_y^{t+1}, K × H.
    pub b_y: Vec<f64>,
    /// Adapted strategy estimates ẑ^{t+1} (progress, safety), K × H.
    pub z: Vec<[f64; 2]>,
    /// I_int(s^{t+1}), K × H.
    pub interacting: Vec<bool>,
}

impl Rollouts {
    /// Zeroed storage for `k` rollouts of `h` steps.
    pub fn new(k: usize, h: usize) -> Self {
        let n = k * h;
        Self {
            k,
            h,
            start: SurrogateState {
                state: JointState::default(),
                held: Control::default(),
                phi: 0.5,
                z: [0.0; 5],
                b_y: 0.5,
                phi_var: 0.0,
            },
            actions: vec![Control::default(); n],
            human_actions: vec![Control::default(); n],
            states: vec![JointState::default(); n],
            phi: vec![0.0; n],
            b_y: vec![0.0; n],
            z: vec![[0.0; 2]; n],
            interacting: vec![false; n],
        }
    }

    /// Number of rollouts K.
    #[inline]
    pub fn samples(&self) -> usize {
        self.k
    }

    /// Horizon H.
    #[inline]
    pub fn horizon(&self) -> usize {
        self.h
    }

    /// Flat index of rollout `k`, step `t`.
    #[inline]
    pub fn idx(&self, k: usize, t: usize) -> usize {
        k * self.h + t
    }

    /// The action sequence of rollout `k`.
    #[inline]
    pub fn sequence(&self, k: usize) -> &[Control] {
        &self.actions[k * self.h..(k + 1) * self.h]
    }

    /// The action sequence of rollout `k`, to write.
    #[inline]
    pub fn sequence_mut(&mut self, k: usize) -> &mut [Control] {
        &mut self.actions[k * self.h..(k + 1) * self.h]
    }

    /// The state before step `t` of rollout `k` (s^t: the start for t = 0).
    #[inline]
    pub fn before(&self, k: usize, t: usize) -> &JointState {
        if t == 0 {
            &self.start.state
        } else {
            &self.states[self.idx(k, t - 1)]
        }
    }

    /// Rolls every sequence out from `start` through the surrogate (`table`: scratch made for A actions),
    /// [`BLOCK`] rollouts side by side. Unless the predicted human responds to the robot's
    /// committed action (the Stackelberg follower), the first predicted human action depends
    /// on the start alone, so it is computed once and shared by every rollout.
    pub fn run(&mut self, start: &SurrogateState, surrogate: &Surrogate, table: &mut FeatureTable) {
        self.start = *start;
        let first =
            (!surrogate.responds_to_commitment()).then(|| surrogate.human_action(start, start.held, table));
        let h = self.h;
        for k in (0..self.k).step_by(BLOCK) {
            let out = self.slices(k..(k + BLOCK).min(self.k));
            pulp::Arch::new().dispatch(Roll::<BLOCK> {
                horizon: h,
                start,
                surrogate,
                out,
                table,
                first,
            });
        }
    }

    /// [`Rollouts::run`] with the blocks of rollouts shared out over the rayon pool. The result
    /// is the same as the sequential run (each rollout is a deterministic function of its
    /// sequence). Each thread rolls out with its own scratch table of `tables`, so once the
    /// tables fit the pool nothing is allocated.
    pub fn run_parallel(&mut self, start: &SurrogateState, surrogate: &Surrogate, tables: &mut WorkerTables) {
        use rayon::prelude::*;
        self.start = *start;
        let (h, start) = (self.h, self.start);
        let chunk = h * BLOCK;
        tables.fit_pool();
        let first = (!surrogate.responds_to_commitment())
            .then(|| surrogate.human_action(&start, start.held, &mut tables.of_this_thread()));
        let tables = &*tables;
        (
            self.actions.par_chunks_mut(chunk),
            self.human_actions.par_chunks_mut(chunk),
            self.states.par_chunks_mut(chunk),
            self.phi.par_chunks_mut(chunk),
            self.b_y.par_chunks_mut(chunk),
            self.z.par_chunks_mut(chunk),
            self.interacting.par_chunks_mut(chunk),
        )
            .into_par_iter()
            .for_each_init(
                || tables.of_this_thread(),
                |table, (actions, human, states, phi, b_y, z, interacting)| {
                    let out = RolloutSlices {
                        actions,
                        human,
                        states,
                        phi,
                        b_y,
                        z,
                        interacting,
                    };
                    pulp::Arch::new().dispatch(Roll::<BLOCK> {
                        horizon: h,
                        start: &start,
                        surrogate,
                        out,
                        table,
                        first,
                    });
                },
            );
    }

    /// Rolls sequence `k` out from the stored start.
    pub fn run_one(&mut self, k: usize, surrogate: &Surrogate, table: &mut FeatureTable) {
        let (h, start) = (self.h, self.start);
        let out = self.slices(k..k + 1);
        pulp::Arch::new().dispatch(Roll::<1> {
            horizon: h,
            start: &start,
            surrogate,
            out,
            table,
            first: None,
        });
    }

    /// The H entries of every array of the rollouts `ks`.
    fn slices(&mut self, ks: std::ops::Range<usize>) -> RolloutSlices<'_> {
        let r = ks.start * self.h..ks.end * self.h;
        RolloutSlices {
            actions: &mut self.actions[r.clone()],
            human: &mut self.human_actions[r.clone()],
            states: &mut self.states[r.clone()],
            phi: &mut self.phi[r.clone()],
            b_y: &mut self.b_y[r.clone()],
            z: &mut self.z[r.clone()],
            interacting: &mut self.interacting[r],
        }
    }
}

/// One scratch feature table per thread of the rayon pool, and one for a caller outside it:
/// the tables of [`Rollouts::run_parallel`]. A thread takes its own table for the run of
/// rollouts that rayon gives it and returns it at the end of the run; a thread runs one run at a
/// time and a run calls nothing of rayon, so a table's lock is never contended.
#[derive(Debug)]
pub struct WorkerTables {
    n_actions: usize,
    /// Table i belongs to the pool's thread i, the last one to callers outside the pool.
    tables: Vec<Mutex<FeatureTable>>,
}

impl WorkerTables {
    /// No tables yet (they are made for the pool of the first run); each will be made for
    /// `n_actions` grid actions.
    pub fn new(n_actions: usize) -> Self {
        Self {
            n_actions,
            tables: Vec::new(),
        }
    }

    /// One table per thread of the current rayon pool and one for outside callers (made the
    /// first time, and again only for a larger pool).
    fn fit_pool(&mut self) {
        let wanted = rayon::current_num_threads() + 1;
        if self.tables.len() < wanted {
            let n_actions = self.n_actions;
            self.tables
                .resize_with(wanted, || Mutex::new(FeatureTable::new(n_actions)));
        }
    }

    /// The calling thread's table (after [`WorkerTables::fit_pool`] in the same pool).
    fn of_this_thread(&self) -> MutexGuard<'_, FeatureTable> {
        let outside = self.tables.len() - 1;
        let i = rayon::current_thread_index()
            .filter(|&i| i < outside)
            .unwrap_or(outside);
        self.tables[i].lock().unwrap_or_else(PoisonError::into_inner)
    }
}

impl Clone for WorkerTables {
    /// Fresh tables (scratch holds nothing worth copying).
    fn clone(&self) -> Self {
        Self::new(self.n_actions)
    }
}

/// Rollouts advanced side by side by [`Rollouts::run`]: the preparation of their robot and
/// human actions, both cars' physics (and the robot cars the humans respond to) and the yield
/// targets of this many rollouts run in loops over them (two AVX2 vectors of f64); the feature
/// tables and the policies over them run one rollout at a time.
pub const BLOCK: usize = 8;

/// The H entries of every array of n consecutive rollouts (rollout-major).
struct RolloutSlices<'a> {
    actions: &'a mut [Control],
    human: &'a mut [Control],
    states: &'a mut [JointState],
    phi: &'a mut [f64],
    b_y: &'a mut [f64],
    z: &'a mut [[f64; 2]],
    interacting: &'a mut [bool],
}

/// Up to L rollouts to run side by side under `pulp`'s dispatch, so the surrogate's loops
/// (inlined into it) are compiled for the widest instruction set the CPU offers: `out.actions`
/// rolled out from `start`, filling the rest of `out`; `first` is the surrogate's human action
/// at `start` when already known; `table` is scratch made for A actions.
struct Roll<'a, 'o, const L: usize> {
    horizon: usize,
    start: &'a SurrogateState,
    surrogate: &'a Surrogate,
    out: RolloutSlices<'o>,
    table: &'a mut FeatureTable,
    first: Option<Control>,
}

impl<const L: usize> pulp::WithSimd for Roll<'_, '_, L> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Self {
            horizon,
            start,
            surrogate,
            out,
            table,
            first,
        } = self;
        roll::<L>(horizon, start, surrogate, out, table, first);
    }
}

/// The body of [`Roll`]: the n ≤ L rollouts of `out` (`h` steps each), step by step in lockstep. Lanes n.. repeat rollout n − 1 and are not stored.
#[inline(always)]
fn roll<const L: usize>(
    h: usize,
    start: &SurrogateState,
    surrogate: &Surrogate,
    out: RolloutSlices<'_>,
    table: &mut FeatureTable,
    first: Option<Control>,
) {
    let n = out.actions.len() / h.max(1);
    if n == 0 {
        return;
    }
    let mut s = [*start; L];
    // Each robot action is prepared once: for its own step, then as the action the human
    // sees at the next one.
    let mut held = [surrogate.world().robot.prepare(start.held); L];
    for t in 0..h {
        let a_r = surrogate.robot_actions(&crate::lanes::from_fn(|i| out.actions[i.min(n - 1) * h + t]));
        // Every rollout's human car starts step 0 from the start, and step 1 too when the
        // first human action is shared.
        let shared_human = t == 0 || (t == 1 && first.is_some());
        let human: [Control; L] = match first {
            Some(human) if t == 0 => [human; L],
            _ => surrogate.human_actions(&s, &held, &a_r, n, table, shared_human),
        };
        let steps = surrogate.step_with_humans(&s, &a_r, &human);
        for (i, step) in steps.iter().enumerate().take(n) {
            let j = i * h + t;
            // Store the clipped action actually applied.
            out.actions[j] = step.next.held;
            out.human[j] = step.human;
            out.states[j] = step.next.state;
            out.phi[j] = step.next.phi;
            out.b_y[j] = step.next.b_y;
            out.z[j] = [step.next.z[0], step.next.z[1]];
            out.interacting[j] = step.interacting;
        }
        s = crate::lanes::map(&steps, |step| step.next);
        held = crate::lanes::map(&a_r, |a| a.prepared);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::Posterior;
    use crate::plan::HumanPredictor;
    use crate::Config;
    use rand::{Rng, SeedableRng};

    #[test]
    fn parallel_rollouts_equal_sequential_ones() {
        let cfg = Config::default();
        let surrogate = Surrogate::new(
            &cfg.world,
            &cfg.human,
            &cfg.filter,
            &cfg.planner,
            HumanPredictor::ExpectedBoltzmann { eta: cfg.human.eta },
        );
        let posterior = Posterior {
            phi: 0.4,
            z: [0.6, 0.75, 1.0, 1.0, 0.1],
            b_y: 0.6,
            phi_var: 0.0,
        };
        let start = surrogate.start(&surrogate.world().reset(), Control::default(), &posterior);
        let (k, h) = (64, 5);
        let mut seq = Rollouts::new(k, h);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for a in seq.actions.iter_mut() {
            *a = Control::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5));
        }
        let mut par = seq.clone();
        let n_actions = surrogate.features().n_actions();
        seq.run(&start, &surrogate, &mut FeatureTable::new(n_actions));
        par.run_parallel(&start, &surrogate, &mut WorkerTables::new(n_actions));
        assert_eq!(seq, par);
    }
}
