//! Work that recurses as deep as a model nests runs on a thread with a stack for it. The
//! stages walk expressions recursively, and a model's expressions nest deeper than what
//! it writes on one line: a chain of signals, each the one before it with a term added, is
//! one expression as deep as the chain once they are inlined; a junction of 20,000 bonds
//! sums 20,000 terms. The main thread's 8 MB held about 18,000 levels (a chain of 6,000
//! signals), then aborted with a stack overflow.

/// The stack of the thread `deep` runs on: about 2 million levels. Only what is used is
/// touched, so this is address space, not memory.
pub const STACK: usize = 1 << 30;

/// `f` on a thread with a `STACK`-byte stack, its result returned (its panic resumed
/// here); on the calling thread if no such thread can be made.
pub fn deep<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    let slot = std::sync::Mutex::new(Some(f));
    // Copy (it borrows the slot): the thread's, or this thread's if none can be made.
    let run = || {
        let f = slot
            .lock()
            .expect("the work's slot")
            .take()
            .expect("run once");
        f()
    };
    std::thread::scope(|s| {
        let spawned = std::thread::Builder::new()
            .name("shhs".into())
            .stack_size(STACK)
            .spawn_scoped(s, run);
        match spawned {
            Ok(handle) => handle
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic)),
            Err(_) => run(),
        }
    })
}
