#!/usr/bin/env python3
"""Independent check of a rotortwin MCAP recording with the PyPI `mcap` reader.

Prints one JSON object: message count per topic, the schema and message
encodings of each channel, the metadata records and the attachments (name,
size). Used by tests/it/mcap_python.rs; `pip install mcap==1.6.0` (.ci/run does).
"""
import json
import sys

from mcap.reader import make_reader


def decode_protobuf(schema, data):
    """Decodes a payload with the recorded FileDescriptorSet (needs the
    `protobuf` package); returns its metric names, or None without it."""
    try:
        from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    except ImportError:
        return None
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    msg = cls.FromString(data)
    return {"metrics": [m.name for m in msg.metrics], "seq": msg.seq}


def main(path: str) -> None:
    out = {"topics": {}, "channels": {}, "metadata": {}, "attachments": []}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            out["topics"][channel.topic] = out["topics"].get(channel.topic, 0) + 1
            out["channels"][channel.topic] = {
                "message_encoding": channel.message_encoding,
                "schema_name": schema.name if schema else None,
                "schema_encoding": schema.encoding if schema else None,
            }
            out.setdefault("first_payload_len", len(message.data))
            if schema is not None and schema.encoding == "protobuf" and "decoded" not in out:
                out["decoded"] = decode_protobuf(schema, message.data)
        for m in reader.iter_metadata():
            out["metadata"][m.name] = dict(m.metadata)
        for a in reader.iter_attachments():
            out["attachments"].append({"name": a.name, "media_type": a.media_type, "len": len(a.data)})
        summary = reader.get_summary()
        out["message_count"] = summary.statistics.message_count if summary and summary.statistics else None
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1])
