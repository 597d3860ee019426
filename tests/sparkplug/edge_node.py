"""A Sparkplug B 3.0 edge node written on a third-party client (pysparkplug
0.6.1, PyPI; .ci/run installs it), to drive rotortwin in
tests/it/sparkplug_host.rs. Everything on the wire is pysparkplug's encoding;
only the order of events is ours.

Usage: edge_node.py PORT HOST_ID REPORT.json

One edge node `bs951-01` in group `plant`, one device `A302-0018` (an
A302 at 2560 Hz, 256-sample blocks of a 600 Hz tone, 2 m/s^2, on x):

  1. NBIRTH (bdSeq 0; its NDEATH is the will), DBIRTH declaring every metric
     with an alias and a datatype.
  2. 32 blocks with names and no datatypes (as Sparkplug 3.0 DDATA should
     be), 32 by alias only; all with t0_ns.
  3. DDEATH, then 4 blocks by alias only: their aliases died with the
     device, so rotortwin refuses them and asks for a rebirth (NCMD
     Node Control/Rebirth), which we answer with NBIRTH and DBIRTH.
  4. 40 blocks by alias only WITHOUT t0_ns, the payload timestamp (the
     send time, ms, with 0-2 ms of jitter) as the only clock.
  5. After the rebirth interval, one payload seq skipped: rotortwin asks
     for a rebirth again; we answer it.
  6. A clean disconnect: NDEATH.

The report says what was published, by message type, and what came back.
"""

import json
import math
import random
import struct
import sys
import threading
import time

import pysparkplug as sp

PORT, HOST_ID, REPORT = int(sys.argv[1]), sys.argv[2], sys.argv[3]
GROUP, EDGE, DEVICE = "plant", "bs951-01", "A302-0018"
FS, N, TONE_HZ, AMP = 2560.0, 256, 600.0, 2.0
T0_NS = 1_700_000_000_000_000_000
NAMES = [
    ("accel/x", sp.DataType.FLOAT_ARRAY),
    ("fs_hz", sp.DataType.DOUBLE),
    ("block_seq", sp.DataType.UINT64),
    ("t0_ns", sp.DataType.INT64),
    ("unit", sp.DataType.STRING),
]
ALIAS = {name: i + 1 for i, (name, _) in enumerate(NAMES)}
DTYPE = dict(NAMES)

published = {"NBIRTH": 0, "DBIRTH": 0, "DDATA": 0, "DDEATH": 0, "NDEATH": 0}
report = {"published": published, "ncmd_rebirths": 0, "state": None}
rebirth = threading.Event()
state_seen = threading.Event()
seq = 0


def next_seq():
    global seq
    s = seq
    seq = (seq + 1) % 256
    return s


def samples(block):
    return tuple(AMP * math.sin(2 * math.pi * TONE_HZ * (block * N + i) / FS) for i in range(N))


def metric(name, value, by_alias, with_name=True):
    return sp.Metric(
        timestamp=None,
        name=name if with_name else None,
        datatype=DTYPE[name],
        value=value,
        alias=ALIAS[name] if by_alias else None,
    )


def topic(kind, device=None):
    return sp.Topic(message_type=kind, group_id=GROUP, edge_node_id=EDGE, device_id=device)


def publish(kind, payload, device=None, include_dtypes=False):
    client.publish(
        sp.Message(topic=topic(kind, device), payload=payload, qos=sp.QoS.AT_MOST_ONCE, retain=False),
        include_dtypes=include_dtypes,
    )
    published[kind.name] += 1


def bd_seq_metric():
    return sp.Metric(timestamp=None, name="bdSeq", datatype=sp.DataType.INT64, value=0)


def births():
    """NBIRTH (seq 0) and DBIRTH: a fresh numbering and every alias."""
    global seq
    seq = 0
    publish(sp.MessageType.NBIRTH, sp.NBirth(timestamp=sp.get_current_timestamp(), seq=next_seq(),
                                             metrics=(bd_seq_metric(),)), include_dtypes=True)
    declared = tuple(
        sp.Metric(timestamp=None, name=n, datatype=dt, value=v, alias=ALIAS[n])
        for (n, dt), v in zip(NAMES, [(0.0,), FS, 0, 0, "m/s2"])
    )
    publish(sp.MessageType.DBIRTH, sp.DBirth(timestamp=sp.get_current_timestamp(), seq=next_seq(),
                                             metrics=declared), device=DEVICE, include_dtypes=True)


def block(b, by_alias, with_name, t0=True, sent_ms=None, skip_seq=False):
    ms = [
        metric("accel/x", samples(b), by_alias, with_name),
        metric("fs_hz", FS, by_alias, with_name),
        metric("block_seq", b, by_alias, with_name),
    ]
    if t0:
        ms.append(metric("t0_ns", T0_NS + round(b * N / FS * 1e9), by_alias, with_name))
    if skip_seq:
        next_seq()
    ts = sent_ms if sent_ms is not None else sp.get_current_timestamp()
    publish(sp.MessageType.DDATA, sp.DData(timestamp=ts, seq=next_seq(), metrics=tuple(ms)), device=DEVICE)


def on_ncmd(_client, message):
    names = [m.name for m in message.payload.metrics]
    if "Node Control/Rebirth" in names:
        report["ncmd_rebirths"] += 1
        rebirth.set()


def on_state(_client, message):
    report["state"] = {"online": message.payload.online, "timestamp": message.payload.timestamp}
    state_seen.set()


def wait_rebirth(what):
    if not rebirth.wait(15):
        raise SystemExit(f"no rebirth request after {what}")
    rebirth.clear()
    births()


client = sp.Client()
client.set_will(sp.Message(topic=topic(sp.MessageType.NDEATH),
                           payload=sp.NDeath(timestamp=sp.get_current_timestamp(), bd_seq_metric=bd_seq_metric()),
                           qos=sp.QoS.AT_MOST_ONCE, retain=False))
client.connect("127.0.0.1", port=PORT, blocking=False)
time.sleep(0.5)
client.subscribe(topic(sp.MessageType.NCMD), sp.QoS.AT_LEAST_ONCE, on_ncmd)
client.subscribe(sp.Topic(message_type=sp.MessageType.STATE, sparkplug_host_id=HOST_ID), sp.QoS.AT_LEAST_ONCE, on_state)
state_seen.wait(5)
time.sleep(0.3)

births()
time.sleep(0.2)
for b in range(0, 32):
    block(b, by_alias=False, with_name=True)
for b in range(32, 64):
    block(b, by_alias=True, with_name=False)
time.sleep(0.5)

publish(sp.MessageType.DDEATH, sp.DDeath(timestamp=sp.get_current_timestamp(), seq=next_seq()), device=DEVICE)
first_request = time.monotonic()
for b in range(64, 68):
    block(b, by_alias=True, with_name=False)
wait_rebirth("the device's death")
time.sleep(0.3)

# No t0_ns: sent as each block completes, with a little jitter.
base_ms = sp.get_current_timestamp()
random.seed(7)
for k, b in enumerate(range(100, 140)):
    sent = base_ms + round((k + 1) * N / FS * 1e3) + random.randint(0, 2)
    block(b, by_alias=True, with_name=False, t0=False, sent_ms=sent)
time.sleep(0.5)

# A lost message, after the rebirth interval since the last request.
time.sleep(max(0.0, 10.5 - (time.monotonic() - first_request)))
block(200, by_alias=True, with_name=False, skip_seq=True)
wait_rebirth("a seq gap")
time.sleep(0.5)

publish(sp.MessageType.NDEATH, sp.NDeath(timestamp=sp.get_current_timestamp(), bd_seq_metric=bd_seq_metric()),
        include_dtypes=True)
time.sleep(0.3)
client.disconnect()
with open(REPORT, "w") as f:
    json.dump(report, f)
