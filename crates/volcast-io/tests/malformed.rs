//! Every file in `tests/malformed/` (tiny damaged files, and inputs the fuzzers found) must
//! give a clear error that names the file, never a panic or a huge allocation.

mod malformed_support;

use volcast_io::{load, LoadOptions};

#[test]
fn every_malformed_file_is_a_clear_error() {
    for f in malformed_support::files() {
        let name = f.file_name().unwrap().to_str().unwrap().to_string();
        match load(f.to_str().unwrap(), &LoadOptions::default()) {
            Ok(l) => panic!("{name} loaded as {:?} ({})", l.volume.dims(), l.format),
            Err(e) => {
                let msg = e.to_string();
                println!("{msg}");
                assert!(
                    msg.contains(&name) || msg.contains("nonexistent.raw"),
                    "{name}: error does not name the file: {msg}"
                );
                assert!(
                    msg.len() > name.len() + 10,
                    "{name}: error says too little: {msg}"
                );
            }
        }
    }
}

#[test]
fn specific_problems_are_named() {
    let err = malformed_support::error_of;
    assert!(err("truncated.nrrd").contains("truncated"));
    assert!(err("huge-dims.nrrd").contains("2^36"));
    assert!(err("negative-dim.nrrd").contains("must be positive"));
    assert!(err("zero-dim.nrrd").contains("must be positive"));
    assert!(err("unknown-encoding.nrrd").contains("encoding 'bzip2'"));
    assert!(err("gzip-ends-early.nrrd").contains("ends early"));
    assert!(err("gzip-bomb-claim.nrrd").contains("cannot hold"));
    assert!(err("dims-exceed-file.mha").contains("truncated"));
    assert!(err("truncated.nii").contains("truncated"));
    assert!(err("truncated.nii.gz").contains("ends early"));
    assert!(err("rgb-datatype.nii").contains("RGB24"));
    assert!(err("truncated.npy").contains("truncated"));
    assert!(err("truncated_4x4x4_uint16.raw").contains("needs 128"));
    assert!(err("gzip-ends-early_8x8x8_uint8.raw.gz").contains("ends early"));
    assert!(err("bad-block-count.vti").contains("blocks"));
    assert!(err("truncated-block.vti").contains("truncated"));
    // Zip archives (made by tests/make-malformed-zips.py); member errors name the member.
    assert!(err("truncated.zip").contains("not a readable zip archive"));
    let e = err("no-dicom.zip");
    assert!(
        e.contains("no-dicom.zip/data/README.txt") && e.contains("not a DICOM file"),
        "{e}"
    );
    let e = err("corrupt-dicom-member.zip");
    assert!(
        e.contains("corrupt-dicom-member.zip/data/1.dcm") && e.contains("remain"),
        "{e}"
    );
    let e = err("encrypted-member.zip");
    assert!(
        e.contains("encrypted-member.zip/data/1.dcm") && e.contains("encrypted"),
        "{e}"
    );
    let e = err("zip-bomb-claim.zip");
    assert!(
        e.contains("zip-bomb-claim.zip/data/1.dcm") && e.contains("cannot hold"),
        "{e}"
    );
}

#[test]
fn fuzz_found_zip_compressed_size_is_checked_against_the_archive() {
    // Found by the `zip` fuzz target: a member claiming ~4 GB of compressed data (so its
    // 1 GB uncompressed size passed the deflate-ratio check) in a 296-byte archive made
    // the reader reserve 1 GB. Compressed sizes are now checked against the archive.
    let e = malformed_support::error_of("fuzz-zip-huge-compressed-size.zip");
    assert!(e.contains("the archive is only 296 bytes"), "{e}");
}

#[test]
fn fuzz_found_dicom_element_length_is_checked_before_parsing() {
    // Found by the `dicom` fuzz target: an element declaring ~3 GB made the DICOM parser
    // allocate that much up front. Lengths are now checked against the bytes left.
    let e = malformed_support::error_of("fuzz-dicom-huge-element.dcm");
    assert!(e.contains("declares") && e.contains("remain"), "{e}");
}

#[test]
fn fuzz_found_dicom_meta_group_is_walked_as_the_parser_walks_it() {
    // Found by the `dicom` fuzz target: the file meta group's length (210 bytes) ran past
    // its last element, so the parser read three data-set elements as meta elements and
    // began the data set inside a value, at a header declaring 3.2 GB; the length check
    // had begun it at the first element outside group 0002. The check now ends the meta
    // group where the parser does.
    let e = malformed_support::error_of("fuzz-dicom-meta-group-length.dcm");
    assert!(e.contains("(BEBE,BEBE) declares 3200171710 bytes"), "{e}");
}

#[test]
fn fuzz_found_dicom_delimiter_with_a_length_is_refused() {
    // Found by the `dicom` fuzz target: a sequence delimiter (FFFE,E0DD) declaring 1 byte.
    // The parser, expecting an item there, skips no value after it; the length check
    // skipped the byte, so the two walks parted and the parser met a header declaring
    // 4 GB (0xFFFFFF11) that the check never saw. Delimiters carry no value, so one with
    // a length is now refused.
    let e = malformed_support::error_of("fuzz-dicom-delimiter-length.dcm");
    assert!(e.contains("delimiter (FFFE,E0DD) declares 1 bytes"), "{e}");
}

#[test]
fn fuzz_found_dicom_transfer_syntax_is_trimmed_as_the_parser_trims_it() {
    // Found by the `dicom` fuzz target: a transfer syntax UID "1.2.840.10008.1.2" followed
    // by a newline and tabs. The parser trims any trailing whitespace and reads the data
    // set as implicit VR; the length check trimmed only NULs and spaces, took the default,
    // explicit VR, and so never read the header declaring 4 GB that the parser met.
    let e = malformed_support::error_of("fuzz-dicom-transfer-syntax-whitespace.dcm");
    assert!(
        e.contains("element (0000,0000) declares 4143972352 bytes"),
        "{e}"
    );
}

#[test]
fn fuzz_found_dicom_item_tag_in_the_meta_group_has_no_vr() {
    // Found by the `dicom` fuzz target: a (FFFE,xxxx) tag inside an overlong file meta
    // group, which the parser reads without a VR (tag and 4-byte length) while the length
    // check read it with one, so the two walks parted and the parser met a header
    // declaring 2.2 GB that the check never saw.
    let e = malformed_support::error_of("fuzz-dicom-meta-item-tag.dcm");
    assert!(e.contains("declares 2248146944 bytes"), "{e}");
}
