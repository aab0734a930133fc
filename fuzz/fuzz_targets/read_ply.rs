#![no_main]

use capgrasp_scan::Format;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| capgrasp_scan_fuzz::read(data, Some(Format::Ply)));
