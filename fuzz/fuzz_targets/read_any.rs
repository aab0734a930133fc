#![no_main]

//! No format given: exercises detection as well as every reader.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| capgrasp_scan_fuzz::read(data, None));
