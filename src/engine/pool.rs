//! The busy pool: the rayon pool's other threads kept spinning between a batch's parallel
//! loops.

use std::time::Instant;

/// Run `f` (on this thread) while the rayon pool's other threads wait busily for the parallel
/// work `f` hands out, instead of going to sleep between a step's parallel loops.
///
/// A rayon worker that finds nothing to do soon sleeps; the next parallel loop must wake it (≈ 10
/// µs), and on this VM it then ran its block about half as fast as the thread that never slept
/// (blocks of the corrector at N = 10⁴: 41 µs on the caller, 78 µs on the woken worker): a
/// halted vCPU comes back with cold caches. Busy-waiting helpers keep both (BENCHMARKS.md, row
/// "Busy-waiting pool"). Only when the other threads are free: if the helpers do not all start
/// within 100 µs (a sweep running other points on them), `f` runs as before, the late helpers
/// exit at once, and this thread's next 64 calls do not try (so a sweep loses < 2 µs per
/// batch, not 100).
pub(super) fn busy_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    thread_local! {
        /// Calls left before this thread tries to start helpers again.
        static BACK_OFF: std::cell::Cell<u32> = const { std::cell::Cell::new(0) };
    }
    /// Sets the flag when dropped, also while unwinding: the helpers must not outlive `f`.
    struct Release<'a>(&'a AtomicBool);
    impl Drop for Release<'_> {
        fn drop(&mut self) {
            self.0.store(true, Ordering::Release);
        }
    }
    let helpers = rayon::current_num_threads().saturating_sub(1);
    let back_off = BACK_OFF.get();
    if helpers == 0 || back_off > 0 {
        BACK_OFF.set(back_off.saturating_sub(1));
        return f();
    }
    let stop = AtomicBool::new(false);
    let started = AtomicUsize::new(0);
    rayon::scope(|s| {
        for _ in 0..helpers {
            s.spawn(|_| {
                if stop.load(Ordering::Acquire) {
                    return;
                }
                started.fetch_add(1, Ordering::AcqRel);
                // Take whatever parallel work appears; spin when there is none.
                while !stop.load(Ordering::Acquire) {
                    if rayon::yield_now() != Some(rayon::Yield::Executed) {
                        std::hint::spin_loop();
                    }
                }
            });
        }
        let release = Release(&stop);
        let deadline = Instant::now() + std::time::Duration::from_micros(100);
        while started.load(Ordering::Acquire) < helpers && Instant::now() < deadline {
            std::hint::spin_loop();
        }
        if started.load(Ordering::Acquire) < helpers {
            drop(release); // the other threads are busy elsewhere: no helpers for a while
            BACK_OFF.set(64);
            return f();
        }
        let r = f();
        drop(release);
        r
    })
}
