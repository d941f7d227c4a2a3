#!/usr/bin/env python3
"""Independent check of a ground-station recording: read it with the Python `mcap` package
with chunk CRCs validated, validate every message against its channel's JSON Schema with the
`jsonschema` package, and print {"messages": N, "per_topic": {...}} as JSON. Exit 1 on the first
problem. Usage: check_recording.py FILE.mcap"""

import json
import sys

import jsonschema
from mcap.reader import make_reader


def main(path):
    validators = {}
    per_topic = {}
    total = 0
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            sys.exit(f"{path}: no summary statistics")
        for schema, channel, message in reader.iter_messages():
            if schema is None or schema.encoding != "jsonschema":
                sys.exit(f"{channel.topic}: no JSON Schema")
            if channel.message_encoding != "json":
                sys.exit(f"{channel.topic}: message encoding {channel.message_encoding}")
            v = validators.get(schema.id)
            if v is None:
                doc = json.loads(schema.data)
                cls = jsonschema.validators.validator_for(doc)
                cls.check_schema(doc)
                v = validators[schema.id] = cls(doc)
            try:
                v.validate(json.loads(message.data))
            except jsonschema.ValidationError as e:
                sys.exit(f"{channel.topic} ({schema.name}) message {message.sequence}: {e.message}")
            per_topic[channel.topic] = per_topic.get(channel.topic, 0) + 1
            total += 1
        if summary.statistics.message_count != total:
            sys.exit(f"summary says {summary.statistics.message_count} messages, read {total}")
    print(json.dumps({"messages": total, "per_topic": per_topic}))


if __name__ == "__main__":
    main(sys.argv[1])
