#!/usr/bin/env python3
"""The trainer commands of docs/training.md, checked against the trainers.

monodepth2: the `python train.py ...` command is parsed by an argparse parser
built from the argument list of monodepth2's options.py
(tests/testdata/monodepth2/train_options.json names the commit it was read
at), with and without its optional `[--png]`, as monodepth2's own parser
would parse it: an unknown flag or a --split outside its choices fails.
Then the split it names must be the folder the `cp` line copies and the one
`transeg export --for monodepth` writes (kMonodepthSplit in
client/commands/training_export.h).

DINO: the torchrun line's --nproc_per_node and --batch_size_per_gpu (absent:
main_dino.py's default, 64) must be the numbers the export's small-export
warning assumes (kDinoGpus, kDinoBatchSizePerGpu).

Self-check: the command the docs gave before issue 18 (`--split transeg`)
must fail to parse, so this test can fail.
"""
import argparse
import json
import os
import re
import shlex
import sys

TYPES = {"str": str, "int": int, "float": float}


def monodepth2_parser(options_path):
    with open(options_path) as f:
        spec = json.load(f)
    parser = argparse.ArgumentParser(prog="monodepth2 train.py")
    for option in spec["options"]:
        kwargs = {}
        if "action" in option:
            kwargs["action"] = option["action"]
        else:
            kwargs["type"] = TYPES[option["type"]]
        for key in ("choices", "nargs", "default"):
            if key in option:
                kwargs[key] = option[key]
        parser.add_argument(option["flag"], **kwargs)
    return parser


def parses(parser, words):
    """The parsed namespace, or None after argparse reported the error."""
    try:
        return parser.parse_args(words)
    except SystemExit:
        return None


def code_blocks(markdown):
    return re.findall(r"```[a-z]*\n(.*?)```", markdown, re.S)


def command_lines(block):
    """The block's lines with backslash continuations joined."""
    return block.replace("\\\n", " ").splitlines()


def header_constant(header, name):
    match = re.search(name + r"(?:\[\])? = \"?([\w]+)\"?;", header)
    if match is None:
        sys.exit(f"FAIL: no {name} in client/commands/training_export.h")
    return match.group(1)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repo", required=True)
    args = parser.parse_args()
    repo = args.repo
    with open(os.path.join(repo, "docs/training.md")) as f:
        docs = f.read()
    with open(os.path.join(repo, "client/commands/training_export.h")) as f:
        header = f.read()
    monodepth2 = monodepth2_parser(
        os.path.join(repo, "tests/testdata/monodepth2/train_options.json"))
    failures = []

    train = [(block, line) for block in code_blocks(docs)
             for line in command_lines(block)
             if line.startswith("python train.py")]
    if len(train) != 1:
        sys.exit(f"FAIL: expected one `python train.py` line, found {len(train)}")
    block, line = train[0]
    words = shlex.split(line)[2:]
    optional = [w for w in words if w.startswith("[") and w.endswith("]")]
    required = [w for w in words if w not in optional]
    parsed = None
    for variant in (required, required + [w[1:-1] for w in optional]):
        parsed = parses(monodepth2, variant)
        if parsed is None:
            failures.append("monodepth2's options.py refuses: train.py " +
                            " ".join(variant))
    if parsed is not None:
        split = parsed.split
        exported = header_constant(header, "kMonodepthSplit")
        if split != exported:
            failures.append(f"--split {split} but the export writes "
                            f"splits/{exported}")
        copies = re.findall(r"DIR/splits/(\w+)/\S+", block)
        targets = re.findall(r"monodepth2/splits/(\w+)/", block)
        if not copies or set(copies) != {split} or targets != [split]:
            failures.append(f"the cp line copies {copies} into {targets}, "
                            f"not DIR/splits/{split} into monodepth2/splits/"
                            f"{split}")
        batch = header_constant(header, "kMonodepthBatchSize")
        if parsed.batch_size != int(batch):
            failures.append(f"--batch_size {parsed.batch_size}, but the export "
                            f"sizes its splits for {batch} by default")

    # The self-check: the old command must be refused.
    old = [w.replace("eigen_zhou", "transeg") for w in required]
    if parses(monodepth2, old) is not None:
        failures.append("the check accepts --split transeg: it cannot fail")

    dino = [line for block in code_blocks(docs) for line in command_lines(block)
            if "main_dino.py" in line and line.startswith("torchrun")]
    if len(dino) != 1:
        failures.append(f"expected one torchrun main_dino.py line, found "
                        f"{len(dino)}")
    else:
        gpus = re.search(r"--nproc_per_node[= ](\d+)", dino[0])
        batch = re.search(r"--batch_size_per_gpu[= ](\d+)", dino[0])
        if gpus is None or gpus.group(1) != header_constant(header,
                                                           "kDinoGpus"):
            failures.append("the DINO command's --nproc_per_node is not "
                            "kDinoGpus")
        if (batch.group(1) if batch else "64") != header_constant(
                header, "kDinoBatchSizePerGpu"):
            failures.append("the DINO command's --batch_size_per_gpu is not "
                            "kDinoBatchSizePerGpu")

    for failure in failures:
        print("FAIL:", failure)
    if failures:
        return 1
    print(f"ok: train.py {' '.join(words)} parses "
          f"with monodepth2's options.py")
    return 0


if __name__ == "__main__":
    sys.exit(main())
