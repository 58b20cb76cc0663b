#!/usr/bin/env python3
"""Builds the fuzz seed corpora in fuzz/corpus/<target>/: small valid files of every
format (generated here), the regression cases of tests/malformed/, and the first bytes of
the real files in the shared data folder when it is present. Run from anywhere."""
import gzip, os, struct, zlib, base64, pathlib, shutil

here = pathlib.Path(__file__).resolve().parent
root = here.parent
shared = root.parent / "shared" / "data"
out = here / "corpus"

def put(target, name, data):
    d = out / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data)

vals = struct.pack("<24h", *[(n if n % 2 == 0 else -n) for n in range(24)])
# NRRD
for enc, body in [("raw", vals), ("gzip", gzip.compress(vals))]:
    put("nrrd", f"{enc}.nrrd", b"NRRD0004\ntype: short\ndimension: 3\nsizes: 2 3 4\nendian: little\n"
        b"space: right-anterior-superior\nspace directions: (0.5,0,0) (0,2,0) (0,0,3)\nspace origin: (1,2,3)\n"
        + f"encoding: {enc}\n\n".encode() + body)
put("nrrd", "ascii.nrrd", b"NRRD0004\ntype: float\ndimension: 2\nsizes: 2 2\nspacings: 1 2\nencoding: ascii\n\n1 2 3 4\n")
# NIfTI-1
h = bytearray(352)
struct.pack_into("<i", h, 0, 348); struct.pack_into("<8h", h, 40, 3, 2, 3, 4, 1, 1, 1, 1)
struct.pack_into("<hh", h, 70, 4, 16); struct.pack_into("<4f", h, 76, 1, 0.5, 0.75, 2)
struct.pack_into("<3f", h, 108, 352, 1, -1024); struct.pack_into("<h", h, 254, 1)
struct.pack_into("<12f", h, 280, -0.5, 0, 0, 100, 0, 0.75, 0, 0, 0, 0, 2, 5); h[344:348] = b"n+1\0"
put("nifti", "sform.nii", bytes(h) + vals)
put("nifti", "sform.nii.gz", gzip.compress(bytes(h) + vals))
h2 = bytearray(544)
struct.pack_into(">i8s", h2, 0, 540, b"n+2\0\r\n\x1a\n"); struct.pack_into(">hh", h2, 12, 4, 16)
struct.pack_into(">8q", h2, 16, 3, 2, 3, 4, 1, 1, 1, 1); struct.pack_into(">4d", h2, 104, -1, 1, 1, 1.5)
struct.pack_into(">q", h2, 168, 544); struct.pack_into(">i", h2, 344, 1)
put("nifti", "qform2.nii", bytes(h2) + struct.pack(">24h", *range(24)))
# MetaImage
mh = b"ObjectType = Image\nNDims = 3\nDimSize = 2 3 4\nElementType = MET_SHORT\nElementSpacing = 0.5 1 2\nTransformMatrix = 1 0 0 0 -1 0 0 0 -1\n"
put("metaimage", "local.mha", mh + b"ElementDataFile = LOCAL\n" + vals)
put("metaimage", "zlib.mha", mh + b"CompressedData = True\nElementDataFile = LOCAL\n" + zlib.compress(vals))
# VTI
def vti(header, comp, arr, tail):
    return (f'<?xml version="1.0"?>\n<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" header_type="{header}"{comp}>\n'
            f'<ImageData WholeExtent="0 1 0 2 0 3" Origin="5 6 7" Spacing="0.5 1 2"><Piece Extent="0 1 0 2 0 3"><PointData Scalars="v">{arr}</PointData></Piece></ImageData>\n').encode() + tail
blk = struct.pack("<I", len(vals)) + vals
put("vti", "b64.vti", vti("UInt32", "", f'<DataArray type="Int16" Name="v" format="binary">{base64.b64encode(blk).decode()}</DataArray>', b"</VTKFile>\n"))
z = zlib.compress(vals)
hdr = struct.pack("<4Q", 1, len(vals), len(vals), len(z))
comp = ' compressor="vtkZLibDataCompressor"'
put("vti", "zlib-b64.vti", vti("UInt64", comp, f'<DataArray type="Int16" Name="v" format="binary">{base64.b64encode(hdr).decode()}{base64.b64encode(z).decode()}</DataArray>', b"</VTKFile>\n"))
put("vti", "appended.vti", vti("UInt64", comp, '<DataArray type="Int16" Name="v" format="appended" offset="0"/>', b'<AppendedData encoding="raw">\n_' + hdr + z + b"\n</AppendedData>\n</VTKFile>\n"))
# npy
def npy(descr, shape, data, fortran=False):
    d = "{'descr': '%s', 'fortran_order': %s, 'shape': %s, }" % (descr, fortran, shape)
    d = d + " " * (63 - (len(d) + 10) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(d)) + d.encode() + data
put("npy", "c.npy", npy("<i2", "(4, 3, 2)", vals))
put("npy", "f.npy", npy(">f8", "(2, 2)", struct.pack(">4d", 1, 2, 3, 4), True))
# inflate: 4-byte declared size + a stream
put("inflate", "zlib", struct.pack("<I", len(vals)) + zlib.compress(vals))
put("inflate", "gzip", struct.pack("<I", len(vals)) + gzip.compress(vals))
# transfer functions
put("transfer_function", "paraview.json", b'[{"Name":"x","RGBPoints":[0,0,0,0,50,1,0,0,200,1,1,1],"Points":[0,0,0.5,0,200,1,0.5,0]}]')
put("transfer_function", "own.json", b'{"name":"x","domain":"relative","points":[[0,0,0,0,0],[1,1,1,1,1]]}')
# zip: small archives of the DICOM regression files, deflated and stored, with a folder.
def zipped(members, method):
    import io, zipfile
    b = io.BytesIO()
    with zipfile.ZipFile(b, "w", method) as z:
        for name, data in members:
            z.writestr(zipfile.ZipInfo(name, (2024, 1, 1, 0, 0, 0)), data, method)
    return b.getvalue()
import zipfile as _zf
_dcm = sorted((root / "tests" / "malformed").glob("*.dcm"))[:2]
for method, tag in [(_zf.ZIP_DEFLATED, "deflated"), (_zf.ZIP_STORED, "stored")]:
    put("zip", f"{tag}.zip", zipped([("data/", b"")] + [("data/" + f.name, f.read_bytes()[:4096]) for f in _dcm], method))
# Regression cases, by extension.
ext = {".zip": "zip", ".nrrd": "nrrd", ".nhdr": "nrrd", ".nii": "nifti", ".gz": "nifti", ".mha": "metaimage", ".vti": "vti", ".npy": "npy", ".tif": "tiff", ".dcm": "dicom"}
for f in sorted((root / "tests" / "malformed").iterdir()):
    t = ext.get(f.suffix)
    if t:
        put(t, "malformed-" + f.name, f.read_bytes())
# The first bytes of the real files (the fuzzer's max_len cuts them anyway).
real = {"nrrd": ["formats/tooth.nrrd", "formats/nucleon.nhdr"], "metaimage": ["ct/LIDC2.mha"],
        "vti": ["formats/aneurism_vtkjs.vti"], "nifti": ["ct/CT_AVM.nii.gz"],
        "dicom": ["formats/dicom-small/DICOM_KNEE.dcm", "formats/dicom-mr-t1-series/1-001.dcm"]}
if shared.is_dir():
    for t, files in real.items():
        for rel in files:
            p = shared / rel
            if p.exists():
                put(t, "real-" + p.name, p.read_bytes()[:8192])
# TIFF: a tiny 2-page greyscale file written by hand (8-bit, uncompressed).
def tiff_page(w, h, data, next_ifd, at):
    ifd_at = at + len(data)
    entries = [(256, 3, 1, w), (257, 3, 1, h), (258, 3, 1, 8), (259, 3, 1, 1), (262, 3, 1, 1),
               (273, 4, 1, at), (277, 3, 1, 1), (278, 3, 1, h), (279, 4, 1, len(data))]
    ifd = struct.pack("<H", len(entries)) + b"".join(struct.pack("<HHII", *e) for e in entries) + struct.pack("<I", next_ifd)
    return data + ifd, ifd_at
p1, ifd1 = tiff_page(2, 3, bytes(range(6)), 0, 8)
second_at = 8 + len(p1)
p2, ifd2 = tiff_page(2, 3, bytes(range(6, 12)), 0, second_at)
p1 = p1[:-4] + struct.pack("<I", second_at + 6)
put("tiff", "two-pages.tif", b"II*\x00" + struct.pack("<I", ifd1) + p1 + p2)
print("corpus in", out)
