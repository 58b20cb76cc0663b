#![no_main]
//! Transfer-function JSON (volcast's and ParaView's).
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = volcast_io::tf_file::parse_transfer_function(std::path::Path::new("x.json"), text);
    }
});
