#!/usr/bin/python3
"""The Kubernetes manifests (deploy/k8s) checked as strictly as this machine allows, without a
cluster. Debian 12 packages no Kubernetes schema validator (no kubeconform, kubeval or
kube-linter; its kubectl 1.20, package kubernetes-client, validates only against a live API
server's OpenAPI document). It does package the official Kubernetes Python client,
python3-kubernetes 22.6 (Kubernetes 1.22 API), whose model classes are generated from the
Kubernetes OpenAPI specification: every field's JSON name and type, and the required fields.
This test walks each manifest against them:

  schema    apiVersion/kind is a type the 1.22 API serves; every field is known to its type
            (a misspelt field is an error, as in `kubectl --validate=strict`), every value has
            its field's type, required fields are present
  API rules a subset of the API server's validation: DNS-1123 names, label syntax, port ranges,
            the enums used (protocol, restartPolicy, accessModes, strategy, ...), quantities
  image     every container runs the image deploy/docker/Dockerfile builds (powerflex:<project
            version>) and a program that image has (a binary the Dockerfile builds and installs,
            check-health, fast-discovery-server from fastdds-tools, sh); processes that read
            POWERFLEX_DISCOVERY_SERVER keep the image's entrypoint (args, not command)
  flags     every option in a container's args (and in deploy/docker/compose.yaml's commands) is
            one the binary accepts, with a value where it takes one, and its required options
            are there: read from the built binaries' --help (fast-discovery-server's and
            check-health's too)
  kustomize every resource of kustomization.yaml exists; `kubectl kustomize` renders the same
            objects when a kubectl is installed (skipped otherwise); deploy/k8s-insecure
            renders the same objects with only the ConfigMap's `security` turned "off"
  security  every DDS container (both directories) runs as its role (POWERFLEX_ROLE), takes
            POWERFLEX_SECURITY from the ConfigMap, which says "on", and mounts exactly one
            Secret, powerflex-pki-<its role>, read-only at the entrypoint's PKI directory,
            readable by the pod's fsGroup; deploy/k8s/make-secrets.sh (run here) makes those
            Secrets with exactly the role's five files (no CA key, no other role's key); the
            image's entrypoint, run with each container's environment on its decoded Secret,
            points POWERFLEX_QOS_FILE at a secured profile whose every file is a key of that
            Secret (checked also on broken manifests, so it can fail)
The checker itself is tested on broken manifests (a misspelt field, a wrong type, a missing
required field), so it can fail.

  k8s_manifests_test.py SOURCE_DIR POWERFLEX COORDINATOR WORKER CONTROLLER   (binary paths)
"""

import base64
import copy
import glob
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import unittest

import yaml

try:
    import kubernetes.client as kc
except ImportError:  # deploy/install-deps.sh installs it
    kc = None

SRC = None
BINARIES = {}  # program name -> path of the built binary


def path(*p):
    return os.path.join(SRC, *p)


def run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, **kw)


# ---- Schema, from the Python client's generated models ------------------------------------

def model_for(api_version, kind):
    """The client's model class of (apiVersion, kind), None if no API group of the client
    serves it: the Api class is found as kubernetes.utils.create_from_yaml finds it
    (apps/v1 -> AppsV1Api, v1 -> CoreV1Api, networking.k8s.io/v1 -> NetworkingV1Api), and it
    must have a create method taking that kind as its body."""
    if not isinstance(api_version, str) or not isinstance(kind, str):
        return None
    group, _, version = api_version.partition("/")
    if version == "":
        group, version = "core", group
    group = "".join(group.rsplit(".k8s.io", 1))
    api = getattr(kc, "%s%sApi" % ("".join(w.capitalize() for w in group.split(".")),
                                   version.capitalize()), None)
    if api is None:
        return None
    snake = re.sub(r"(?<!^)(?=[A-Z])", "_", kind).lower()
    model_name = version.capitalize() + kind
    for meth in ("create_namespaced_" + snake, "create_" + snake):
        doc = getattr(getattr(api, meth, None), "__doc__", None) or ""
        if re.search(r":param %s body:" % model_name, doc):
            return getattr(kc, model_name)
    return None


class SchemaError(Exception):
    pass


def check_value(value, typ, where, errors):
    """Appends to errors every way value does not fit the client's type string typ."""
    if value is None:
        return
    if typ in ("str",):
        # Quantities are strings in the client, but the API also takes plain numbers.
        quantity = re.search(r"\.(requests|limits)\.[^.]+$", where) is not None
        if not isinstance(value, str) and not (quantity and isinstance(value, (int, float))
                                               and not isinstance(value, bool)):
            errors.append("%s: expected a string, got %r" % (where, value))
    elif typ == "int":
        if not isinstance(value, int) or isinstance(value, bool):
            errors.append("%s: expected an integer, got %r" % (where, value))
    elif typ == "float":
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            errors.append("%s: expected a number, got %r" % (where, value))
    elif typ == "bool":
        if not isinstance(value, bool):
            errors.append("%s: expected true/false, got %r" % (where, value))
    elif typ == "object":  # IntOrString, Quantity, raw JSON
        if isinstance(value, (list, dict)) and where.endswith(("Port", "port")):
            errors.append("%s: expected an integer or a name, got %r" % (where, value))
    elif typ.startswith("list["):
        if not isinstance(value, list):
            errors.append("%s: expected a list, got %r" % (where, value))
            return
        for i, v in enumerate(value):
            check_value(v, typ[5:-1], "%s[%d]" % (where, i), errors)
    elif typ.startswith("dict("):
        if not isinstance(value, dict):
            errors.append("%s: expected a map, got %r" % (where, value))
            return
        inner = typ[5:-1].split(", ", 1)[1]
        for k, v in value.items():
            if not isinstance(k, str):
                errors.append("%s: key %r is not a string" % (where, k))
            check_value(v, inner, "%s.%s" % (where, k), errors)
    elif typ in ("datetime", "date"):
        if not isinstance(value, str):
            errors.append("%s: expected a timestamp string, got %r" % (where, value))
    else:
        model = getattr(kc, typ, None)
        if model is None:
            errors.append("%s: unknown type %s" % (where, typ))
            return
        check_model(value, model, where, errors)


def check_model(value, model, where, errors):
    if not isinstance(value, dict):
        errors.append("%s: expected an object (%s), got %r" % (where, model.__name__, value))
        return
    by_json = {j: a for a, j in model.attribute_map.items()}
    for key, v in value.items():
        if key not in by_json:
            errors.append("%s: unknown field %r in %s" % (where, key, model.__name__))
            continue
        check_value(v, model.openapi_types[by_json[key]], "%s.%s" % (where, key), errors)
    # Required fields: the generated setters refuse None for them (client-side validation).
    present = {by_json[k]: v for k, v in value.items() if k in by_json}
    for attr in model.openapi_types:
        if attr in present:
            continue
        try:
            model(**present)
        except ValueError as e:
            m = re.search(r"`(\w+)`, must not be `None`", str(e))
            if m:
                errors.append("%s: missing required field %r in %s"
                              % (where, model.attribute_map[m.group(1)], model.__name__))
                present[m.group(1)] = "placeholder"
                continue
            errors.append("%s: %s" % (where, e))
        break


def schema_errors(doc, where):
    errors = []
    key = (doc.get("apiVersion"), doc.get("kind"))
    model = model_for(*key)
    if model is None:
        return ["%s: %s/%s is not a type the Kubernetes 1.22 API serves" % (where, key[0], key[1])]
    check_model(doc, model, where, errors)
    return errors


# ---- A subset of the API server's validation ---------------------------------------------

DNS1123_LABEL = re.compile(r"^[a-z0-9]([-a-z0-9]*[a-z0-9])?$")
DNS1123_SUBDOMAIN = re.compile(r"^[a-z0-9]([-a-z0-9]*[a-z0-9])?(\.[a-z0-9]([-a-z0-9]*[a-z0-9])?)*$")
LABEL_NAME = re.compile(r"^([A-Za-z0-9][-A-Za-z0-9_.]*)?[A-Za-z0-9]$")
QUANTITY = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)(([KMGTPE]i)|[numkMGTPE]|[eE][+-]?\d+)?$")
ENV_NAME = re.compile(r"^[-._a-zA-Z][-._a-zA-Z0-9]*$")
ENUMS = {"protocol": {"TCP", "UDP", "SCTP"}, "restartPolicy": {"Always", "OnFailure", "Never"},
         "imagePullPolicy": {"Always", "IfNotPresent", "Never"},
         "accessModes": {"ReadWriteOnce", "ReadOnlyMany", "ReadWriteMany", "ReadWriteOncePod"}}


def api_rule_errors(doc, where):
    errors = []
    meta = doc.get("metadata", {})
    name = meta.get("name", "")
    if not (DNS1123_SUBDOMAIN.match(name) and len(name) <= 253):
        errors.append("%s: metadata.name %r is not a DNS-1123 subdomain" % (where, name))
    if doc.get("kind") in ("Service", "Deployment") and not (DNS1123_LABEL.match(name)
                                                             and len(name) <= 63):
        errors.append("%s: a %s's name must be a DNS-1123 label" % (where, doc.get("kind")))

    def labels(d, w):
        for k, v in (d or {}).items():
            prefix, _, n = k.rpartition("/")
            if (prefix and not DNS1123_SUBDOMAIN.match(prefix)) or not LABEL_NAME.match(n) \
                    or len(n) > 63:
                errors.append("%s: label key %r" % (w, k))
            if not isinstance(v, str) or (v and not LABEL_NAME.match(v)) or len(v) > 63:
                errors.append("%s: label value %r" % (w, v))

    def walk(node, w):
        if isinstance(node, dict):
            for k, v in node.items():
                kw = "%s.%s" % (w, k)
                if k in ("labels", "matchLabels", "selector") and isinstance(v, dict) and \
                        all(isinstance(x, str) for x in v.values()):
                    labels(v, kw)
                if k in ENUMS:
                    for x in (v if isinstance(v, list) else [v]):
                        if x not in ENUMS[k]:
                            errors.append("%s: %r is not one of %s" % (kw, x, sorted(ENUMS[k])))
                if k in ("containerPort", "port") and isinstance(v, int) and not 1 <= v <= 65535:
                    errors.append("%s: port %d out of 1..65535" % (kw, v))
                if k in ("requests", "limits") and isinstance(v, dict):
                    for q, x in v.items():
                        if not (isinstance(x, str) and QUANTITY.match(x)) and not isinstance(x, int):
                            errors.append("%s.%s: %r is not a quantity" % (kw, q, x))
                if k in ("containers", "volumes", "ports", "volumeMounts", "env") and \
                        isinstance(v, list):
                    names = [i.get("name") for i in v if isinstance(i, dict)]
                    if len(names) != len(set(names)):
                        errors.append("%s: duplicate names %s" % (kw, names))
                    for n in names:
                        if n is None:
                            continue
                        if k == "env":
                            if not ENV_NAME.match(n):
                                errors.append("%s: env name %r" % (kw, n))
                        elif k == "ports":
                            if not (re.match(r"^[a-z0-9]([-a-z0-9]*[a-z0-9])?$", n) and
                                    len(n) <= 15 and re.search("[a-z]", n)):
                                errors.append("%s: port name %r is not an IANA service name"
                                              % (kw, n))
                        elif k != "volumeMounts" and not (DNS1123_LABEL.match(n) and len(n) <= 63):
                            errors.append("%s: name %r is not a DNS-1123 label" % (kw, n))
                walk(v, kw)
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, "%s[%d]" % (w, i))

    labels(meta.get("labels"), where + ".metadata.labels")
    walk(doc.get("spec", {}), where + ".spec")
    return errors


# ---- The programs and their options ------------------------------------------------------

# Paths inside the image (the install prefix /usr/local) and where they come from here.
IMAGE_PATHS = {"/usr/local/share/powerflex/configs/": "configs/",
               "/usr/local/share/powerflex/data/": "data/",
               "/usr/local/share/powerflex/qos/": "deploy/qos/"}
# The name(s), then after one space the type text up to two spaces or the end of the line
# (`INT:INT in [1 - 256]=1`, `TEXT:FILE REQUIRED`).
OPTION_LINE = re.compile(r"^  ((?:-\w,)?--[\w-]+(?:,--[\w-]+)*)(?: (\S(?:\S| (?! ))*))?(?:\s{2,}|$)")


def cli11_options(exe):
    """[(names, type or None, required)] from a CLI11 --help: `  --from FLOAT   ...`,
    `  --job-dir,--out TEXT REQUIRED`, `  --exit-when-done   ...` (a flag: no type)."""
    p = run([exe, "--help"])
    if p.returncode != 0:
        raise AssertionError("%s --help exited %d: %s" % (exe, p.returncode, p.stderr))
    out = []
    for line in p.stdout.splitlines():
        m = OPTION_LINE.match(line)
        if m:
            typ = m.group(2)
            required = bool(typ) and (typ == "REQUIRED" or typ.endswith(" REQUIRED"))
            if required:
                typ = typ[:-len("REQUIRED")].strip() or None
            out.append((m.group(1).split(","), typ, required))
    if not out:
        raise AssertionError("no options found in %s --help" % exe)
    return out


def value_errors(value, typ, where):
    """The value against CLI11's type text: INT, FLOAT, UINT:POSITIVE, TEXT:{a,b}=a,
    INT:INT in [0 - 232]=0, TEXT:FILE (a file the image has)."""
    errors = []
    typ = typ.split("=", 1)[0]
    base = typ.split(":", 1)[0]
    number = {"INT": r"^[+-]?\d+$", "UINT": r"^\d+$", "FLOAT": r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$"}
    if base in number and not re.match(number[base], value):
        errors.append("%s: %r is not %s" % (where, value, base))
    m = re.search(r"\{([^}]*)\}", typ)
    if m and value not in m.group(1).split(","):
        errors.append("%s: %r is not one of {%s}" % (where, value, m.group(1)))
    m = re.search(r"in \[([-\d.]+) - ([-\d.]+)\]", typ)
    if m and re.match(number["FLOAT"], value) and not float(m.group(1)) <= float(value) <= float(m.group(2)):
        errors.append("%s: %s out of [%s, %s]" % (where, value, m.group(1), m.group(2)))
    if "POSITIVE" in typ and re.match(number["FLOAT"], value) and float(value) <= 0:
        errors.append("%s: %s is not positive" % (where, value))
    if typ.endswith(":FILE"):
        here = next((path(v + value[len(k):]) for k, v in IMAGE_PATHS.items()
                     if value.startswith(k)), None)
        if here is None or not os.path.isfile(here):
            errors.append("%s: %s is not a file the image has" % (where, value))
    return errors


def check_cli11(exe, args, where):
    options = cli11_options(exe)
    by_name = {n: (names, typ) for names, typ, _ in options for n in names}
    errors, seen = [], set()
    prog = os.path.basename(exe)
    i = 0
    while i < len(args):
        a = args[i]
        name, eq, inline = a.partition("=")
        if not a.startswith("-"):
            errors.append("%s: stray argument %r" % (where, a))
        elif name not in by_name:
            errors.append("%s: %s has no option %s" % (where, prog, name))
        else:
            names, typ = by_name[name]
            seen.update(names)
            if typ and not eq:
                if i + 1 >= len(args) or args[i + 1].startswith("--"):
                    errors.append("%s: %s needs a value" % (where, name))
                else:
                    i += 1
                    errors += value_errors(args[i], typ, "%s: %s" % (where, name))
            elif typ:
                errors += value_errors(inline, typ, "%s: %s" % (where, name))
            elif eq:
                errors.append("%s: %s is a flag, it takes no value" % (where, name))
        i += 1
    for names, _, required in options:
        if required and not set(names) & seen:
            errors.append("%s: required option %s missing" % (where, names[0]))
    # Options a program requires unless another is given (CLI11 cannot say so in --help; the
    # program checks it when it starts).
    unless, needed = REQUIRED_UNLESS.get(prog, ((), ()))
    if needed and not set(unless) & seen:
        for name in needed:
            if name not in seen:
                errors.append("%s: required option %s missing (without %s)" % (where, name, unless[0]))
    return errors


# powerflex-coordinator trains the one job of --cycle into --job-dir, unless it is the
# training service (--service), which takes its jobs from the job_request topic.
# powerflex-controller drives the job of --job, unless it is --online (its own jobs).
REQUIRED_UNLESS = {"powerflex-coordinator": (("--service",), ("--cycle", "--job-dir")),
                   "powerflex-controller": (("--online",), ("--job",))}


def check_health_errors(args, where):
    # check-health FILE [--max-age S] [--role ROLE] (its --help, tools/health/check-health).
    p = run(["/usr/bin/python3", path("tools/health/check-health"), "--help"])
    usage = p.stdout + p.stderr
    opts = set(re.findall(r"\[(--[\w-]+) [A-Z]+\]", usage))
    errors = []
    if not args or args[0].startswith("-"):
        errors.append("%s: check-health needs the health file first" % where)
    i = 1
    while i < len(args):
        if args[i] not in opts or i + 1 >= len(args):
            errors.append("%s: check-health %s (accepts %s with a value)" % (where, args[i], opts))
        i += 2
    return errors


def discovery_server_errors(args, where):
    exe = shutil.which("fast-discovery-server")
    if not exe:
        return []
    p = run([exe, "--help"])
    short = set(re.findall(r"^\s+(-\w)\s+--[\w-]+", p.stdout, re.M))
    errors = []
    for i in range(0, len(args), 2):
        if args[i] not in short or i + 1 >= len(args):
            errors.append("%s: fast-discovery-server %s (accepts %s with a value)"
                          % (where, args[i], sorted(short)))
    return errors


def program_errors(argv, where):
    """Errors of one command line the image runs."""
    if not argv:
        return ["%s: empty command" % where]
    prog, args = argv[0], argv[1:]
    if prog == "sh" and args[:1] == ["-c"] and len(args) == 2:
        inner = shlex.split(args[1])
        if inner[:1] == ["exec"]:
            inner = inner[1:]
        return program_errors(inner, where + " (sh -c)")
    if prog in BINARIES:
        return check_cli11(BINARIES[prog], args, where)
    if prog == "check-health":
        return check_health_errors(args, where)
    if prog == "fast-discovery-server":
        return discovery_server_errors(args, where)
    if prog in BASE_TOOLS:
        return []
    if prog.startswith(IMAGE_SECURITY_DIR):
        return image_security_script_errors(prog, args, where)
    return ["%s: %s is not a program of the image" % (where, prog)]


# deploy/security's scripts, installed there by cmake/PowerflexInstall.cmake (runtime component).
IMAGE_SECURITY_DIR = "/usr/local/share/powerflex/security/"


def image_security_script_errors(prog, args, where):
    name = prog[len(IMAGE_SECURITY_DIR):]
    here = path("deploy/security", name)
    with open(path("cmake/PowerflexInstall.cmake")) as f:
        installed = re.search(r"deploy/security/%s\b[^)]*DESTINATION \$\{CMAKE_INSTALL_DATADIR\}"
                              r"/powerflex/security COMPONENT runtime" % re.escape(name), f.read(), re.S)
    if not (os.path.isfile(here) and os.access(here, os.X_OK)) or not installed:
        return ["%s: %s is not a script the image installs" % (where, prog)]
    if name != "install-pki.sh":
        return []
    # install-pki.sh CA_DIR ROLES_DIR [make-pki.sh options, each with a value]
    errors = []
    if len(args) < 2 or any(a.startswith("-") for a in args[:2]):
        errors.append("%s: install-pki.sh needs CA_DIR ROLES_DIR first" % where)
    opts = args[2:]
    for i in range(0, len(opts), 2):
        if opts[i] not in ("--prefix", "--domain", "--qos", "--days") or i + 1 >= len(opts):
            errors.append("%s: install-pki.sh %s (make-pki.sh takes --prefix, --domain, --qos, "
                          "--days with a value)" % (where, opts[i]))
    return errors


# Programs of Debian's Essential packages, in every debian:12 image (dash, grep).
BASE_TOOLS = {"sh", "grep"}


def substitute(arg, env):
    """$(VAR) as Kubernetes expands it (an unknown one stays as it is, as Kubernetes leaves it)."""
    return re.sub(r"\$\(([A-Za-z_]\w*)\)", lambda m: env.get(m.group(1), m.group(0)), arg)


def container_env(c, configmaps):
    """{name: value} of a container's env: literal values, ConfigMap keys, a pod field."""
    env = {}
    for e in c.get("env", []):
        src = e.get("valueFrom", {})
        if "value" in e:
            env[e["name"]] = str(e["value"])
        elif "configMapKeyRef" in src:
            ref = src["configMapKeyRef"]
            env[e["name"]] = str(configmaps[ref["name"]]["data"][ref["key"]])
        elif "fieldRef" in src:
            env[e["name"]] = "pod-name-0"
    return env


# ---- The tests ---------------------------------------------------------------------------

KUSTOMIZATIONS = ("deploy/k8s", "deploy/k8s/service")  # the one-job run; the training service


def manifests(directory=None):
    docs = []
    dirs = KUSTOMIZATIONS if directory is None else (directory,)
    for f in sorted(f for d in dirs for f in glob.glob(path(d, "*.yaml"))):
        if os.path.basename(f) == "kustomization.yaml":
            continue
        with open(f) as fh:
            docs += [("%s#%d" % (os.path.basename(f), i), d)
                     for i, d in enumerate(yaml.safe_load_all(fh)) if d is not None]
    return docs


def pod_specs(docs):
    for where, d in docs:
        spec = d.get("spec", {})
        if d.get("kind") in ("Deployment", "Job", "StatefulSet", "DaemonSet"):
            yield where, spec["template"]["spec"]
        elif d.get("kind") == "Pod":
            yield where, spec


@unittest.skipIf(kc is None, "python3-kubernetes is not installed (deploy/install-deps.sh)")
class Schema(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.docs = manifests()

    def test_types(self):
        for key, model in ((("apps/v1", "Deployment"), "V1Deployment"),
                           (("batch/v1", "Job"), "V1Job"), (("v1", "Service"), "V1Service"),
                           (("v1", "ConfigMap"), "V1ConfigMap"),
                           (("networking.k8s.io/v1", "Ingress"), "V1Ingress")):
            self.assertIs(model_for(*key), getattr(kc, model))
        for key in (("apps/v1", "Job"), ("v1", "Deployment"), ("apps/v2", "Deployment"),
                    ("extensions/v1beta1", "Deployment")):
            self.assertIsNone(model_for(*key), key)

    def test_manifests_fit_the_schema(self):
        self.assertGreaterEqual(len(self.docs), 7)
        errors = []
        for where, d in self.docs:
            errors += schema_errors(d, where)
        self.assertEqual(errors, [])

    def test_the_check_can_fail(self):
        dep = next(d for w, d in self.docs if d["kind"] == "Deployment")
        for mutate, why in (
                (lambda d: d["spec"].__setitem__("replicsa", 2), "unknown field 'replicsa'"),
                (lambda d: d["spec"].__setitem__("replicas", "4"), "expected an integer"),
                (lambda d: d["spec"]["template"]["spec"]["containers"][0].pop("name"),
                 "missing required field 'name'"),
                (lambda d: d["spec"].pop("selector"), "missing required field 'selector'"),
                (lambda d: d["spec"]["template"]["spec"]["containers"][0].__setitem__(
                    "readinessProbe", {"exec": {"command": "check-health"}}),
                 "expected a list"),
                (lambda d: d.__setitem__("apiVersion", "extensions/v1beta1"),
                 "is not a type")):
            bad = copy.deepcopy(dep)
            mutate(bad)
            errors = schema_errors(bad, "bad")
            self.assertTrue(any(why in e for e in errors), (why, errors))


class ApiRules(unittest.TestCase):
    def test_manifests(self):
        errors = []
        for where, d in manifests():
            errors += api_rule_errors(d, where)
        self.assertEqual(errors, [])

    def test_the_check_can_fail(self):
        d = {"kind": "Service", "metadata": {"name": "Bad_Name", "labels": {"a/b/c": "x"}},
             "spec": {"ports": [{"name": "discovery-server-port", "port": 70000,
                                 "protocol": "udp"}]}}
        errors = "\n".join(api_rule_errors(d, "bad"))
        for why in ("DNS-1123", "label key", "out of 1..65535", "'udp' is not one of",
                    "IANA service name"):
            self.assertIn(why, errors)


class Image(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        with open(path("CMakeLists.txt")) as f:
            cls.version = re.search(r"project\(powerflex VERSION ([\d.]+)", f.read()).group(1)
        with open(path("deploy/docker/Dockerfile")) as f:
            text = re.sub(r"\\\n", " ", f.read())
        m = re.search(r"--target\s+((?:[\w-]+\s+)+)", text)
        cls.built = set(m.group(1).split()) if m else set()
        cls.dockerfile = text
        with open(path("cmake/PowerflexInstall.cmake")) as f:
            cls.install = f.read()

    def test_binaries_built_for_the_image(self):
        self.assertEqual(self.built, set(BINARIES), "the Dockerfile's --target list")
        self.assertIn("--component runtime", self.dockerfile)
        self.assertRegex(self.install, r"tools/health/check-health DESTINATION \$\{CMAKE_INSTALL_BINDIR\}\s+"
                                       r"COMPONENT runtime")
        self.assertRegex(self.dockerfile, r"apt-get install[^&]*\bfastdds-tools\b")

    def test_containers(self):
        errors = []
        docs = manifests()
        configmaps = {d["metadata"]["name"]: d for _, d in docs if d["kind"] == "ConfigMap"}
        for where, spec in pod_specs(docs):
            for c in spec["containers"]:
                w = "%s/%s" % (where, c["name"])
                if c.get("image") != "powerflex:" + self.version:
                    errors.append("%s: image %s, the Dockerfile's is powerflex:%s"
                                  % (w, c.get("image"), self.version))
                env = container_env(c, configmaps)
                if "POWERFLEX_ROLE" in env and c.get("command"):
                    errors.append("%s: `command` replaces the image's entrypoint, which renders "
                                  "the secured profile of POWERFLEX_ROLE" % w)
                # With no command the image's ENTRYPOINT (powerflex-entrypoint) execs the args.
                argv = [substitute(a, env) for a in (c.get("command") or []) + (c.get("args") or [])]
                if argv and argv[0] not in set(BINARIES) | {"check-health", "fast-discovery-server", "sh"}:
                    errors.append("%s: runs %s, not a program of the image" % (w, argv[0]))
                errors += program_errors(argv, w)
                for probe in ("readinessProbe", "livenessProbe", "startupProbe"):
                    cmd = c.get(probe, {}).get("exec", {}).get("command")
                    if cmd:
                        errors += program_errors(cmd, "%s %s" % (w, probe))
        self.assertEqual(errors, [])

    def test_compose_commands(self):
        exe = shutil.which("docker-compose") or "/usr/bin/docker-compose"
        for f in ("deploy/docker/compose.yaml", "deploy/docker/compose.service.yaml"):
            p = run([exe, "-f", path(f), "config"],
                    env={k: v for k, v in os.environ.items() if not k.startswith("POWERFLEX_")})
            self.assertEqual(p.returncode, 0, f + ": " + p.stderr)
            doc = yaml.safe_load(p.stdout)
            errors = []
            for name, svc in doc["services"].items():
                self.assertTrue(svc["image"].startswith("powerflex:"), name)
                cmd = [c.replace("$$", "$") for c in svc["command"]]
                cmd = [re.sub(r'"?\$POWERFLEX_WORKER_ID"?', "w1", c) for c in cmd]
                errors += program_errors(cmd, "%s %s" % (f, name))
                test = svc.get("healthcheck", {}).get("test")
                if isinstance(test, list) and test[0] in ("CMD", "CMD-SHELL"):
                    test = test[1:] if test[0] == "CMD" else shlex.split(test[1])
                elif isinstance(test, str):
                    test = shlex.split(test)
                if test:
                    errors += program_errors(test, "%s %s healthcheck" % (f, name))
            self.assertEqual(errors, [])
            with open(path(f)) as fh:
                self.assertIn('image: powerflex:${POWERFLEX_IMAGE_TAG:-%s}' % self.version, fh.read())

    def test_the_check_can_fail(self):
        errors = "\n".join(
            program_errors(["powerflex-worker", "--idd", "w1", "--threads"], "bad") +
            program_errors(["powerflex-worker", "--domain", "300", "--threads", "two"], "bad") +
            program_errors(["powerflex-coordinator", "--config", "c.toml", "--mode", "flex",
                            "--exit-when-done=1"], "bad") +
            program_errors(["powerflex-coordinator", "--service", "--state-dir", "/s"], "ok") +
            program_errors(["check-health", "/run/powerflex/health.json", "--max-ages", "15"], "bad") +
            program_errors(["powerflex-trainer"], "bad"))
        for why in ("has no option --idd", "--threads needs a value", "required option --cycle",
                    "300 out of [0, 232]", "'two' is not INT", "c.toml is not a file the image has",
                    "'flex' is not one of {fixed,flexible}", "--exit-when-done is a flag",
                    "required option --job-dir", "check-health --max-ages",
                    "not a program of the image"):
            self.assertIn(why, errors)
        self.assertNotIn("ok:", errors)  # the service needs neither --cycle nor --job-dir


class Kustomize(unittest.TestCase):
    def test_resources_exist(self):
        for d in KUSTOMIZATIONS:
            with open(path(d, "kustomization.yaml")) as f:
                kust = yaml.safe_load(f)
            self.assertEqual(kust.get("apiVersion"), "kustomize.config.k8s.io/v1beta1", d)
            self.assertEqual(kust.get("kind"), "Kustomization", d)
            listed = set(kust["resources"])
            for r in listed:
                self.assertTrue(os.path.isfile(path(d, r)), "%s: %s" % (d, r))
            here = {os.path.basename(f) for f in glob.glob(path(d, "*.yaml"))} - {"kustomization.yaml"}
            self.assertEqual(here, listed, "%s: every manifest is a resource" % d)

    @unittest.skipUnless(shutil.which("kubectl"), "no kubectl installed")
    def test_kubectl_kustomize_renders_every_object(self):
        for d in KUSTOMIZATIONS:
            p = run(["kubectl", "kustomize", path(d)])
            self.assertEqual(p.returncode, 0, p.stderr)
            rendered = sorted((x["kind"], x["metadata"]["name"]) for x in yaml.safe_load_all(p.stdout) if x)
            files = sorted((x["kind"], x["metadata"]["name"]) for _, x in manifests(d))
            self.assertEqual(rendered, files, d)


    @unittest.skipUnless(shutil.which("kubectl"), "no kubectl installed")
    def test_insecure_overlay_only_turns_security_off(self):
        def objects(d):
            p = run(["kubectl", "kustomize", path(d)])
            self.assertEqual(p.returncode, 0, p.stderr)
            return {(x["kind"], x["metadata"]["name"]): x for x in yaml.safe_load_all(p.stdout) if x}
        secure, insecure = objects("deploy/k8s"), objects("deploy/k8s-insecure")
        self.assertEqual(set(secure), set(insecure))
        key = ("ConfigMap", "powerflex-job")
        self.assertEqual(secure[key]["data"]["security"], "on")
        self.assertEqual(insecure[key]["data"]["security"], "off")
        insecure[key]["data"]["security"] = "on"
        self.assertEqual(secure, insecure, "the overlay changes more than `security`")


# ---- Security wiring -----------------------------------------------------------------------

# The identity each DDS workload runs with (deploy/security/README.md, "Deployments").
ROLES = {"powerflex-coordinator": "coordinator", "powerflex-worker": "worker",
         "powerflex-controller": "controller", "powerflex-training-service": "coordinator",
         "powerflex-online-controller": "client"}
PKI_MOUNT = "/etc/powerflex/pki"  # the entrypoint's default POWERFLEX_PKI_DIR


def role_files(role):
    return {"ca.pem", "governance.p7s", role + ".pem", role + ".key", "permissions_%s.p7s" % role}


def security_errors(docs):
    """Every way the workloads of docs are not wired as secured by default."""
    errors = []
    configmaps = {d["metadata"]["name"]: d for _, d in docs if d["kind"] == "ConfigMap"}
    for where, d in docs:
        if d.get("kind") not in ("Deployment", "Job"):
            continue
        name = d["metadata"]["name"]
        spec = d["spec"]["template"]["spec"]
        role = ROLES.get(name)
        if role is None:
            errors.append("%s: %s is not a known DDS workload" % (where, name))
            continue
        volumes = {v["name"]: v for v in spec.get("volumes", [])}
        secrets = {n: v["secret"] for n, v in volumes.items() if "secret" in v}
        if spec.get("securityContext", {}).get("fsGroup") is None:
            errors.append("%s: no fsGroup: the Secret's files are not readable by the process" % where)
        for c in spec["containers"]:
            w = "%s/%s" % (where, c["name"])
            env = {e["name"]: e for e in c.get("env", [])}
            if env.get("POWERFLEX_ROLE", {}).get("value") != role:
                errors.append("%s: POWERFLEX_ROLE %r, expected %r"
                              % (w, env.get("POWERFLEX_ROLE", {}).get("value"), role))
            ref = env.get("POWERFLEX_SECURITY", {}).get("valueFrom", {}).get("configMapKeyRef")
            if ref is None:
                errors.append("%s: POWERFLEX_SECURITY does not come from the ConfigMap" % w)
            elif configmaps.get(ref["name"], {}).get("data", {}).get(ref["key"]) != "on":
                errors.append("%s: POWERFLEX_SECURITY is not \"on\" in ConfigMap %s" % (w, ref["name"]))
            for bad in ("POWERFLEX_QOS_FILE", "POWERFLEX_PKI_DIR", "POWERFLEX_DISCOVERY_SERVER"):
                if bad in env:
                    errors.append("%s: sets %s (the entrypoint's secured profile is bypassed)" % (w, bad))
            if any(a == "--qos" or a.startswith("--qos=") for a in
                   (c.get("command") or []) + (c.get("args") or [])):
                errors.append("%s: --qos in its command line replaces the secured profile" % w)
            mounted = [(m["name"], m["mountPath"], bool(m.get("readOnly")))
                       for m in c.get("volumeMounts", []) if m["name"] in secrets]
            want = "powerflex-pki-" + role
            if len(mounted) != 1 or mounted[0][1:] != (PKI_MOUNT, True) or \
                    secrets[mounted[0][0]].get("secretName") != want:
                errors.append("%s: mounts Secrets %s, expected only %s read-only at %s"
                              % (w, [(m[0], secrets[m[0]].get("secretName"), m[1], m[2])
                                     for m in mounted], want, PKI_MOUNT))
                continue
            sec = secrets[mounted[0][0]]
            mode = sec.get("defaultMode", 0o644)
            if mode & 0o040 == 0 or mode & 0o007:
                errors.append("%s: defaultMode %o: expected group-readable, nothing for others"
                              % (w, mode))
            if sec.get("items"):
                errors.append("%s: the Secret's items are renamed or filtered" % w)
    return errors


class Security(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.docs = manifests()
        cls.tmpdir = tempfile.TemporaryDirectory(prefix="k8s-pki-")
        cls.tmp = cls.tmpdir.name
        # The documented install step: make-secrets.sh PKI_DIR | kubectl apply -f -
        cls.make = run(["bash", path("deploy/k8s/make-secrets.sh"), os.path.join(cls.tmp, "pki"),
                        "--prefix", "powerflex", "--domain", "0"])
        cls.secrets = {}
        if cls.make.returncode == 0:
            for d in yaml.safe_load_all(cls.make.stdout):
                if d:
                    cls.secrets[d["metadata"]["name"]] = d

    @classmethod
    def tearDownClass(cls):
        cls.tmpdir.cleanup()

    def test_workloads_are_secured(self):
        self.assertEqual({d["metadata"]["name"] for _, d in self.docs
                          if d["kind"] in ("Deployment", "Job")}, set(ROLES))
        self.assertEqual(security_errors(self.docs), [])

    def test_make_secrets(self):
        self.assertEqual(self.make.returncode, 0, self.make.stderr)
        self.assertEqual(set(self.secrets), {"powerflex-pki-" + r for r in
                                             ("coordinator", "worker", "controller", "client")})
        for name, d in self.secrets.items():
            role = name[len("powerflex-pki-"):]
            self.assertEqual((d["apiVersion"], d["kind"], d["type"]), ("v1", "Secret", "Opaque"))
            self.assertEqual(set(d["data"]), role_files(role), name)
            if kc is not None:
                self.assertEqual(schema_errors(d, name), [])
        # The Secrets hold the PKI's files (the CA key stays in PKI_DIR/ca).
        pki = os.path.join(self.tmp, "pki")
        self.assertTrue(os.path.isfile(os.path.join(pki, "ca", "ca.key")))
        key = base64.b64decode(self.secrets["powerflex-pki-worker"]["data"]["worker.key"])
        with open(os.path.join(pki, "ca", "worker.key"), "rb") as f:
            self.assertEqual(key, f.read())
        # A rerun keeps the PKI: the same Secrets.
        again = run(["bash", path("deploy/k8s/make-secrets.sh"), pki])
        self.assertEqual(again.returncode, 0, again.stderr)
        self.assertEqual(again.stdout, self.make.stdout)
        # Never into the repository.
        bad = run(["bash", path("deploy/k8s/make-secrets.sh"), path("deploy/k8s/pki-here")])
        self.assertEqual(bad.returncode, 2)
        self.assertIn("private keys must stay out of it", bad.stderr)
        self.assertFalse(os.path.exists(path("deploy/k8s/pki-here")))

    def test_each_container_renders_its_secured_profile(self):
        # The image's entrypoint with the container's environment (ConfigMap values, the pod
        # name), its Secret decoded into a directory as the kubelet mounts it, and the peers'
        # Service name replaced by 127.0.0.1 (no cluster DNS here).
        self.assertEqual(self.make.returncode, 0, self.make.stderr)
        configmaps = {d["metadata"]["name"]: d for _, d in self.docs if d["kind"] == "ConfigMap"}
        share = os.path.join(self.tmp, "share")
        if not os.path.isdir(share):
            os.makedirs(share)
            os.symlink(path("deploy/qos"), os.path.join(share, "qos"))
            os.symlink(path("deploy/security"), os.path.join(share, "security"))
        checked = 0
        for where, spec in pod_specs(self.docs):
            for c in spec["containers"]:
                env = container_env(c, configmaps)
                mount = next(m for m in c["volumeMounts"] if m["mountPath"] == PKI_MOUNT)
                vol = next(v for v in spec["volumes"] if v["name"] == mount["name"])
                secret = self.secrets[vol["secret"]["secretName"]]
                d = os.path.join(self.tmp, "mnt-" + where.replace("#", "-"))
                os.makedirs(d, exist_ok=True)
                for k, v in secret["data"].items():
                    with open(os.path.join(d, k), "wb") as f:
                        f.write(base64.b64decode(v))
                if "POWERFLEX_PEERS" in env:
                    env["POWERFLEX_PEERS"] = "127.0.0.1"
                env.update(PATH=os.environ.get("PATH", "/usr/bin:/bin"), POWERFLEX_SHARE_DIR=share,
                           POWERFLEX_PKI_DIR=d, POWERFLEX_PKI_WAIT="0", SKIP_DEFAULT_XML_FILE="1",
                           POWERFLEX_RUN_DIR=os.path.join(self.tmp, "run-" + where.replace("#", "-")))
                p = run(["sh", path("deploy/docker/entrypoint.sh"), "sh", "-c",
                         'echo "$POWERFLEX_QOS_FILE"; cat "$POWERFLEX_QOS_FILE"'], env=env)
                self.assertEqual(p.returncode, 0, "%s: %s" % (where, p.stderr))
                qos_file, text = p.stdout.split("\n", 1)
                self.assertTrue(os.path.isfile(qos_file), where)
                uris = set(re.findall(r"file://([^<\s]+)", text))
                role = ROLES[next(dd for w, dd in self.docs if w == where)["metadata"]["name"]]
                self.assertEqual({os.path.basename(u) for u in uris}, role_files(role), where)
                self.assertEqual({os.path.dirname(u) for u in uris}, {d}, where)
                self.assertTrue(set(map(os.path.basename, uris)) <= set(secret["data"]), where)
                self.assertIn("builtin.AES-GCM-GMAC", text, where)
                checked += 1
        self.assertEqual(checked, len(ROLES))

    def test_the_check_can_fail(self):
        def errors_of(name, mutate):
            docs = copy.deepcopy(self.docs)
            d = next(d for _, d in docs if d["metadata"]["name"] == name and
                     d["kind"] in ("Deployment", "Job"))
            mutate(d["spec"]["template"]["spec"], docs)
            return "\n".join(security_errors(docs))

        def secret(name):
            return lambda spec, docs: next(v for v in spec["volumes"] if v["name"] == "pki")[
                "secret"].__setitem__("secretName", name)

        def extra_mount(spec, docs):
            spec["volumes"].append({"name": "other", "secret": {"secretName": "powerflex-pki-coordinator"}})
            spec["containers"][0]["volumeMounts"].append({"name": "other", "mountPath": "/x"})

        def env(name, value):
            def f(spec, docs):
                for e in spec["containers"][0]["env"]:
                    if e["name"] == name:
                        e.clear()
                        e.update({"name": name, "value": value})
            return f

        def writable(spec, docs):
            next(m for m in spec["containers"][0]["volumeMounts"] if m["name"] == "pki").pop("readOnly")

        def security_off(spec, docs):
            next(d for _, d in docs if d["kind"] == "ConfigMap")["data"]["security"] = "off"
        for name, mutate, why in (
                ("powerflex-worker", secret("powerflex-pki-coordinator"), "expected only powerflex-pki-worker"),
                ("powerflex-controller", extra_mount, "expected only powerflex-pki-controller"),
                ("powerflex-worker", writable, "read-only"),
                ("powerflex-worker", env("POWERFLEX_ROLE", "coordinator"), "POWERFLEX_ROLE 'coordinator'"),
                ("powerflex-coordinator", env("POWERFLEX_SECURITY", "off"), "does not come from the ConfigMap"),
                ("powerflex-worker", security_off, "is not \"on\""),
                ("powerflex-worker", lambda s, d: s["securityContext"].pop("fsGroup"), "no fsGroup"),
                ("powerflex-worker", lambda s, d: next(v for v in s["volumes"] if v["name"] == "pki")[
                    "secret"].__setitem__("defaultMode", 0o444), "nothing for others"),
                ("powerflex-worker", lambda s, d: s["containers"][0]["args"].extend(
                    ["--qos", "/usr/local/share/powerflex/qos/powerflex_lan.xml"]), "--qos in its command line"),
                ("powerflex-online-controller", lambda s, d: s["containers"][0]["env"].append(
                    {"name": "POWERFLEX_QOS_FILE", "value": "/x.xml"}), "sets POWERFLEX_QOS_FILE")):
            self.assertIn(why, errors_of(name, mutate), (name, why))


if __name__ == "__main__":
    if len(sys.argv) != 6:
        sys.exit("usage: k8s_manifests_test.py SOURCE_DIR POWERFLEX COORDINATOR WORKER CONTROLLER")
    SRC = os.path.abspath(sys.argv[1])
    for exe in sys.argv[2:]:
        BINARIES[os.path.basename(exe)] = exe
    unittest.main(argv=[sys.argv[0], "-v"])
