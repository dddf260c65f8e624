#!/usr/bin/env bash
# Makes everything a secured powerflex deployment needs (DDS Security: authentication
# builtin.PKI-DH, access control builtin.Access-Permissions, encryption builtin.AES-GCM-GMAC),
# with openssl only. See deploy/security/README.md.
#
#   make-pki.sh OUT_DIR [--prefix P] [--domain D] [--qos BASE_XML] [--days N]
#
#   --prefix P   topic prefix the permissions grant (default "powerflex"). The topic expressions
#                are "<P>/<name>"; P may contain the fnmatch wildcards '*' and '?' ("*" grants
#                every prefix).
#   --domain D   the only DDS domain id the governance and permissions cover (default: every
#                domain, 0-232).
#   --qos FILE   base Fast DDS profiles (default: deploy/qos/powerflex_profiles.xml).
#   --days N     validity of certificates and permissions in days (default 3650).
#
# OUT_DIR (created; must not hold a CA already) receives
#   ca.key ca.pem                         ECDSA P-256 CA, identity CA and permissions CA at once
#   <role>.key <role>.pem                 per-role identity (role = coordinator, worker, controller)
#   governance.xml governance.p7s         everything ENCRYPT, no unauthenticated participants
#   permissions_<role>.xml/.p7s           what each role may publish and subscribe
#   <role>.xml                            deploy/qos/powerflex_profiles.xml plus the role's
#                                         propertiesPolicy (pass it with --qos)
# The .p7s files are S/MIME signed by the CA (openssl smime -sign -text).
set -euo pipefail

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
usage() { echo "usage: $0 OUT_DIR [--prefix P] [--domain D] [--qos BASE_XML] [--days N]" >&2; exit 2; }
die() { echo "make-pki.sh: $*" >&2; exit 2; }

[ $# -ge 1 ] || usage
OUT=$1; shift
case "$OUT" in -*) usage ;; esac
PREFIX=powerflex
DOMAIN=
BASE="$HERE/../qos/powerflex_profiles.xml"
DAYS=3650
while [ $# -gt 0 ]; do
  case "$1" in
    --prefix) [ $# -ge 2 ] || usage; PREFIX=$2; shift 2 ;;
    --domain) [ $# -ge 2 ] || usage; DOMAIN=$2; shift 2 ;;
    --qos) [ $# -ge 2 ] || usage; BASE=$2; shift 2 ;;
    --days) [ $# -ge 2 ] || usage; DAYS=$2; shift 2 ;;
    *) die "unknown option '$1'" ;;
  esac
done
[[ "$PREFIX" =~ ^[A-Za-z0-9._*?-]{1,64}$ ]] ||
  die "--prefix '$PREFIX': expected 1-64 characters of [A-Za-z0-9._-] or the wildcards * ?"
if [ -n "$DOMAIN" ]; then
  [[ "$DOMAIN" =~ ^[0-9]+$ ]] && [ "$DOMAIN" -le 232 ] ||
    die "--domain '$DOMAIN': expected an integer in [0, 232]"
fi
[[ "$DAYS" =~ ^[0-9]+$ ]] && [ "$DAYS" -ge 1 ] || die "--days '$DAYS': expected a positive integer"
[ -f "$BASE" ] || die "--qos: base profiles file '$BASE' not found"
command -v openssl > /dev/null || die "openssl not found (apt-get install openssl)"
command -v python3 > /dev/null || die "python3 not found (apt-get install python3)"

mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
[ ! -e "$OUT/ca.pem" ] || die "$OUT/ca.pem exists: remove $OUT or choose another directory"
umask 077
cd "$OUT"

# ---- CA and identities (ECDSA P-256, SHA-256) -------------------------------------------------
# The CA signs the governance and permissions documents itself (S/MIME), so its keyUsage needs
# digitalSignature besides keyCertSign; without it PKCS7_verify fails ("unsuitable certificate
# purpose") and Fast DDS refuses to create the participant with no reason given.
ORG=powerflex
COUNTRY=DE
openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out ca.key 2> /dev/null
openssl req -x509 -new -key ca.key -sha256 -days "$DAYS" -subj "/C=$COUNTRY/O=$ORG/CN=powerflex CA" \
  -addext "basicConstraints=critical,CA:TRUE" \
  -addext "keyUsage=critical,keyCertSign,cRLSign,digitalSignature" \
  -out ca.pem
ROLES=(coordinator worker controller client)
for role in "${ROLES[@]}"; do
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$role.key" 2> /dev/null
  openssl req -new -key "$role.key" -subj "/C=$COUNTRY/O=$ORG/CN=powerflex $role" -out "$role.csr"
  printf 'basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature,keyAgreement\n' \
    > "$role.ext"
  openssl x509 -req -in "$role.csr" -CA ca.pem -CAkey ca.key -CAcreateserial -days "$DAYS" \
    -sha256 -extfile "$role.ext" -out "$role.pem" 2> /dev/null
  openssl verify -CAfile ca.pem "$role.pem" > /dev/null
  rm -f "$role.csr" "$role.ext"
done
rm -f ca.srl

# ---- governance ------------------------------------------------------------------------------
if [ -n "$DOMAIN" ]; then
  DOMAINS="<id>$DOMAIN</id>"
else
  DOMAINS="<id_range><min>0</min><max>232</max></id_range>"
fi
cat > governance.xml <<GOV
<?xml version="1.0" encoding="UTF-8"?>
<!-- powerflex governance, made by deploy/security/make-pki.sh. Every participant must
     authenticate and hold permissions for the domain; RTPS messages, discovery, liveliness,
     and every topic's metadata and data are encrypted (AES-GCM). -->
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains>$DOMAINS</domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>ENCRYPT</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
GOV

# ---- permissions -----------------------------------------------------------------------------
# Topic names are "<prefix>/<name>" (idl/include/powerflex/idl/conversion.h, TopicName).
NOT_BEFORE=$(date -u -d '-1 day' +%Y-%m-%dT%H:%M:%S)
NOT_AFTER=$(date -u -d "+$DAYS days" +%Y-%m-%dT%H:%M:%S)
topics() {  # topics NAME...: a <topics> element with "<prefix>/<name>" for each
  local t
  printf '          <topics>\n'
  for t in "$@"; do printf '            <topic>%s/%s</topic>\n' "$PREFIX" "$t"; done
  printf '          </topics>\n'
}
# The partitions of a rule that also covers the served partition (idl/catalogue.h,
# kServedPartition): the default one (the empty name) and "served". A rule without
# <partitions> covers the default partition only (DDS Security; Fast DDS 2.9.1 checks every
# partition of a writer's publisher and of a reader's subscriber against it).
served_partitions() {
  printf '          <partitions>\n            <partition></partition>\n'
  printf '            <partition>served</partition>\n          </partitions>\n'
}
# permissions ROLE "PUBLISHED TOPICS" "SUBSCRIBED TOPICS" [pub|sub]: the last names the side
# whose rule also covers the served partition (the service publishes its ended jobs' writers
# there; controllers and clients read it).
permissions() {
  local role=$1 pub=$2 sub=$3 served=${4:-} subject
  subject=$(openssl x509 -in "$role.pem" -noout -subject -nameopt RFC2253 | sed 's/^subject=//')
  {
    cat <<PERM
<?xml version="1.0" encoding="UTF-8"?>
<!-- powerflex permissions of the $role role, made by deploy/security/make-pki.sh.
     Anything not allowed here is denied. -->
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="powerflex_$role">
      <subject_name>$subject</subject_name>
      <validity>
        <not_before>$NOT_BEFORE</not_before>
        <not_after>$NOT_AFTER</not_after>
      </validity>
      <allow_rule>
        <domains>$DOMAINS</domains>
PERM
    if [ -n "$pub" ]; then
      printf '        <publish>\n'; topics $pub
      [ "$served" = pub ] && served_partitions
      printf '        </publish>\n'
    fi
    if [ -n "$sub" ]; then
      printf '        <subscribe>\n'; topics $sub
      [ "$served" = sub ] && served_partitions
      printf '        </subscribe>\n'
    fi
    cat <<PERM
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
PERM
  } > "permissions_$role.xml"
}
permissions coordinator "job reach task model job_progress" "result worker_status job_request" pub
permissions worker "result worker_status" "job reach model task job_progress"
permissions controller "" "job reach model job_progress" sub
permissions client "job_request" "job_progress model" sub

# ---- signatures ------------------------------------------------------------------------------
# Each signature is verified the way Fast DDS does it (PKCS7_verify against the CA, text mode).
sign() {
  openssl smime -sign -text -in "$1.xml" -out "$1.p7s" -signer ca.pem -inkey ca.key
  openssl smime -verify -text -in "$1.p7s" -CAfile ca.pem -out /dev/null 2> /dev/null ||
    die "the signature of $OUT/$1.p7s does not verify against $OUT/ca.pem"
}
sign governance
for role in "${ROLES[@]}"; do sign "permissions_$role"; done

# ---- Fast DDS profiles -----------------------------------------------------------------------
for role in "${ROLES[@]}"; do
  python3 "$HERE/make_profiles.py" --base "$BASE" --out "$OUT/$role.xml" \
    --security ca="$OUT/ca.pem" certificate="$OUT/$role.pem" private_key="$OUT/$role.key" \
    governance="$OUT/governance.p7s" permissions="$OUT/permissions_$role.p7s"
done

# Keys stay private (umask 077); certificates, signed documents and profiles are readable.
chmod 644 ca.pem ./*.p7s ./*.xml "${ROLES[@]/%/.pem}"
echo "make-pki.sh: PKI, governance, permissions and profiles for prefix '$PREFIX'," \
  "domain ${DOMAIN:-0-232} in $OUT"
