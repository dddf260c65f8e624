#!/usr/bin/env python3
"""The parameter ids of the endpoint announcements (SEDP) in a packet capture.

    sedp_pids.py CAPTURE.pcap TOPIC_PREFIX

Reads a classic pcap file (tcpdump -w, on the loopback interface: Ethernet framing), finds the
RTPS messages in its UDP datagrams, and in them the DATA submessages of the SEDP publications
and subscriptions writers (entity ids 0x000003c2, 0x000004c2), whose payload is a parameter
list (PL_CDR). Prints, per RTPS vendor, how many announcements of topics below TOPIC_PREFIX it
saw and which parameter ids they carried. Exits 1 if a Fast DDS (vendor 1.15) announcement
of such a topic carries PID_TYPE_INFORMATION (0x0075), PID_TYPE_OBJECTV1 (0x0072) or
PID_TYPE_IDV1 (0x0069), or if it found no such announcement at all (then it proves nothing);
else 0."""
import struct
import sys

SEDP_WRITERS = {b"\x00\x00\x03\xc2": "publication", b"\x00\x00\x04\xc2": "subscription"}
PID_SENTINEL, PID_TOPIC_NAME, PID_TYPE_NAME = 0x0001, 0x0005, 0x0007
FORBIDDEN = {0x0075: "TYPE_INFORMATION", 0x0072: "TYPE_OBJECTV1", 0x0069: "TYPE_IDV1"}
VENDORS = {b"\x01\x0f": "eProsima Fast DDS", b"\x01\x10": "Eclipse Cyclone DDS"}


def udp_payloads(path):
    with open(path, "rb") as f:
        data = f.read()
    magic = data[:4]
    if magic in (b"\xd4\xc3\xb2\xa1", b"\x4d\x3c\xb2\xa1"):
        endian = "<"
    elif magic in (b"\xa1\xb2\xc3\xd4", b"\xa1\xb2\x3c\x4d"):
        endian = ">"
    else:
        raise SystemExit("%s: not a classic pcap file (magic %s)" % (path, magic.hex()))
    linktype = struct.unpack(endian + "I", data[20:24])[0]
    if linktype != 1:
        raise SystemExit("%s: link type %d, expected 1 (Ethernet, tcpdump -i lo)" % (path, linktype))
    off = 24
    while off + 16 <= len(data):
        incl = struct.unpack(endian + "I", data[off + 8:off + 12])[0]
        frame = data[off + 16:off + 16 + incl]
        off += 16 + incl
        if len(frame) < 14 + 20 or frame[12:14] != b"\x08\x00":
            continue
        ip = frame[14:]
        ihl = (ip[0] & 0x0F) * 4
        frag = struct.unpack(">H", ip[6:8])[0]
        if ip[9] != 17 or frag & 0x3FFF:  # UDP, not a fragment
            continue
        yield ip[ihl + 8:]


def parameters(payload):
    """(pid, value) of a PL_CDR payload (2-byte encapsulation id, 2 bytes options)."""
    if len(payload) < 4 or payload[0] != 0 or payload[1] not in (2, 3):
        return
    e = "<" if payload[1] == 3 else ">"
    off = 4
    while off + 4 <= len(payload):
        pid, length = struct.unpack(e + "HH", payload[off:off + 4])
        if pid == PID_SENTINEL:
            return
        yield pid & 0x3FFF, payload[off + 4:off + 4 + length], e
        off += 4 + length


def announcements(path):
    """(vendor, kind, topic, set of pids) of every SEDP DATA submessage."""
    for msg in udp_payloads(path):
        if len(msg) < 20 or msg[:4] != b"RTPS":
            continue
        vendor = VENDORS.get(msg[6:8], msg[6:8].hex())
        off = 20
        while off + 4 <= len(msg):
            sid, flags = msg[off], msg[off + 1]
            e = "<" if flags & 1 else ">"
            length = struct.unpack(e + "H", msg[off + 2:off + 4])[0]
            body = msg[off + 4:] if length == 0 else msg[off + 4:off + 4 + length]
            off = len(msg) if length == 0 else off + 4 + length
            if sid != 0x15 or len(body) < 20 or body[8:12] not in SEDP_WRITERS:
                continue
            to_qos = struct.unpack(e + "H", body[2:4])[0]
            p = 4 + to_qos
            if flags & 0x02:  # inline QoS: skip its parameter list
                while p + 4 <= len(body):
                    pid, plen = struct.unpack(e + "HH", body[p:p + 4])
                    p += 4 + plen
                    if pid == PID_SENTINEL:
                        break
            if not flags & 0x04:  # no data (a dispose)
                continue
            pids = set()
            topic = None
            for pid, value, pe in parameters(body[p:]):
                pids.add(pid)
                if pid == PID_TOPIC_NAME and len(value) >= 4:
                    n = struct.unpack(pe + "I", value[:4])[0]
                    topic = value[4:4 + n].rstrip(b"\x00").decode("ascii", "replace")
            yield vendor, SEDP_WRITERS[body[8:12]], topic, pids


def main(argv):
    if len(argv) != 3:
        print(__doc__)
        return 2
    prefix = argv[2].rstrip("/") + "/"
    seen = {}
    bad = []
    for vendor, kind, topic, pids in announcements(argv[1]):
        if topic is None or not topic.startswith(prefix):
            continue
        entry = seen.setdefault(vendor, {"count": 0, "pids": set(), "topics": set()})
        entry["count"] += 1
        entry["pids"] |= pids
        entry["topics"].add(topic)
        if vendor == VENDORS[b"\x01\x0f"]:
            for pid in sorted(pids & set(FORBIDDEN)):
                bad.append("%s %s of %s carries PID 0x%04x (%s)" % (vendor, kind, topic, pid,
                                                                 FORBIDDEN[pid]))
    for vendor, entry in sorted(seen.items()):
        print("%s: %d endpoint announcements of %d topics below %s; PIDs %s" %
              (vendor, entry["count"], len(entry["topics"]), prefix,
               " ".join("0x%04x" % p for p in sorted(entry["pids"]))))
    for line in sorted(set(bad)):
        print("FAIL:", line)
    if VENDORS[b"\x01\x0f"] not in seen:
        print("FAIL: no Fast DDS endpoint announcement of a topic below %s in %s" % (prefix, argv[1]))
        return 1
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
