#!/usr/bin/python3
"""Writes the deployment variants of the powerflex Fast DDS profiles from powerflex_profiles.xml.

Every variant is a complete profiles file that the processes take with `--qos FILE` (or
POWERFLEX_QOS_FILE): one participant profile named `powerflex_participant` (the name the
processes ask for) and the endpoint profiles of powerflex_profiles.xml, copied byte for byte,
so the variants cannot drift from the source. Only the participant and its transports differ:

  powerflex_one_machine.xml      UDPv4 on 127.0.0.1 only: the source's
                                 `powerflex_participant` (the default of every process)
  powerflex_lan.xml              UDPv4 on every interface, simple discovery (multicast): the
                                 source's `powerflex_participant_lan`
  powerflex_discovery_client.xml UDPv4 on every interface, discovery through a
                                 Fast DDS discovery server (CLIENT). The committed file points at
                                 127.0.0.1:11811, a placeholder that works on one machine; render
                                 a file for a real server with --discovery-server HOST:PORT.

No variant uses shared memory: in Fast DDS 2.9.1 its ports do not survive a process killed and
restarted (powerflex_profiles.xml says more), containers and pods do not share /dev/shm, and
loopback UDP with 4 MiB buffers delivered 1 MB samples about as fast (shared/FASTDDS_NOTES.md).
The client variant also drops it explicitly, should the source's participants use it again.

Usage:
  make_profiles.py                       rewrite the three committed variants next to the source
  make_profiles.py --check               exit 1 (naming the files) if a committed variant is stale
  make_profiles.py --discovery-server HOST:PORT [--server-id N] --out FILE
                                         one client file for that server; HOST may be a name, it
                                         is resolved to IPv4 here (retried for --resolve-timeout s)
  make_profiles.py --peers HOST[,HOST...] --out FILE
                                         the LAN variant with simple discovery sent by unicast to
                                         these hosts (initial peers, resolved to IPv4 as above;
                                         no port: the domain's discovery ports of participant ids
                                         0-3). The secured deployments use it: Fast DDS 2.9.1's
                                         discovery server aborts under DDS Security
                                         (deploy/security/README.md).
"""

import argparse
import os
import re
import socket
import sys
import time
import xml.etree.ElementTree as ET

HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE = os.path.join(HERE, "powerflex_profiles.xml")
PARTICIPANT = "powerflex_participant"
NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"


class ProfileError(Exception):
    pass


def _blocks(text, tag):
    """[(name, block_text)] of every <tag ...>...</tag> element, in file order."""
    out = []
    for m in re.finditer(r"^( *)<%s\b[^>]*>.*?</%s>\n" % (tag, tag), text, re.S | re.M):
        block = m.group(0)
        name = re.search(r'profile_name="([^"]+)"', block)
        tid = re.search(r"<transport_id>([^<]+)</transport_id>", block)
        out.append((name.group(1) if name else (tid.group(1) if tid else ""), block))
    return out


def parse_source(path):
    with open(path, encoding="utf-8") as f:
        text = f.read()
    try:
        ET.fromstring(text)
    except ET.ParseError as e:
        raise ProfileError("%s: not well-formed XML: %s" % (path, e))
    transports = dict(_blocks(text, "transport_descriptor"))
    participants = dict(_blocks(text, "participant"))
    endpoints = [b for _, b in sorted(
        _blocks(text, "data_writer") + _blocks(text, "data_reader"),
        key=lambda nb: text.index(nb[1]))]
    for name in (PARTICIPANT, PARTICIPANT + "_lan"):
        if name not in participants:
            raise ProfileError("%s: no participant profile '%s'" % (path, name))
    if not endpoints:
        raise ProfileError("%s: no data_writer/data_reader profiles" % path)
    library = _blocks(text, "library_settings")
    if len(library) != 1:
        raise ProfileError("%s: expected one <library_settings> (intraprocess delivery OFF, "
                           "see its comment), found %d" % (path, len(library)))
    return transports, participants, endpoints, library[0][1]


def _as_default_participant(block):
    block = re.sub(r'<participant profile_name="[^"]+"[^>]*>',
                   '<participant profile_name="%s" is_default_profile="true">' % PARTICIPANT,
                   block, count=1)
    return block


def _transport_ids(block):
    return re.findall(r"<transport_id>([^<]+)</transport_id>", block)


def _client_participant(lan_block, server_ip, server_port, server_id):
    """The LAN participant turned into a discovery-server CLIENT over UDP only."""
    block = _as_default_participant(lan_block)
    prefix = "44.53.%02x.5f.45.50.52.4f.53.49.4d.41" % server_id  # fast-discovery-server -i N
    client = (
        "            <discoveryProtocol>CLIENT</discoveryProtocol>\n"
        "            <discoveryServersList>\n"
        '              <RemoteServer prefix="%s">\n'
        "                <metatrafficUnicastLocatorList>\n"
        "                  <locator>\n"
        "                    <udpv4>\n"
        "                      <address>%s</address>\n"
        "                      <port>%d</port>\n"
        "                    </udpv4>\n"
        "                  </locator>\n"
        "                </metatrafficUnicastLocatorList>\n"
        "              </RemoteServer>\n"
        "            </discoveryServersList>\n" % (prefix, server_ip, server_port))
    if "<discovery_config>\n" not in block:
        raise ProfileError("participant profile has no <discovery_config> to extend")
    block = block.replace("<discovery_config>\n", "<discovery_config>\n" + client, 1)
    block = re.sub(r" *<transport_id>powerflex_shm</transport_id>\n", "", block)
    return block


def _peers_participant(lan_block, ips):
    """The LAN participant announcing itself to these initial peers (and to every participant
    it has discovered) instead of the multicast group: Fast DDS replaces its default initial
    peer (the multicast locator) by the list. No port: UDPTransportInterface fills in the
    discovery (metatraffic unicast) ports of participant ids 0..maxInitialPeersRange-1 (4) of
    the domain, so the file works for any domain id."""
    block = _as_default_participant(lan_block)
    locators = "".join(
        "            <locator>\n"
        "              <udpv4>\n"
        "                <address>%s</address>\n"
        "              </udpv4>\n"
        "            </locator>\n" % ip for ip in ips)
    if "</discovery_config>\n" not in block:
        raise ProfileError("participant profile has no <discovery_config> to follow")
    block = block.replace("</discovery_config>\n", "</discovery_config>\n"
                          "          <initialPeersList>\n%s          </initialPeersList>\n"
                          % locators, 1)
    block = re.sub(r" *<transport_id>powerflex_shm</transport_id>\n", "", block)
    return block


def _assemble(header, transports, participant_block, endpoints, library):
    missing = [t for t in _transport_ids(participant_block) if t not in transports]
    if missing:
        raise ProfileError("participant uses undefined transports: %s" % ", ".join(missing))
    used = "".join(transports[t] for t in _transport_ids(participant_block))
    text = ('<?xml version="1.0" encoding="UTF-8"?>\n<!--\n%s-->\n'
            '<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n'
            "  <profiles>\n"
            "    <transport_descriptors>\n%s    </transport_descriptors>\n\n"
            "%s\n%s"
            "  </profiles>\n%s</dds>\n") % (header, used, participant_block, "\n".join(endpoints),
                                            library)
    if "--" in header:
        raise ProfileError("an XML comment cannot hold '--'")
    try:
        ET.fromstring(text)
    except ET.ParseError as e:
        raise ProfileError("generated text is not well-formed XML: %s" % e)
    return text


def _header(variant, what):
    return ("  GENERATED by deploy/qos/make_profiles.py from deploy/qos/powerflex_profiles.xml:\n"
            "  do not edit; change the source and run the script (tests/deploy checks this).\n"
            "  Variant: %s. %s\n"
            "  One participant profile, powerflex_participant (the one the processes use), and\n"
            "  the endpoint profiles of powerflex_profiles.xml unchanged (see its comment).\n"
            "  Use: give this file to each process with the qos option, or set POWERFLEX_QOS_FILE.\n") % (variant, what)


def one_machine(src):
    transports, participants, endpoints, library = src
    return _assemble(_header("one machine", "UDPv4 on 127.0.0.1 only (no shared memory,\n"
                             "  see powerflex_profiles.xml); the same as the processes' default."),
                     transports, _as_default_participant(participants[PARTICIPANT]), endpoints,
                     library)


def lan(src):
    transports, participants, endpoints, library = src
    return _assemble(_header("LAN", "UDPv4 on every interface (no shared memory, see\n"
                             "  powerflex_profiles.xml); simple discovery (UDP multicast on the\n"
                             "  LAN, ports 7400 + 250 x domain)."),
                     transports, _as_default_participant(participants[PARTICIPANT + "_lan"]),
                     endpoints, library)


def discovery_client(src, server_ip="127.0.0.1", server_port=11811, server_id=0, placeholder=True):
    transports, participants, endpoints, library = src
    where = ("%s:%d is a PLACEHOLDER (works on one machine);\n"
             "  render a file for your server with deploy/qos/make_profiles.py\n"
             "  (option discovery-server HOST:PORT, see its usage)"
             % (server_ip, server_port)) if placeholder else (
                 "server %s:%d, server id %d" % (server_ip, server_port, server_id))
    what = ("Discovery through a Fast DDS discovery server\n"
            "  (fast-discovery-server -i %d -p %d), as CLIENT; UDPv4 on every interface, no shared\n"
            "  memory (containers do not share /dev/shm).\n"
            "  Server %s.") % (server_id, server_port, where)
    return _assemble(_header("discovery-server client", what), transports,
                     _client_participant(participants[PARTICIPANT + "_lan"], server_ip,
                                         server_port, server_id), endpoints, library)


def peers(src, ips):
    transports, participants, endpoints, library = src
    what = ("UDPv4 on every interface, no shared memory;\n"
            "  simple discovery announced by unicast to the initial peers %s (the\n"
            "  discovery ports of participant ids 0-3 of the domain) and to every participant\n"
            "  found through them.") % ", ".join(ips)
    return _assemble(_header("initial peers", what), transports,
                     _peers_participant(participants[PARTICIPANT + "_lan"], ips), endpoints,
                     library)


COMMITTED = {
    "powerflex_one_machine.xml": one_machine,
    "powerflex_lan.xml": lan,
    "powerflex_discovery_client.xml": discovery_client,
}


def parse_server(value):
    m = re.fullmatch(r"([A-Za-z0-9.\-_]+):(\d{1,5})", value or "")
    if not m or not 0 < int(m.group(2)) < 65536:
        raise ProfileError("--discovery-server %r: expected HOST:PORT with a port in 1..65535"
                           % value)
    return m.group(1), int(m.group(2))


def parse_peers(value):
    hosts = (value or "").split(",")
    for h in hosts:
        if not re.fullmatch(r"[A-Za-z0-9.\-_]+", h):
            raise ProfileError("--peers %r: expected HOST[,HOST...] (names or IPv4 addresses, "
                               "no ports)" % value)
    return hosts


def resolve_ipv4(host, timeout_s):
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return socket.getaddrinfo(host, None, socket.AF_INET)[0][4][0]
        except socket.gaierror as e:
            if time.monotonic() >= deadline:
                raise ProfileError("host %r does not resolve to IPv4 (%s)" % (host, e))
            time.sleep(1.0)


def write_file(path, text):
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--source", default=SOURCE, help="profiles file to derive from")
    ap.add_argument("--out-dir", default=HERE, help="where the committed variants go")
    ap.add_argument("--check", action="store_true", help="only compare with the files in --out-dir")
    ap.add_argument("--discovery-server", metavar="HOST:PORT",
                    help="write one client file for this server to --out")
    ap.add_argument("--server-id", type=int, default=0, help="the server's -i (0..255)")
    ap.add_argument("--resolve-timeout", type=float, default=0.0,
                    help="seconds to keep retrying name resolution of HOST")
    ap.add_argument("--peers", metavar="HOST[,HOST...]",
                    help="write one file with these initial peers to --out")
    ap.add_argument("--out", help="output file for --discovery-server or --peers")
    a = ap.parse_args(argv)
    try:
        src = parse_source(a.source)
        if a.discovery_server and a.peers is not None:
            raise ProfileError("--discovery-server and --peers exclude each other")
        if a.peers is not None:
            if not a.out:
                raise ProfileError("--peers needs --out FILE")
            ips = list(dict.fromkeys(resolve_ipv4(h, a.resolve_timeout) for h in parse_peers(a.peers)))
            write_file(a.out, peers(src, ips))
            return 0
        if a.discovery_server:
            if not a.out:
                raise ProfileError("--discovery-server needs --out FILE")
            if not 0 <= a.server_id <= 255:
                raise ProfileError("--server-id %d: expected 0..255" % a.server_id)
            host, port = parse_server(a.discovery_server)
            ip = resolve_ipv4(host, a.resolve_timeout)
            write_file(a.out, discovery_client(src, ip, port, a.server_id, placeholder=False))
            return 0
        stale = []
        for name, make in COMMITTED.items():
            path = os.path.join(a.out_dir, name)
            text = make(src)
            if a.check:
                try:
                    with open(path, encoding="utf-8") as f:
                        if f.read() != text:
                            stale.append(path)
                except FileNotFoundError:
                    stale.append(path)
            else:
                with open(path, "w", encoding="utf-8") as f:
                    f.write(text)
        if stale:
            print("make_profiles.py: out of date (run deploy/qos/make_profiles.py): "
                  + ", ".join(stale), file=sys.stderr)
            return 1
        return 0
    except (ProfileError, OSError) as e:
        print("make_profiles.py: %s" % e, file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
