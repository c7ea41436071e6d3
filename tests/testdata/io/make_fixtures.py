#!/usr/bin/python3
"""Writes the small weight-file fixtures of tests/core/io (a few KB each).

Run from anywhere with Debian's interpreter and packages (python3-torch,
python3-numpy), never needed by CI: the outputs are committed.

    /usr/bin/python3 tests/testdata/io/make_fixtures.py

Tensor values follow formulas the C++ tests recompute:
  Value(i) = (((i * 37) % 101) - 50) / 16   for floating tensors
             (exact in float16 and bfloat16),
  Int(i)   = ((i * 37) % 101) - 50           for signed integer tensors,
  Byte(i)  = (i * 7) % 256, Bool(i) = i % 3 == 0,
with i the element's index in C order, and for a tensor saved as
`Value(numel) + offset` every value shifted by that offset.
"""
import argparse
import collections
import json
import os
import struct
import zipfile

import numpy as np
import torch

OUT = os.path.dirname(os.path.abspath(__file__))


def value(shape, offset=0.0, dtype=np.float32):
    n = int(np.prod(shape)) if len(shape) else 1
    i = np.arange(n, dtype=np.int64)
    return ((((i * 37) % 101) - 50) / 16.0 + offset).astype(dtype).reshape(shape)


def integer(shape, dtype):
    n = int(np.prod(shape))
    i = np.arange(n, dtype=np.int64)
    return (((i * 37) % 101) - 50).astype(dtype).reshape(shape)


def path(name):
    return os.path.join(OUT, name)


# --- .npy -------------------------------------------------------------------
def write_npy():
    # float32 C order with assorted ranks: the C++ writer must match byte for
    # byte (header padding included).
    for name, shape in [("scalar", ()), ("5", (5,)), ("2x3", (2, 3)),
                        ("2x3x4", (2, 3, 4)), ("0x3", (0, 3)),
                        ("1x2x3x1x2x1x1", (1, 2, 3, 1, 2, 1, 1)),
                        ("11x1", (11, 1))]:
        np.save(path(f"npy_f32_{name}.npy"), value(shape))
    shape = (2, 3)
    for descr, array in [("f8", value(shape, dtype=np.float64)),
                         ("f2", value(shape, dtype=np.float16)),
                         ("i8", integer(shape, np.int64)),
                         ("i4", integer(shape, np.int32)),
                         ("i2", integer(shape, np.int16)),
                         ("i1", integer(shape, np.int8)),
                         ("u1", ((np.arange(6) * 7) % 256).astype(np.uint8).reshape(shape)),
                         ("b1", (np.arange(6) % 3 == 0).reshape(shape))]:
        np.save(path(f"npy_{descr}_2x3.npy"), array)
    np.save(path("npy_fortran_2x3x4.npy"), np.asfortranarray(value((2, 3, 4))))
    np.save(path("npy_big_endian.npy"), value((2, 3)).astype(">f4"))
    for version in [(2, 0), (3, 0)]:
        with open(path(f"npy_v{version[0]}_2x3.npy"), "wb") as f:
            np.lib.format.write_array(f, value((2, 3)), version=version)


# --- safetensors, written by hand (the package is not in Debian) -------------
def write_safetensors():
    shape = (2, 3)
    f32 = value(shape)
    bf16_bits = (f32.view(np.uint32) >> 16).astype(np.uint16)
    tensors = collections.OrderedDict([
        ("a.f32", ("F32", f32)),
        ("b.f16", ("F16", value(shape, dtype=np.float16))),
        ("c.bf16", ("BF16", bf16_bits)),
        ("d.f64", ("F64", value(shape, dtype=np.float64))),
        ("e.i64", ("I64", integer(shape, np.int64))),
        ("f.i32", ("I32", integer(shape, np.int32))),
        ("g.i16", ("I16", integer(shape, np.int16))),
        ("h.i8", ("I8", integer(shape, np.int8))),
        ("i.u8", ("U8", ((np.arange(6) * 7) % 256).astype(np.uint8).reshape(shape))),
        ("j.bool", ("BOOL", (np.arange(6) % 3 == 0).reshape(shape))),
        ("k.scalar", ("F32", value(()))),
        ("l.empty", ("F32", np.zeros((0, 4), np.float32))),
        ("blocks.0.attn.qkv.weight", ("F32", value((12, 4), 1.0))),
    ])
    header = {"__metadata__": {"format": "pt"}}
    blob = b""
    for name, (dtype, array) in tensors.items():
        data = np.ascontiguousarray(array).tobytes()
        header[name] = {"dtype": dtype, "shape": list(array.shape),
                        "data_offsets": [len(blob), len(blob) + len(data)]}
        blob += data
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    with open(path("model.safetensors"), "wb") as f:
        f.write(struct.pack("<Q", len(text)) + text + blob)


# --- torch .pth ---------------------------------------------------------------
def t(shape, offset=0.0, dtype=torch.float32):
    return torch.from_numpy(value(shape, offset)).to(dtype)


def vit_like(prefix, offset):
    return collections.OrderedDict([
        (prefix + "cls_token", t((1, 1, 4), offset)),
        (prefix + "pos_embed", t((1, 5, 4), offset)),
        (prefix + "patch_embed.proj.weight", t((4, 3, 2, 2), offset)),
        (prefix + "blocks.0.attn.qkv.weight", t((12, 4), offset)),
        (prefix + "blocks.0.attn.qkv.bias", t((12,), offset)),
        (prefix + "norm.weight", t((4,), offset)),
    ])


def write_torch():
    # A bare backbone state_dict, as nn.Module.state_dict() returns it
    # (an OrderedDict with _metadata).
    module = torch.nn.Linear(4, 3)
    with torch.no_grad():
        module.weight.copy_(t((3, 4)))
        module.bias.copy_(t((3,), 2.0))
    state = module.state_dict()
    state.update(vit_like("", 0.0))
    torch.save(state, path("state_dict.pth"))

    # A DINO training checkpoint (main_dino.py's save_dict).
    teacher = vit_like("backbone.", 0.0)
    teacher["head.mlp.0.weight"] = t((3, 4), 0.0)
    student = vit_like("module.backbone.", 1.0)
    student["module.head.mlp.0.weight"] = t((3, 4), 1.0)
    args = argparse.Namespace(arch="vit_tiny", patch_size=8, lr=0.0005,
                              out_dim=65536, norm_last_layer=True,
                              momentum_teacher=0.996, warmup_teacher_temp_epochs=0,
                              data_path="/path/to/imagenet", big=2 ** 70,
                              negative=-123456789, crops=(0.4, 1.0), tags={"a"})
    optimizer = {"state": {0: {"step": 3, "exp_avg": t((12, 4), 5.0)}},
                 "param_groups": [{"lr": 0.1, "params": [0, 1], "betas": (0.9, 0.999)}]}
    checkpoint = {"student": student, "teacher": teacher, "optimizer": optimizer,
                  "epoch": 100, "args": args, "dino_loss": {"center": t((1, 3))},
                  "fp16_scaler": None, "note": b"\x00\x01bytes"}
    torch.save(checkpoint, path("dino_checkpoint.pth"))

    # Every storage dtype, plus an nn.Parameter (_rebuild_parameter).
    dtypes = collections.OrderedDict([
        ("f32", t((2, 3))),
        ("f16", t((2, 3), dtype=torch.float16)),
        ("bf16", t((2, 3), dtype=torch.bfloat16)),
        ("f64", t((2, 3), dtype=torch.float64)),
        ("i64", torch.from_numpy(integer((2, 3), np.int64))),
        ("i32", torch.from_numpy(integer((2, 3), np.int32))),
        ("i16", torch.from_numpy(integer((2, 3), np.int16))),
        ("i8", torch.from_numpy(integer((2, 3), np.int8))),
        ("u8", torch.from_numpy(((np.arange(6) * 7) % 256).astype(np.uint8).reshape(2, 3))),
        ("bool", torch.from_numpy((np.arange(6) % 3 == 0).reshape(2, 3))),
        ("param", torch.nn.Parameter(t((2, 3), 3.0))),
    ])
    torch.save(dtypes, path("dtypes.pth"))

    # Views share one storage: strides, offsets, stride 0, a scalar, empty.
    base = t((4, 6))
    views = collections.OrderedDict([
        ("base", base),
        ("transposed", base.t()),
        ("slice", base[1:3, 2:5]),
        ("every_other", base[:, ::2]),
        ("expanded", t((3,)).expand(4, 3)),
        ("scalar", torch.tensor(2.5)),
        ("empty", torch.zeros(0, 3)),
        ("half_transposed", t((3, 2), dtype=torch.float16).t()),
    ])
    assert not views["transposed"].is_contiguous()
    torch.save(views, path("views.pth"))

    torch.save(dtypes, path("legacy.pth"), _use_new_zipfile_serialization=False)


# --- hand-crafted torch archives with inconsistent tensor records -------------
class FakeStorage:
    def __init__(self, storage_type, key, numel):
        self.storage_type, self.key, self.numel = storage_type, key, numel


class FakeTensor:
    """Pickles as torch does, with whatever offset/size/stride it is given."""

    def __init__(self, storage, offset, size, stride):
        self.args = (storage, offset, size, stride)

    def __reduce__(self):
        return (torch._utils._rebuild_tensor_v2,
                self.args + (False, collections.OrderedDict()))


def write_crafted(name, tensors, byteorder=b"little"):
    import io
    import pickle

    class Pickler(pickle.Pickler):
        def persistent_id(self, obj):
            if isinstance(obj, FakeStorage):
                return ("storage", obj.storage_type, obj.key, "cpu", obj.numel)
            return None

    buffer = io.BytesIO()
    Pickler(buffer, protocol=2).dump(collections.OrderedDict(tensors))
    with zipfile.ZipFile(path(name + ".pth"), "w", zipfile.ZIP_STORED) as z:
        def add(entry, data):
            z.writestr(zipfile.ZipInfo(f"{name}/{entry}", date_time=(2020, 1, 1, 0, 0, 0)), data)
        add("data.pkl", buffer.getvalue())
        add("byteorder", byteorder)
        add("data/0", value((12,)).tobytes())


def write_crafted_archives():
    storage = FakeStorage(torch.FloatStorage, "0", 12)
    # Valid: a column-major (3, 4) view and a (2, 2) window at offset 5.
    write_crafted("crafted_ok", [("column_major", FakeTensor(storage, 0, (3, 4), (1, 3))),
                                 ("window", FakeTensor(storage, 5, (2, 2), (4, 1)))])
    bad = {
        "past_end": FakeTensor(storage, 2, (3, 4), (4, 1)),
        "negative_stride": FakeTensor(storage, 11, (3,), (-1,)),
        "rank_mismatch": FakeTensor(storage, 0, (3, 4), (4,)),
        "overflow": FakeTensor(storage, 0, (2 ** 62, 2 ** 62), (1, 1)),
        "complex": FakeTensor(FakeStorage(torch.ComplexFloatStorage, "0", 6), 0, (6,), (1,)),
        "numel_mismatch": FakeTensor(FakeStorage(torch.FloatStorage, "0", 13), 0, (13,), (1,)),
        "not_an_int": FakeTensor(storage, 0.5, (12,), (1,)),
    }
    for key, tensor in bad.items():
        write_crafted("crafted_" + key, [("good", FakeTensor(storage, 0, (12,), (1,))),
                                         (key, tensor)])
    write_crafted("crafted_big_endian", [("good", FakeTensor(storage, 0, (12,), (1,)))],
                  byteorder=b"big")


# --- plain pickles of protocols 2, 4 and 5 (tests/core/io/pickle_test.cc) ----
def write_pickles():
    import pickle
    shared = [7, 8]
    obj = {"int": 1, "neg": -5, "i16": 40000, "i32": -2 ** 31, "long": -2 ** 40,
           "huge": 2 ** 70, "float": 1.5, "str": "h\u00e9llo", "bytes": b"xy",
           "tuple": (1, 2, 3, 4), "pair": (1, 2), "nested": [1, [2]],
           "set": {1}, "frozen": frozenset({2}),
           "ordered": collections.OrderedDict([("x", 1), ("y", 2)]),
           "namespace": argparse.Namespace(x=1), "none": None, "true": True,
           "false": False, "shared_a": shared, "shared_b": shared}
    for protocol in (2, 4, 5):
        with open(path(f"protocol{protocol}.pkl"), "wb") as f:
            pickle.dump(obj, f, protocol=protocol)


def rewrite_zip(source, target, compress=False, zip64=False, edit=None):
    """Copies a torch archive, deflating its entries, forcing ZIP64 records,
    or passing the (name, bytes) list through `edit` first."""
    with zipfile.ZipFile(source) as src:
        entries = [(info.filename, src.read(info)) for info in src.infolist()]
    if edit is not None:
        entries = edit(entries)
    if not zip64:
        with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED if compress
                             else zipfile.ZIP_STORED) as dst:
            for name, data in entries:
                # A fixed timestamp keeps regenerated fixtures byte-identical.
                dst.writestr(zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0)),
                             data, zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED)
        return
    # Hand-written ZIP64: every size and offset saturated in the 32-bit fields
    # and carried in the 0x0001 extra field, plus ZIP64 end records.
    out = b""
    central = b""
    for name, data in entries:
        name_bytes = name.encode()
        crc = zipfile.crc32(data)
        offset = len(out)
        local_extra = struct.pack("<HHQQ", 1, 16, len(data), len(data))
        out += struct.pack("<IHHHHHIIIHH", 0x04034b50, 45, 0, 0, 0, 0, crc,
                           0xFFFFFFFF, 0xFFFFFFFF, len(name_bytes), len(local_extra))
        out += name_bytes + local_extra + data
        extra = struct.pack("<HHQQQ", 1, 24, len(data), len(data), offset)
        central += struct.pack("<IHHHHHHIIIHHHHHII", 0x02014b50, 45, 45, 0, 0, 0, 0,
                                crc, 0xFFFFFFFF, 0xFFFFFFFF, len(name_bytes),
                                len(extra), 0, 0, 0, 0, 0xFFFFFFFF)
        central += name_bytes + extra
    directory_offset = len(out)
    out += central
    zip64_end_offset = len(out)
    out += struct.pack("<IQHHIIQQQQ", 0x06064b50, 44, 45, 45, 0, 0, len(entries),
                       len(entries), len(central), directory_offset)
    out += struct.pack("<IIQI", 0x07064b50, 0, zip64_end_offset, 1)
    out += struct.pack("<IHHHHIIH", 0x06054b50, 0, 0, 0xFFFF, 0xFFFF, 0xFFFFFFFF,
                       0xFFFFFFFF, 0)
    with open(target, "wb") as f:
        f.write(out)


def main():
    write_npy()
    write_pickles()
    write_safetensors()
    write_torch()
    write_crafted_archives()
    rewrite_zip(path("state_dict.pth"), path("state_dict_deflated.pth"), compress=True)
    rewrite_zip(path("state_dict.pth"), path("state_dict_zip64.pth"), zip64=True)
    # Broken archives (valid ZIPs, CRCs correct): a storage entry missing, and
    # one storage 4 bytes short of what the pickle says.
    rewrite_zip(path("state_dict.pth"), path("state_dict_missing_storage.pth"),
                edit=lambda es: [(n, d) for n, d in es if n != "state_dict/data/1"])
    rewrite_zip(path("state_dict.pth"), path("state_dict_short_storage.pth"),
                edit=lambda es: [(n, d[:-4] if n == "state_dict/data/1" else d)
                                 for n, d in es])
    # Sanity: Python's own zipfile reads the hand-written ZIP64 archive.
    with zipfile.ZipFile(path("state_dict_zip64.pth")) as z:
        assert z.testzip() is None
    reloaded = torch.load(path("state_dict_zip64.pth"))
    assert torch.equal(reloaded["pos_embed"], t((1, 5, 4)))


if __name__ == "__main__":
    main()
