//! cargo fuzz target: deeplight::fuzzing::scene_toml (the checks live in the
//! library so that tests/fuzz_regressions.rs replays findings without cargo fuzz).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| deeplight::fuzzing::scene_toml(data));
