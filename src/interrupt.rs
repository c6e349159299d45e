//! A process-wide stop request. A signal handler (the binary's, for SIGINT
//! and SIGTERM) sets it; the renderer looks at it before each tile and the
//! sequence loop before each frame, so a render stops after the tile in
//! flight and unwinds normally: temporaries are removed, finished frames stay.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Asks every render in this process to stop; safe to call from a signal handler.
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
}

/// Whether a stop has been asked for.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}
