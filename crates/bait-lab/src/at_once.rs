//! Test support: runs that start at the same moment, to race each other.

/// `run(arg)` for every one of `args`, each on a thread of its own, all released at once by a
/// barrier; the results in the order of `args`.
pub(crate) fn run_at_once<A: Sync, T: Send>(args: &[A], run: impl Fn(&A) -> T + Sync) -> Vec<T> {
    let barrier = std::sync::Barrier::new(args.len());
    std::thread::scope(|s| {
        let runs: Vec<_> = args
            .iter()
            .map(|arg| {
                let (barrier, run) = (&barrier, &run);
                s.spawn(move || {
                    barrier.wait();
                    run(arg)
                })
            })
            .collect();
        runs.into_iter().map(|r| r.join().unwrap()).collect()
    })
}
