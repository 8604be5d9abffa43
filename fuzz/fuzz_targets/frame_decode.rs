//! Fuzz target `frame_decode`: the body is `imcd::fuzzing::frame_decode` (see its properties there).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| imcd::fuzzing::frame_decode(data));
