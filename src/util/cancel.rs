//! Ctrl-C as a flag that long jobs (bake, train, references) poll, so they
//! stop cleanly and write nothing half-done.

use std::sync::atomic::{AtomicBool, Ordering};

/// Ctrl-C sets the flag; long jobs poll it and stop cleanly.
pub fn cancel_flag() -> &'static AtomicBool {
    static CANCEL: AtomicBool = AtomicBool::new(false);
    static INSTALLED: std::sync::Once = std::sync::Once::new();
    INSTALLED.call_once(|| {
        let _ = ctrlc::set_handler(|| CANCEL.store(true, Ordering::SeqCst));
    });
    &CANCEL
}
