"""Independent check: decode a recording with the official Python mcap + mcap-protobuf-support.

Usage: read_mcap.py FILE (seeking|stream)
Prints JSON: per topic the message count, the schema name, the decoded Python type name, and
per-message checksums of numeric fields (sum of every float/int in the decoded message) so the
Rust test can compare values, not just counts.
"""
import json
import math
import sys

from mcap.reader import NonSeekingReader, make_reader
from mcap_protobuf.decoder import DecoderFactory


def numeric_sum(msg):
    """Sum of every numeric scalar in a protobuf message, recursively (strings and bytes: length)."""
    total = 0.0
    for field, value in msg.ListFields():
        repeated = field.is_repeated if hasattr(field, "is_repeated") else field.label == field.LABEL_REPEATED
        items = value if repeated else [value]
        for v in items:
            if field.type == field.TYPE_MESSAGE:
                total += numeric_sum(v)
            elif isinstance(v, (bytes, str)):
                total += len(v)
            elif isinstance(v, bool):
                total += int(v)
            else:
                total += float(v)
    return total


def main():
    path, mode = sys.argv[1], sys.argv[2]
    topics = {}
    error = None
    with open(path, "rb") as f:
        if mode == "seeking":
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            it = reader.iter_decoded_messages(log_time_order=False)
        else:
            reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
            it = reader.iter_decoded_messages(log_time_order=False)
        try:
            for schema, channel, message, decoded in it:
                t = topics.setdefault(
                    channel.topic,
                    {"count": 0, "schema": schema.name, "type": type(decoded).DESCRIPTOR.full_name, "sums": [], "times": []},
                )
                t["count"] += 1
                s = numeric_sum(decoded)
                t["sums"].append(s if math.isfinite(s) else None)
                t["times"].append(message.log_time)
        except Exception as e:  # a truncated file ends with an exception after its complete chunks
            error = f"{type(e).__name__}: {e}"[:200]
    print(json.dumps({"topics": topics, "error": error}))


main()
