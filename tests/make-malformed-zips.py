#!/usr/bin/env python3
"""Writes the zip archives of tests/malformed/ (each must be refused with a clear error;
see crates/volcast-io/tests/malformed.rs). Members are other regression files of that
folder, so nothing here comes from real data. Run from anywhere; rewrites the files."""
import pathlib, struct, zipfile, io

here = pathlib.Path(__file__).resolve().parent / "malformed"
dcm = (here / "fuzz-dicom-huge-element.dcm").read_bytes()   # a DICOM whose element lies
other = (here / "fuzz-dicom-unknown-vr.dcm").read_bytes()

def zipped(members, method=zipfile.ZIP_DEFLATED):
    b = io.BytesIO()
    with zipfile.ZipFile(b, "w", method) as z:
        for name, data in members:
            z.writestr(zipfile.ZipInfo(name, (2024, 1, 1, 0, 0, 0)), data, method)
    return bytearray(b.getvalue())

# Cut in half: no end-of-central-directory record.
whole = zipped([("data/1.dcm", other), ("data/2.dcm", dcm)])
(here / "truncated.zip").write_bytes(whole[: len(whole) // 2])
# Holds a text file and nothing else.
(here / "no-dicom.zip").write_bytes(zipped([("data/", b""), ("data/README.txt", b"scan notes\n")]))
# One member is a DICOM file whose element declares more bytes than the file holds.
(here / "corrupt-dicom-member.zip").write_bytes(zipped([("data/1.dcm", dcm)]))
# The encryption flag set in the local and central headers (the data is not encrypted).
enc = zipped([("data/1.dcm", other)], zipfile.ZIP_STORED)
enc[6] |= 1
cd = enc.find(b"PK\x01\x02")
enc[cd + 8] |= 1
(here / "encrypted-member.zip").write_bytes(enc)
# Declares 2 GB uncompressed for a member of a few kB deflated: a bomb's claim.
bomb = zipped([("data/1.dcm", other)])
cd = bomb.find(b"PK\x01\x02")
struct.pack_into("<I", bomb, cd + 24, 0x7FFF0000)
struct.pack_into("<I", bomb, 22, 0x7FFF0000)
(here / "zip-bomb-claim.zip").write_bytes(bomb)
