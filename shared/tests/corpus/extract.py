#!/usr/bin/env python3
"""Seed the decoder fuzz corpus from a real recording.

    python3 shared/tests/corpus/extract.py RECORDING.mcap

writes shared/tests/corpus/{kind}/{n}.json: for every native channel schema (`fleet.{kind}`),
the first, a middle and the last payload of its busiest channel, and of every other channel
its first (so commands, replies and heartbeats of each name are in). The corpus in the
repository came from `ground-station demo --vessels 2 --record DIR` driven through the API
(arm, remote, a gates mission, an e-stop and a refused drive), 30 s.
Needs the `mcap` package (tests/scripts/requirements.txt).
"""
import collections
import os
import sys

from mcap.reader import make_reader


def main(path):
    here = os.path.dirname(os.path.abspath(__file__))
    by_channel = collections.defaultdict(list)
    kinds = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for schema, channel, message in reader.iter_messages():
            if schema is None or not schema.name.startswith("fleet."):
                continue
            kinds[channel.topic] = schema.name[len("fleet."):]
            by_channel[channel.topic].append(message.data)
    picked = collections.defaultdict(list)
    for kind in sorted(set(kinds.values())):
        topics = sorted((t for t in kinds if kinds[t] == kind), key=lambda t: -len(by_channel[t]))
        busiest = by_channel[topics[0]]
        chosen = [busiest[0], busiest[len(busiest) // 2], busiest[-1]]
        chosen += [by_channel[t][0] for t in topics[1:]]
        for data in chosen:
            if data not in picked[kind]:
                picked[kind].append(data)
    for kind, payloads in picked.items():
        os.makedirs(os.path.join(here, kind), exist_ok=True)
        for n, data in enumerate(payloads):
            with open(os.path.join(here, kind, f"{n}.json"), "wb") as out:
                out.write(data)
        print(f"{kind}: {len(payloads)}")


if __name__ == "__main__":
    main(sys.argv[1])
