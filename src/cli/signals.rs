//! SIGINT and SIGTERM during a render. The first asks the library to stop
//! after the tile in flight (`vkmarch::interrupt`), so the render unwinds
//! normally: temporaries are removed and the frames already written stay,
//! which is what a scheduler's preemption or a Ctrl-C needs. A second
//! signal exits at once. The signal is remembered for the exit status.

use std::sync::atomic::{AtomicI32, Ordering};

use anyhow::Context as _;
use signal_hook::consts::{SIGINT, SIGTERM};
use signal_hook::iterator::Signals;

/// The first signal received, 0 before any.
static RECEIVED: AtomicI32 = AtomicI32::new(0);

/// Handles SIGINT and SIGTERM on a thread of their own from now on.
pub fn install() -> anyhow::Result<()> {
    let mut signals =
        Signals::new([SIGINT, SIGTERM]).context("installing the SIGINT/SIGTERM handler")?;
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            for signal in signals.forever() {
                if RECEIVED
                    .compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst)
                    .is_err()
                {
                    super::progress::notice(&format!("vkmarch: {}: exiting now", name(signal)));
                    super::progress::abandon();
                    std::process::exit(128 + signal);
                }
                vkmarch::interrupt::request();
                // Above the bars, if any, so that they neither draw over
                // it nor stay behind.
                super::progress::notice(&format!(
                    "vkmarch: {}: stopping after the tile in flight (send it again to exit at once)",
                    name(signal)
                ));
            }
        })
        .context("starting the signal thread")?;
    Ok(())
}

/// The signal that stopped the render, if one did.
pub fn received() -> Option<&'static str> {
    match RECEIVED.load(Ordering::SeqCst) {
        0 => None,
        signal => Some(name(signal)),
    }
}

/// The shell's convention for a process ended by a signal: 128 + its number
/// (130 for SIGINT, 143 for SIGTERM).
pub fn exit_status() -> Option<u8> {
    match RECEIVED.load(Ordering::SeqCst) {
        0 => None,
        signal => u8::try_from(128 + signal).ok(),
    }
}

fn name(signal: i32) -> &'static str {
    match signal {
        SIGINT => "SIGINT",
        SIGTERM => "SIGTERM",
        _ => "signal",
    }
}
