//! Fuzz target `config`: the body is `imcd::fuzzing::config` (see its properties there).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| imcd::fuzzing::config(data));
