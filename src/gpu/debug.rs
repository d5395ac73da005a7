//! The debug-utils messenger: validation messages go to stderr and are
//! counted, so that tests and debug builds can fail on any validation error.

use ash::vk;
use std::ffi::CStr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

static ERRORS: AtomicUsize = AtomicUsize::new(0);
static MESSAGES: Mutex<Vec<String>> = Mutex::new(Vec::new());

/// Number of validation errors reported since the process started.
pub fn validation_error_count() -> usize {
    ERRORS.load(Ordering::SeqCst)
}

/// The validation error messages reported so far (for test failure output).
pub fn validation_messages() -> Vec<String> {
    MESSAGES.lock().map(|m| m.clone()).unwrap_or_default()
}

pub(crate) unsafe extern "system" fn messenger_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    kind: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    _user: *mut std::ffi::c_void,
) -> vk::Bool32 {
    let message = if data.is_null() || (*data).p_message.is_null() {
        "(no message)".to_string()
    } else {
        CStr::from_ptr((*data).p_message)
            .to_string_lossy()
            .into_owned()
    };
    let is_error = severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR);
    if kind.contains(vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION) {
        if is_error {
            ERRORS.fetch_add(1, Ordering::SeqCst);
            if let Ok(mut m) = MESSAGES.lock() {
                m.push(message.clone());
            }
            eprintln!("[vulkan validation error] {message}");
        } else {
            eprintln!("[vulkan validation warning] {message}");
        }
    } else if is_error && super::validation_requested() {
        // Loader messages ("found no drivers", ...): the error we return says
        // the same in words; show the raw text only when asked for.
        eprintln!("[vulkan loader] {message}");
    }
    vk::FALSE
}
