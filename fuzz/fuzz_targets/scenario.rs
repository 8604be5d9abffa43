//! Fuzz target `scenario`: the body is `imcd::fuzzing::scenario` (see its properties there).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| imcd::fuzzing::scenario(data));
