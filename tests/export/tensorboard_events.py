"""Read TensorBoard event files back (scalars only) with tensorboardX's own protobufs."""

from __future__ import annotations

import struct
from collections import defaultdict
from pathlib import Path


def read_scalars(folder: Path) -> dict[str, list[tuple[int, float]]]:
    """tag → [(step, value)] of every scalar in the event files of ``folder`` (rounded to
    float32 precision as stored)."""
    from tensorboardX.proto import event_pb2

    out: dict[str, list[tuple[int, float]]] = defaultdict(list)
    for path in sorted(folder.glob("events.out.tfevents.*")):
        data = path.read_bytes()
        pos = 0
        while pos < len(data):
            (length,) = struct.unpack("<Q", data[pos : pos + 8])
            record = data[pos + 12 : pos + 12 + length]  # after the length and its CRC
            pos += 12 + length + 4  # and the record's CRC
            event = event_pb2.Event()
            event.ParseFromString(record)
            for value in event.summary.value:
                out[value.tag].append((int(event.step), round(float(value.simple_value), 6)))
    return dict(out)
