#![no_main]
//! Any bytes given to the zip (DICOM series) reader: an error or a volume, never a panic or
//! a huge allocation, whatever the archive's records claim.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = volcast_io::zipped::from_bytes(
        std::path::Path::new("/nonexistent-fuzz-dir/input.zip"),
        data,
        &volcast_io::LoadOptions::default(),
    );
});
