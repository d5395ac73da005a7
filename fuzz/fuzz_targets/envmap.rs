//! cargo fuzz target: deeplight::fuzzing::envmap (the checks live in the
//! library so that tests/fuzz_regressions.rs replays findings without cargo fuzz).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| deeplight::fuzzing::envmap(data));
