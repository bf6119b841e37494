"""A third party on the link, as its own OS process: sends prepared datagrams, reports replies.

    python -m tests.intruder PLAN.json

PLAN: {"target": [host, port], "datagrams": [hex, ...], "interval": s between datagrams,
"listen": s to keep listening after the last one, "hello": hex sent first (optional),
"ports": how many sockets (ports) of its own it sends from in turn (default 1)}.
Prints one JSON line: {"sent": n, "received": {message type: count}, "acks": [[command,
result], ...], "acks_to": [[command, result, target system], ...], "bytes_in": n,
"bytes_by_type": {message type: bytes}}. The tests build the
datagrams (pymavlink, in the test process); this process only puts them on the wire from its
own sockets and ports, the way a second ground station or an attacker on the network would.
"""

from __future__ import annotations

import json
import select
import socket
import sys
import time
from collections import Counter
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

import link  # noqa: F401  (MAVLINK20 before pymavlink)


def main(plan_path: str) -> int:
    plan = json.loads(Path(plan_path).read_text())
    target = (plan["target"][0], int(plan["target"][1]))
    interval = float(plan.get("interval", 0.001))
    datagrams = [bytes.fromhex(h) for h in plan["datagrams"]]
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    received: Counter[str] = Counter()
    acks: list[list[int]] = []
    acks_to: list[list[int]] = []  # with the system id each answers
    by_type: Counter[str] = Counter()
    bytes_in = 0
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(int(plan.get("ports", 1)))]
    for s in socks:
        s.setblocking(False)

    def drain(until: float) -> None:
        nonlocal bytes_in
        while (left := until - time.monotonic()) > 0:
            readable = select.select(socks, [], [], left)[0]
            if not readable:
                return
            for sock in readable:
                for _ in range(10_000):
                    try:
                        data, _ = sock.recvfrom(65535)
                    except (BlockingIOError, ConnectionRefusedError):
                        break
                    bytes_in += len(data)
                    for msg in parser.parse_buffer(data) or []:
                        received[msg.get_type()] += 1
                        by_type[msg.get_type()] += len(msg.get_msgbuf())
                        if msg.get_type() == "COMMAND_ACK":
                            acks.append([msg.command, msg.result])
                            acks_to.append([msg.command, msg.result, msg.target_system])
                    parser.buf, parser.buf_index, parser.expected_length = bytearray(), 0, 8

    sent = 0
    if plan.get("hello"):
        socks[0].sendto(bytes.fromhex(plan["hello"]), target)
        drain(time.monotonic() + 0.05)
    for i, data in enumerate(datagrams):
        try:
            socks[i % len(socks)].sendto(data, target)
            sent += 1
        except (BlockingIOError, ConnectionRefusedError):
            pass
        drain(time.monotonic() + interval)
    drain(time.monotonic() + float(plan.get("listen", 0.2)))
    print(json.dumps({"sent": sent, "received": dict(received), "acks": acks, "acks_to": acks_to,
                      "bytes_in": bytes_in, "bytes_by_type": dict(by_type)}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
