//! Fuzz target `candump`: the body is `imcd::fuzzing::candump` (see its properties there).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| imcd::fuzzing::candump(data));
