//! Running the built `deeplight` binary and checking how it fails: the
//! helpers of the CLI-level tests (tests/cli.rs, tests/bad_input.rs).

use std::process::{Command, Output};

/// Runs `deeplight ARGS` with the validation layers on.
pub fn deeplight(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_deeplight"))
        .args(args)
        .env("DEEPLIGHT_VALIDATION", "1")
        .output()
        .expect("running deeplight")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn assert_ok(o: &Output) {
    assert!(
        o.status.success(),
        "deeplight failed ({}):\n{}",
        o.status,
        stderr(o)
    );
    assert!(!stderr(o).contains("validation error"), "{}", stderr(o));
}

/// Non-zero exit, no panic, and a one-line `error: ...` that names `needle`.
pub fn assert_clean_failure(o: &Output, needle: &str) {
    let err = stderr(o);
    assert!(
        !o.status.success(),
        "expected failure, got success; stderr:\n{err}"
    );
    assert!(!err.contains("panicked"), "panicked:\n{err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected a one-line error, got:\n{err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    assert!(
        err.contains(needle),
        "error does not name {needle:?}:\n{err}"
    );
}

/// Runs the viewer `deeplight ARGS` in an Xvfb screen of `screen`
/// ("WxHxD"), validation layers on; panics with the install hint when
/// xvfb-run is missing.
pub fn deeplight_under_xvfb(screen: &str, args: &[&str]) -> Output {
    let found = Command::new("sh")
        .args(["-c", "command -v xvfb-run"])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        found,
        "xvfb-run not found: install xvfb and xauth (see README)"
    );
    Command::new("xvfb-run")
        .args(["-a", "-s", &format!("-screen 0 {screen}")])
        .arg(env!("CARGO_BIN_EXE_deeplight"))
        .args(args)
        .env("DEEPLIGHT_VALIDATION", "1")
        .output()
        .expect("running deeplight under xvfb-run")
}
