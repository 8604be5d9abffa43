//! Fuzz target `dbc`: the body is `imcd::fuzzing::dbc` (see its properties there).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| imcd::fuzzing::dbc(data));
