#![no_main]
//! The capped inflater shared by the gzip/zlib paths, with a declared size from the input.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if data.len() < 4 {
        return;
    }
    let want = u32::from_le_bytes([data[0], data[1], data[2], data[3]]) as u64;
    let _ =
        volcast_io::format::inflate_exact(std::path::Path::new("x.gz"), &data[4..], want, "fuzz");
});
