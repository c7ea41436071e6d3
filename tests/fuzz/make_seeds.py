#!/usr/bin/env python3
"""Writes the seed inputs of tests/fuzz/corpus/<target>/.

Images, label maps and mask requests are generated from first principles
(PNG chunks, protobuf wire format) so that no dataset file enters the repo;
the one JPEG seed, corpus/image/gradient.jpg (16x12), was written once with
OpenCV's cv::imencode at quality 90 and is not regenerated here (its cut and
headers-only copies are). The weight-format
corpora (npy, safetensors, torch_checkpoint, pickle) are copies of the
tests/testdata/io/ fixtures, plus the data.pkl of each fixture .pth.
Crashes that run_fuzzers.sh finds are added beside the seeds, never
generated here. Run from the repository root: python3 tests/fuzz/make_seeds.py
"""
import glob
import json
import os
import shutil
import struct
import zipfile
import zlib

CORPUS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")


def chunk(kind, body):
    return (struct.pack(">I", len(body)) + kind + body +
            struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF))


def png(width, height, bit_depth, colour_type, rows, palette=None):
    """A PNG of `rows` (one bytes object per row, filter byte excluded)."""
    raw = b"".join(b"\x00" + row for row in rows)
    out = b"\x89PNG\r\n\x1a\n"
    out += chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, bit_depth,
                                      colour_type, 0, 0, 0))
    if palette is not None:
        out += chunk(b"PLTE", b"".join(bytes(c) for c in palette))
    out += chunk(b"IDAT", zlib.compress(raw))
    return out + chunk(b"IEND", b"")


def pngs():
    w, h = 8, 6
    grey_ids = [bytes((x + y) % 4 for x in range(w)) for y in range(h)]
    davis = [bytes(255 if x > y else 0 for x in range(w)) for y in range(h)]
    rellis = [bytes((3, 4, 7, 8)[(x + y) % 4] for x in range(w)) for y in range(h)]
    one_bit = [bytes([0b10101010]) for _ in range(h)]
    rgb = [bytes(v for x in range(w) for v in ((0, 102, 0), (0, 0, 255))[x % 2])
           for _ in range(h)]
    palette = [(0, 0, 0), (128, 0, 0), (0, 128, 0), (128, 128, 0)]
    sixteen = [bytes(2 * w) for _ in range(h)]
    # IHDR declaring 65536 x 4096 over 8x6 worth of data: the size limit
    # (io::kMaxImagePixels) must refuse it before anything is allocated.
    bomb = png(w, h, 8, 0, grey_ids)
    ihdr = b"IHDR" + struct.pack(">IIBBBBB", 65536, 4096, 8, 0, 0, 0, 0)
    bomb = (bomb[:12] + ihdr + struct.pack(">I", zlib.crc32(ihdr) & 0xFFFFFFFF)
            + bomb[33:])
    return {
        "ihdr_65536x4096.png": bomb,
        "grey_ids.png": png(w, h, 8, 0, grey_ids),
        "davis_0_255.png": png(w, h, 8, 0, davis),
        "rellis_ids.png": png(w, h, 8, 0, rellis),
        "grey_1bit.png": png(w, h, 1, 0, one_bit),
        "palette.png": png(w, h, 8, 3, grey_ids, palette),
        "rgb.png": png(w, h, 8, 2, rgb),
        "grey_16bit.png": png(w, h, 16, 0, sixteen),
    }


def varint(n):
    out = b""
    while True:
        byte = n & 0x7F
        n >>= 7
        if n:
            out += bytes([byte | 0x80])
        else:
            return out + bytes([byte])


def field(number, wire_type, payload):
    key = varint((number << 3) | wire_type)
    if wire_type == 0:
        return key + varint(payload)
    return key + varint(len(payload)) + payload


def mask(sequence, index, label_map, ontology, annotator="fuzz"):
    return (field(1, 2, sequence.encode()) + field(2, 0, index) +
            field(3, 2, label_map) + field(4, 2, ontology.encode()) +
            field(5, 2, annotator.encode()))


def label_map_png(width, height, data):
    return field(1, 0, width) + field(2, 0, height) + field(3, 2, data)


def label_map_rle(width, height, ids, lengths):
    packed_ids = b"".join(varint(i) for i in ids)
    packed_lengths = b"".join(varint(n) for n in lengths)
    rle = field(1, 2, packed_ids) + field(2, 2, packed_lengths)
    return field(1, 0, width) + field(2, 0, height) + field(4, 2, rle)


def safetensors(tensors):
    """A safetensors file of (name, dtype, shape, raw bytes) tensors."""
    header, data = {}, b""
    for name, dtype, shape, raw in tensors:
        header[name] = {"dtype": dtype, "shape": shape,
                        "data_offsets": [len(data), len(data) + len(raw)]}
        data += raw
    header["__metadata__"] = {"format": "pt"}
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 8)
    return struct.pack("<Q", len(text)) + text + data


def damaged_jpegs():
    """gradient.jpg as robots' frames arrive when a write or link is cut:
    its first half, and its headers alone (up to the end of the SOS
    segment, no entropy-coded data, no EOI). io::DecodeImage refuses both."""
    with open(os.path.join(CORPUS, "image", "gradient.jpg"), "rb") as f:
        jpeg = f.read()
    sos = jpeg.index(b"\xff\xda")
    (length,) = struct.unpack(">H", jpeg[sos + 2:sos + 4])
    return {
        "gradient_cut_half.jpg": jpeg[:len(jpeg) // 2],
        "gradient_headers_only.jpg": jpeg[:sos + 2 + length],
    }


def write(target, files):
    directory = os.path.join(CORPUS, target)
    os.makedirs(directory, exist_ok=True)
    for name, data in files.items():
        with open(os.path.join(directory, name), "wb") as f:
            f.write(data)


def copy_fixtures(root):
    fixtures = os.path.join(root, "tests", "testdata", "io")
    for target, pattern in (("npy", "*.npy"), ("safetensors", "*.safetensors"),
                            ("torch_checkpoint", "*.pth"), ("pickle", "*.pkl")):
        os.makedirs(os.path.join(CORPUS, target), exist_ok=True)
        for path in sorted(glob.glob(os.path.join(fixtures, pattern))):
            shutil.copy(path, os.path.join(CORPUS, target))
    for path in sorted(glob.glob(os.path.join(fixtures, "*.pth"))):
        if not zipfile.is_zipfile(path):
            continue  # the legacy format is no zip
        with zipfile.ZipFile(path) as archive:
            for name in archive.namelist():
                if name.endswith("/data.pkl"):
                    base = os.path.splitext(os.path.basename(path))[0]
                    write("pickle", {base + "_data.pkl": archive.read(name)})


def main():
    root = os.path.dirname(os.path.dirname(os.path.dirname(CORPUS)))
    copy_fixtures(root)
    write("safetensors", {
        "dtypes.safetensors": safetensors([
            ("f16", "F16", [2, 2], struct.pack("<4e", 1, -2, 0.5, 65504)),
            ("bf16", "BF16", [3], b"\x80\x3f\x00\xc0\x00\x00"),
            ("i64", "I64", [2], struct.pack("<2q", -1, 2**40)),
            ("u8", "U8", [1, 3], b"\x00\x7f\xff"),
            ("b", "BOOL", [2], b"\x00\x01"),
            ("empty", "F32", [0, 4], b""),
            ("scalar", "F64", [], struct.pack("<d", 3.25)),
        ]),
        "overlap.safetensors": safetensors([("a", "F32", [1], b"\0" * 4)])
        .replace(b"[0, 4]", b"[0, 8]"),
    })
    images = pngs()
    write("label_map", images)
    write("image", {k: v for k, v in images.items() if k != "grey_16bit.png"})
    write("image", damaged_jpegs())
    write("mask_request", {
        "png_davis.bin": mask("seq", 0, label_map_png(8, 6, images["davis_0_255.png"]), "davis"),
        "png_rellis.bin": mask("seq", 1, label_map_png(8, 6, images["rellis_ids.png"]), "rellis"),
        "png_wrong_size.bin": mask("seq", 2, label_map_png(9, 6, images["grey_ids.png"]), "davis"),
        "rle_davis.bin": mask("seq", 3, label_map_rle(8, 6, [0, 1, 0], [10, 30, 8]), "davis"),
        "rle_short.bin": mask("seq", 4, label_map_rle(8, 6, [0, 1], [10, 30]), "rugd"),
        "rle_huge.bin": mask("seq", 5, label_map_rle(16384, 8192, [0], [16384 * 8192]), "davis"),
        "unknown_ontology.bin": mask("seq", 6, label_map_png(8, 6, images["grey_ids.png"]), "/etc/passwd"),
    })


if __name__ == "__main__":
    main()
