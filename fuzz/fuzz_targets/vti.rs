#![no_main]
//! Any bytes given to the vti reader: an error or a volume, never a panic or a huge allocation.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = volcast_io::vti::from_bytes(
        std::path::Path::new("/nonexistent-fuzz-dir/input.vti"),
        data,
        &volcast_io::LoadOptions::default(),
    );
});
