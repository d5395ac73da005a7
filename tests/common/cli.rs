//! Running the built `deeplight` binary and checking how it fails: the
//! helpers of the CLI-level tests (tests/cli.rs, bad_input.rs, eval.rs,
//! reference_cli.rs, train_cli.rs).

use std::ffi::{OsStr, OsString};
use std::path::Path;
use std::process::{Command, Output};

/// `deeplight` with the validation layers on, for the caller to add
/// arguments and environment to.
pub fn deeplight_command() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_deeplight"));
    c.env("DEEPLIGHT_VALIDATION", "1");
    c
}

/// Arguments written as the command line reads: the words of `line`, each
/// `{}` standing for the next of `values` (taken whole: a path with spaces
/// stays one argument).
pub fn argv(line: &str, values: &[&dyn AsRef<OsStr>]) -> Vec<OsString> {
    let mut values = values.iter();
    let args = line
        .split_whitespace()
        .map(|word| match word {
            "{}" => values
                .next()
                .unwrap_or_else(|| panic!("too few values for {line:?}"))
                .as_ref()
                .to_owned(),
            _ => word.into(),
        })
        .collect();
    assert!(values.next().is_none(), "too many values for {line:?}");
    args
}

/// Runs `deeplight ARGS` with the validation layers on.
pub fn deeplight(args: &[impl AsRef<OsStr>]) -> Output {
    deeplight_command()
        .args(args)
        .output()
        .expect("running deeplight")
}

/// Runs `deeplight ARGS` in the inherited environment: validation layers
/// not asked for (the CPU-only commands of tests/reference_cli.rs).
pub fn deeplight_unvalidated(args: &[impl AsRef<OsStr>]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_deeplight"))
        .args(args)
        .output()
        .expect("running deeplight")
}

/// Writes `content` to `dir`/`rel` (creating its folders); returns the path.
pub fn write(dir: &Path, rel: &str, content: impl AsRef<[u8]>) -> String {
    let p = dir.join(rel);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(&p, content).unwrap();
    p.to_str().unwrap().to_string()
}

/// Sends SIGINT (what Ctrl-C sends) to process `pid`.
pub fn interrupt(pid: u32) {
    let status = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

/// Whether `cmd` is on the PATH.
pub fn which(cmd: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {cmd}")])
        .output()
        .is_ok_and(|o| o.status.success())
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The first line of `o`'s stdout that starts with `prefix`; panics with
/// the whole output when there is none.
pub fn stdout_line(o: &Output, prefix: &str) -> String {
    let out = String::from_utf8_lossy(&o.stdout);
    out.lines()
        .find(|l| l.starts_with(prefix))
        .unwrap_or_else(|| panic!("no line starting {prefix:?}:\n{out}"))
        .to_string()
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

/// `xvfb-run` with an Xvfb screen of `screen` ("WxHxD") and the validation
/// layers on, for the caller to add the program to run; panics with the
/// install hint when xvfb-run is missing.
pub fn xvfb_run(screen: &str) -> Command {
    assert!(
        which("xvfb-run"),
        "xvfb-run not found: install xvfb and xauth (see README)"
    );
    let mut c = Command::new("xvfb-run");
    c.args(["-a", "-s", &format!("-screen 0 {screen}")])
        .env("DEEPLIGHT_VALIDATION", "1");
    c
}

/// Runs the viewer `deeplight ARGS` in an Xvfb screen of `screen`
/// ("WxHxD"), validation layers on (see [`xvfb_run`]).
pub fn deeplight_under_xvfb(screen: &str, args: &[impl AsRef<OsStr>]) -> Output {
    xvfb_run(screen)
        .arg(env!("CARGO_BIN_EXE_deeplight"))
        .args(args)
        .output()
        .expect("running deeplight under xvfb-run")
}
