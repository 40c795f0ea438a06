//! Ctrl-C and SIGTERM: the first asks the work to stop at the next step (the episode in hand is
//! dropped, files already written stay whole, nothing is left half-written), the second exits at
//! once. A stopped `run`, `tune` or `study` resumes from its files when run again.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

struct Flags {
    stop: Arc<AtomicBool>,
    signal: Arc<AtomicUsize>,
}

static FLAGS: OnceLock<Flags> = OnceLock::new();

/// Installs the handlers of SIGINT and SIGTERM (once; later calls do nothing). Without them (a
/// library user who did not call this) the signals keep their default action.
pub fn install() -> std::io::Result<()> {
    install_with(true)
}

/// [`install`] for a command that drives a robot (`mpcrl drive`): every signal only asks for the
/// stop, none exits at once, so that the zero command always goes out first (its loops are
/// bounded in time; SIGKILL still ends it).
pub fn install_for_robot() -> std::io::Result<()> {
    install_with(false)
}

fn install_with(second_exits: bool) -> std::io::Result<()> {
    if FLAGS.get().is_some() {
        return Ok(());
    }
    let stop = Arc::new(AtomicBool::new(false));
    let signal = Arc::new(AtomicUsize::new(0));
    #[cfg(unix)]
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // a second signal, once `stop` is set, exits at once with 128 + its number
        if second_exits {
            signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, Arc::clone(&stop))?;
        }
        signal_hook::flag::register_usize(sig, Arc::clone(&signal), sig as usize)?;
        signal_hook::flag::register(sig, Arc::clone(&stop))?;
    }
    let _ = FLAGS.set(Flags { stop, signal });
    Ok(())
}

/// Whether a stop was asked for.
pub fn requested() -> bool {
    FLAGS.get().is_some_and(|f| f.stop.load(Ordering::Relaxed))
}

/// The signal that asked for the stop (its number), if any.
pub fn signal() -> Option<i32> {
    FLAGS
        .get()
        .map(|f| f.signal.load(Ordering::Relaxed) as i32)
        .filter(|&s| s != 0)
}

/// The signal's name, for messages.
pub fn signal_name(sig: i32) -> &'static str {
    match sig {
        2 => "SIGINT",
        15 => "SIGTERM",
        _ => "a signal",
    }
}
