#!/usr/bin/env python3
"""Derives a Fast DDS profiles file from deploy/qos/powerflex_profiles.xml (used by make-pki.sh).

The output is a full copy of the base file (comments kept) with, on request:
  --security ca=F certificate=F private_key=F governance=F permissions=F
      a propertiesPolicy on every participant profile that enables builtin.PKI-DH,
      builtin.Access-Permissions and builtin.AES-GCM-GMAC with those files (file: URIs,
      "file://" + absolute path, as Fast DDS 2.9 expects; the CA is both the identity CA and the permissions CA).
  --no-shm
      the shared-memory transports removed from every participant profile's userTransports,
      so all traffic goes over UDP where a packet capture sees it (tests/security).

Existing properties of a participant profile are kept; a property the security set defines is
replaced. Errors name the file and what is wrong, and exit with code 2.
"""
import argparse
import os
import re
import sys
import xml.etree.ElementTree as ET

NS = "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"
SECURITY_KEYS = ("ca", "certificate", "private_key", "governance", "permissions")


def q(tag):
    return "{%s}%s" % (NS, tag)


def die(msg):
    print("make_profiles.py: " + msg, file=sys.stderr)
    sys.exit(2)


def security_properties(files):
    uri = {k: "file://" + os.path.abspath(v) for k, v in files.items()}
    auth = "dds.sec.auth.builtin.PKI-DH."
    access = "dds.sec.access.builtin.Access-Permissions."
    return [
        ("dds.sec.auth.plugin", "builtin.PKI-DH"),
        (auth + "identity_ca", uri["ca"]),
        (auth + "identity_certificate", uri["certificate"]),
        (auth + "private_key", uri["private_key"]),
        ("dds.sec.access.plugin", "builtin.Access-Permissions"),
        (access + "permissions_ca", uri["ca"]),
        (access + "governance", uri["governance"]),
        (access + "permissions", uri["permissions"]),
        ("dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC"),
    ]


def child(parent, tag, where):
    found = parent.findall(q(tag))
    if len(found) > 1:
        die("%s: more than one <%s>" % (where, tag))
    if found:
        return found[0]
    return ET.SubElement(parent, q(tag))


def add_properties(rtps, props, where):
    policy = child(rtps, "propertiesPolicy", where)
    properties = child(policy, "properties", where + "/propertiesPolicy")
    names = {name for name, _ in props}
    for p in list(properties.findall(q("property"))):
        name = p.find(q("name"))
        if name is not None and (name.text or "").strip() in names:
            properties.remove(p)
    for name, value in props:
        p = ET.SubElement(properties, q("property"))
        ET.SubElement(p, q("name")).text = name
        ET.SubElement(p, q("value")).text = value


def remove_shm(rtps, shm_ids, where):
    transports = rtps.find(q("userTransports"))
    if transports is None:
        die("%s: --no-shm needs <userTransports> (the builtin transports include SHM)" % where)
    for t in list(transports.findall(q("transport_id"))):
        if (t.text or "").strip() in shm_ids:
            transports.remove(t)
    if transports.find(q("transport_id")) is None:
        die("%s: no transport left without shared memory" % where)
    builtin = rtps.find(q("useBuiltinTransports"))
    if builtin is None or (builtin.text or "").strip() != "false":
        die("%s: --no-shm needs <useBuiltinTransports>false</useBuiltinTransports>" % where)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="base profiles file")
    ap.add_argument("--out", required=True, help="output profiles file")
    ap.add_argument("--security", nargs="+", metavar="KEY=FILE",
                    help="security files: " + ", ".join(SECURITY_KEYS))
    ap.add_argument("--no-shm", action="store_true", help="drop shared-memory transports")
    args = ap.parse_args()

    files = None
    if args.security:
        files = {}
        for item in args.security:
            key, sep, path = item.partition("=")
            if not sep or key not in SECURITY_KEYS:
                die("--security '%s': expected KEY=FILE with KEY one of %s"
                    % (item, ", ".join(SECURITY_KEYS)))
            if not os.path.isfile(path):
                die("--security %s: file '%s' not found" % (key, path))
            files[key] = path
        missing = [k for k in SECURITY_KEYS if k not in files]
        if missing:
            die("--security: missing " + ", ".join(missing))

    ET.register_namespace("", NS)
    try:
        parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
        tree = ET.parse(args.base, parser)
    except (OSError, ET.ParseError) as e:
        die("%s: %s" % (args.base, e))
    root = tree.getroot()
    profiles = root.find(q("profiles"))
    if root.tag != q("dds") or profiles is None:
        die("%s: expected <dds xmlns=\"%s\"><profiles>" % (args.base, NS))
    participants = profiles.findall(q("participant"))
    if not participants:
        die("%s: no <participant> profile" % args.base)
    shm_ids = {
        (d.findtext(q("transport_id")) or "").strip()
        for d in profiles.iter(q("transport_descriptor"))
        if (d.findtext(q("type")) or "").strip() == "SHM"
    }

    for part in participants:
        where = "%s: participant '%s'" % (args.base, part.get("profile_name"))
        rtps = child(part, "rtps", where)
        if args.no_shm:
            remove_shm(rtps, shm_ids, where)
        if files is not None:
            add_properties(rtps, security_properties(files), where + "/rtps")

    what = []
    if files is not None:
        what.append("DDS Security properties for %s" % os.path.basename(files["certificate"]))
    if args.no_shm:
        what.append("shared memory removed")
    # ElementTree drops what precedes the root element: keep the base file's header comments.
    with open(args.base, encoding="utf-8") as f:
        m = re.match(r"\s*(?:<\?xml[^>]*\?>)?\s*((?:<!--.*?-->\s*)*)", f.read(), re.S)
    header = m.group(1).strip() if m else ""
    note = ("<!-- Generated by deploy/security/make_profiles.py from %s (%s).\n"
            "     Do not edit: regenerate (deploy/security/make-pki.sh). -->"
            % (os.path.abspath(args.base), "; ".join(what) or "unchanged"))
    ET.indent(tree, space="  ")
    body = ET.tostring(root, encoding="unicode")
    tmp = args.out + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write('<?xml version="1.0" encoding="UTF-8"?>\n' + note + "\n")
        if header:
            f.write(header + "\n")
        f.write(body + "\n")
    os.replace(tmp, args.out)

if __name__ == "__main__":
    main()
