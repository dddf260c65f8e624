#!/usr/bin/python3
"""Structure of the deployment files, checked without Docker, Kubernetes or a systemd boot:

  compose   `docker-compose config` (Debian's docker-compose) accepts deploy/docker/compose.yaml;
            the services, a scalable worker (no container_name, hostname, fixed id or host
            port), the job volume, every process but the coordinator announcing itself to it
  compose security  both compose files: a one-shot pki service runs install-pki.sh into one
            volume per role (and the CA's); every DDS service runs as its role
            (POWERFLEX_ROLE), secured unless POWERFLEX_SECURITY=off, after pki, and mounts
            only its own role's volume, read-only, at the entrypoint's POWERFLEX_PKI_DIR; the
            entrypoint, run here with each service's environment on the files the pki step
            makes for that volume, renders a secured profile that names only files of that
            volume, and refuses to run a DDS process without them (the checker is also run on
            broken files, so it can fail)
  Dockerfile  every stage FROM debian:12, a build and a runtime stage, no non-Debian sources,
            runtime packages known to apt, files it copies exist, entrypoint parses (sh -n),
            the build stage installs with `cmake --install` (no hand-copied file list)
            (tests/container/container_test.sh builds and runs the image; k8s_manifests_test.py
            checks the manifests against the Kubernetes API schema)
  k8s       every document has apiVersion/kind/metadata.name; selectors match template labels;
            containers have image and command/args, readiness probes, env for every $(VAR),
            mounts for declared volumes; claims and ConfigMap keys referenced exist; the Service
            selects the coordinator's pods on the domain's discovery port
  systemd   `systemd-analyze verify` of the worker unit (binary path pointed at an executable
            that exists), restart policy, EnvironmentFile, hardening, variables defined
  check-health and make_profiles.py's argument errors

  deploy_files_test.py SOURCE_DIR
"""

import copy
import glob
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import unittest
import xml.etree.ElementTree as ET

import yaml

SRC = None


def path(*p):
    return os.path.join(SRC, *p)


def run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, **kw)


class Compose(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        exe = shutil.which("docker-compose") or "/usr/bin/docker-compose"
        p = run([exe, "-f", path("deploy/docker/compose.yaml"), "config"],
                env={k: v for k, v in os.environ.items() if not k.startswith("POWERFLEX_")})
        cls.rc, cls.err = p.returncode, p.stderr
        cls.doc = yaml.safe_load(p.stdout) if p.returncode == 0 else None

    def setUp(self):
        self.assertEqual(self.rc, 0, "docker-compose config failed: " + self.err)

    def test_services_and_volume(self):
        s = self.doc["services"]
        self.assertEqual(set(s), {"pki", "coordinator", "worker", "controller"})
        self.assertIn("powerflex-data", self.doc["volumes"])
        for name in ("coordinator", "controller"):
            vols = [v if isinstance(v, str) else "%s:%s" % (v["source"], v["target"])
                    for v in s[name].get("volumes", [])]
            self.assertTrue(any(v.startswith("powerflex-data:/var/lib/powerflex") for v in vols),
                            "%s: %s" % (name, vols))
        self.assertIn("build", s["pki"])
        images = {svc["image"] for svc in s.values()}
        self.assertEqual(len(images), 1, images)

    def test_worker_scales(self):
        w = self.doc["services"]["worker"]
        for key in ("container_name", "hostname", "ports"):
            self.assertNotIn(key, w, "a fixed %s breaks --scale worker=N" % key)
        cmd = " ".join(w["command"])
        m = re.search(r"--id\s+(\S+)", cmd)
        self.assertIsNotNone(m, cmd)
        self.assertIn("POWERFLEX_WORKER_ID", m.group(1), "the id must come from the hostname")
        with open(path("deploy/docker/entrypoint.sh")) as f:
            self.assertIn('POWERFLEX_WORKER_ID="${POWERFLEX_WORKER_ID:-$(hostname)}"', f.read())

    def test_processes_find_the_coordinator(self):
        s = self.doc["services"]
        self.assertNotIn("POWERFLEX_PEERS", s["coordinator"]["environment"])
        for name in ("worker", "controller"):
            self.assertEqual(s[name]["environment"]["POWERFLEX_PEERS"], "coordinator", name)
        for name in ("coordinator", "worker", "controller"):
            self.assertNotIn("POWERFLEX_DISCOVERY_SERVER", s[name]["environment"], name)
            self.assertIn("--health-file", " ".join(s[name]["command"]), name)


# The DDS services of each compose file and the identity each must run with.
COMPOSE_ROLES = {
    "deploy/docker/compose.yaml": {"coordinator": "coordinator", "worker": "worker",
                                   "controller": "controller"},
    "deploy/docker/compose.service.yaml": {"training-service": "coordinator", "worker": "worker",
                                           "online-controller": "client"},
}
PKI_MOUNT = "/etc/powerflex/pki"  # the entrypoint's default POWERFLEX_PKI_DIR
ROLE_FILES = lambda role: {"ca.pem", "governance.p7s", role + ".pem", role + ".key",
                           "permissions_%s.p7s" % role}


def compose_config(f, **env):
    exe = shutil.which("docker-compose") or "/usr/bin/docker-compose"
    clean = {k: v for k, v in os.environ.items() if not k.startswith("POWERFLEX_")}
    clean.update(env)
    p = run([exe, "-f", path(f), "config"], env=clean)
    if p.returncode != 0:
        raise AssertionError("docker-compose config %s: %s" % (f, p.stderr))
    return yaml.safe_load(p.stdout)


def mounts(svc):
    """[(source, target, read_only)] of a service's volumes, short or long syntax."""
    out = []
    for v in svc.get("volumes", []):
        if isinstance(v, str):
            parts = v.split(":")
            out.append((parts[0], parts[1], len(parts) > 2 and "ro" in parts[2].split(",")))
        else:
            out.append((v.get("source"), v.get("target"), bool(v.get("read_only"))))
    return out


def compose_security_errors(doc, roles):
    """Every way a `docker-compose config` document is not secured as deploy/security/README.md
    says; roles: {service: role}. Returns (errors, {service: pki volume})."""
    errors, volume_of = [], {}
    s = doc["services"]
    pki = s.get("pki")
    if pki is None:
        return ["no pki service"], volume_of
    cmd = pki.get("command") or []
    if not cmd or not cmd[0].endswith("/security/install-pki.sh") or len(cmd) < 3:
        errors.append("pki: command %r is not install-pki.sh CA_DIR ROLES_DIR ..." % cmd)
        return errors, volume_of
    ca_dir, roles_dir = cmd[1], cmd[2]
    if pki.get("restart", "no") != "no":
        errors.append("pki: a one-shot service needs restart: \"no\"")
    pki_vols = {t: src for src, t, _ in mounts(pki)}
    if ca_dir not in pki_vols:
        errors.append("pki: the CA directory %s is not on a volume (a new CA at every start)" % ca_dir)
    ca_volume = pki_vols.get(ca_dir)
    for name, svc in s.items():
        if name == "pki":
            continue
        env = svc.get("environment") or {}
        role = roles.get(name)
        if role is None:
            errors.append("%s: a service that is not a known DDS role" % name)
            continue
        if env.get("POWERFLEX_ROLE") != role:
            errors.append("%s: POWERFLEX_ROLE %r, expected %r" % (name, env.get("POWERFLEX_ROLE"), role))
        if env.get("POWERFLEX_SECURITY", "on") != "on":
            errors.append("%s: POWERFLEX_SECURITY %r by default" % (name, env.get("POWERFLEX_SECURITY")))
        if "POWERFLEX_QOS_FILE" in env or "POWERFLEX_PKI_DIR" in env:
            errors.append("%s: sets the profile or PKI directory itself" % name)
        cmd = " ".join(svc.get("command") or [])
        if re.search(r"(^|\s)--qos(=|\s|$)", cmd):
            errors.append("%s: --qos in its command replaces the secured profile" % name)
        if "pki" not in (svc.get("depends_on") or {}):
            errors.append("%s: does not depend on pki" % name)
        mine = [(src, t, ro) for src, t, ro in mounts(svc) if src in pki_vols.values()]
        want = pki_vols.get("%s/%s" % (roles_dir, role))
        if want is None:
            errors.append("pki: no volume for role %s at %s/%s" % (role, roles_dir, role))
        elif mine != [(want, PKI_MOUNT, True)]:
            errors.append("%s: mounts %s of the pki volumes, expected only %s:%s:ro"
                          % (name, mine, want, PKI_MOUNT))
        if ca_volume is not None and any(src == ca_volume for src, _, _ in mounts(svc)):
            errors.append("%s: mounts the CA volume %s" % (name, ca_volume))
        volume_of[name] = want
    return errors, volume_of


ENTRYPOINT_SHARE = None


def share_dir(tmp):
    """The image's /usr/local/share/powerflex from the sources (the install rules' layout)."""
    d = os.path.join(tmp, "share")
    if not os.path.isdir(d):
        os.makedirs(d)
        os.symlink(path("deploy/qos"), os.path.join(d, "qos"))
        os.symlink(path("deploy/security"), os.path.join(d, "security"))
    return d


def entrypoint(tmp, env, cmd):
    """Runs deploy/docker/entrypoint.sh CMD... with env (and the sources as its share dir)."""
    full = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "POWERFLEX_SHARE_DIR": share_dir(tmp),
            "POWERFLEX_PKI_WAIT": "0", "SKIP_DEFAULT_XML_FILE": "1"}
    full.update(env)
    return run(["sh", path("deploy/docker/entrypoint.sh")] + cmd, env=full)


def rendered_profile_errors(tmp, name, env, pki_dir, role):
    """The entrypoint with a service's environment, its PKI directory at pki_dir (what the pki
    step put in its volume) and host names replaced by 127.0.0.1 (no compose DNS here): the
    profile it points POWERFLEX_QOS_FILE at must be secured with the role's files of pki_dir."""
    env = dict(env)
    if "POWERFLEX_PEERS" in env:
        env["POWERFLEX_PEERS"] = "127.0.0.1"
    env.update(POWERFLEX_PKI_DIR=pki_dir, POWERFLEX_RUN_DIR=os.path.join(tmp, "run-" + name))
    p = entrypoint(tmp, env, ["sh", "-c", 'cat "$POWERFLEX_QOS_FILE"'])
    if p.returncode != 0:
        return ["%s: the entrypoint failed: %s" % (name, p.stderr.strip())]
    uris = set(re.findall(r"file://([^<\s]+)", p.stdout))
    errors = []
    if {os.path.basename(u) for u in uris} != ROLE_FILES(role):
        errors.append("%s: the profile names %s, expected the %s files" % (name, sorted(uris), role))
    for u in uris:
        if os.path.dirname(u) != pki_dir or not os.path.isfile(u):
            errors.append("%s: the profile names %s, not a file of its PKI volume" % (name, u))
    for plugin in ("builtin.PKI-DH", "builtin.Access-Permissions", "builtin.AES-GCM-GMAC"):
        if plugin not in p.stdout:
            errors.append("%s: the profile does not enable %s" % (name, plugin))
    return errors


class ComposeSecurity(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        # The pki service's step once (its command, paths moved under a scratch directory):
        # the same command in both files (checked below).
        cls.docs = {f: compose_config(f, POWERFLEX_DOMAIN="7", POWERFLEX_PREFIX="pf")
                    for f in COMPOSE_ROLES}
        cls.tmpdir = tempfile.TemporaryDirectory(prefix="deploy-pki-")
        cls.tmp = cls.tmpdir.name
        cmd = cls.docs["deploy/docker/compose.yaml"]["services"]["pki"]["command"]
        cls.pki_cmd = cmd
        cls.install = run(["bash", path("deploy/security/install-pki.sh"), cls.here(cmd[1]),
                           cls.here(cmd[2])] + cmd[3:])

    @classmethod
    def tearDownClass(cls):
        cls.tmpdir.cleanup()

    @classmethod
    def here(cls, p):
        return os.path.join(cls.tmp, p.lstrip("/"))

    def test_secured_by_default(self):
        for f, roles in COMPOSE_ROLES.items():
            errors, _ = compose_security_errors(compose_config(f), roles)
            self.assertEqual(errors, [], f)

    def test_unsecured_only_when_asked(self):
        for f, roles in COMPOSE_ROLES.items():
            doc = compose_config(f, POWERFLEX_SECURITY="off")
            for name in roles:
                self.assertEqual(doc["services"][name]["environment"]["POWERFLEX_SECURITY"], "off")

    def test_each_service_renders_its_own_secured_profile(self):
        # The pki service's step (its command, paths moved under a scratch directory), then the
        # entrypoint of each DDS service on the directory of the volume it mounts.
        self.assertEqual(self.install.returncode, 0, self.install.stderr)
        tmp, here = self.tmp, self.here
        for f, roles in COMPOSE_ROLES.items():
            doc = self.docs[f]
            errors, volume_of = compose_security_errors(doc, roles)
            self.assertEqual(errors, [], f)
            cmd = doc["services"]["pki"]["command"]
            self.assertEqual(cmd, self.pki_cmd, f)
            self.assertEqual(cmd[3:], ["--prefix", "pf", "--domain", "7"], f)
            targets = {src: t for src, t, _ in mounts(doc["services"]["pki"])}
            for name, role in roles.items():
                d = here(targets[volume_of[name]])
                self.assertEqual(set(os.listdir(d)), ROLE_FILES(role), name)
                env = doc["services"][name]["environment"]
                self.assertEqual(rendered_profile_errors(tmp, name, env, d, role), [], f)
            # Secured without the files, the entrypoint refuses to start a process.
            env = dict(doc["services"]["worker"]["environment"], POWERFLEX_PEERS="127.0.0.1",
                       POWERFLEX_PKI_DIR=here("empty"), POWERFLEX_RUN_DIR=here("run-x"))
            p = entrypoint(tmp, env, ["powerflex-worker", "--id", "w1"])
            self.assertEqual(p.returncode, 2)
            self.assertIn("POWERFLEX_SECURITY=off", p.stderr)
            env.pop("POWERFLEX_ROLE")
            p = entrypoint(tmp, env, ["powerflex-worker", "--id", "w1"])
            self.assertEqual(p.returncode, 2)
            self.assertIn("needs POWERFLEX_ROLE", p.stderr)

    def test_the_check_can_fail(self):
        f = "deploy/docker/compose.yaml"
        good = compose_config(f)
        roles = COMPOSE_ROLES[f]

        def errors_of(mutate):
            doc = copy.deepcopy(good)
            mutate(doc["services"])
            return "\n".join(compose_security_errors(doc, roles)[0])

        def mount(name, src, target, ro):
            return lambda s: s[name].__setitem__("volumes", [
                {"type": "volume", "source": src, "target": target, "read_only": ro}])
        for mutate, why in (
                (mount("worker", "powerflex-pki-coordinator", PKI_MOUNT, True), "expected only"),
                (mount("worker", "powerflex-pki-worker", PKI_MOUNT, False), "expected only"),
                (lambda s: s["controller"]["volumes"].append(
                    {"type": "volume", "source": "powerflex-pki-ca", "target": "/x"}),
                 "mounts the CA volume"),
                (lambda s: s["worker"]["environment"].__setitem__("POWERFLEX_ROLE", "coordinator"),
                 "POWERFLEX_ROLE 'coordinator'"),
                (lambda s: s["worker"]["environment"].__setitem__("POWERFLEX_SECURITY", "off"),
                 "POWERFLEX_SECURITY 'off' by default"),
                (lambda s: s["controller"].pop("depends_on"), "does not depend on pki"),
                (lambda s: s["coordinator"]["command"].extend(["--qos", "/x.xml"]), "--qos in its command"),
                (lambda s: s["pki"].__setitem__("volumes", s["pki"]["volumes"][1:]),
                 "not on a volume")):
            self.assertIn(why, errors_of(mutate))
        # The rendered profile's check: the coordinator's files for a worker are refused.
        self.assertEqual(self.install.returncode, 0, self.install.stderr)
        env = dict(good["services"]["worker"]["environment"], POWERFLEX_ROLE="coordinator")
        errs = rendered_profile_errors(self.tmp, "bad-worker", env,
                                       self.here(self.pki_cmd[2] + "/coordinator"), "worker")
        self.assertTrue(any("expected the worker files" in e for e in errs), errs)


class Dockerfile(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        with open(path("deploy/docker/Dockerfile")) as f:
            text = f.read()
        # Join continuation lines; drop comments.
        cls.lines = [l.strip() for l in re.sub(r"\\\n", " ", text).splitlines()
                     if l.strip() and not l.strip().startswith("#")]

    def test_stages_are_debian_12(self):
        froms = [l.split() for l in self.lines if l.upper().startswith("FROM ")]
        self.assertGreaterEqual(len(froms), 2, "multi-stage: build and runtime")
        for f in froms:
            self.assertEqual(f[1], "debian:12", f)
        names = [f[3] for f in froms if len(f) >= 4 and f[2].upper() == "AS"]
        self.assertEqual(names, ["build", "runtime"])
        copies = [l for l in self.lines if l.startswith("COPY --from=")]
        self.assertTrue(copies and all(l.startswith("COPY --from=build ") for l in copies))
        runtime = self.lines[self.lines.index(next(l for l in self.lines
                                                   if l.endswith("AS runtime"))):]
        self.assertFalse(any("cmake" in l or "install-deps" in l for l in runtime),
                         "the runtime stage builds nothing")

    def test_installs_with_cmake_install(self):
        start = next(i for i, l in enumerate(self.lines) if l.endswith("AS build"))
        end = next(i for i, l in enumerate(self.lines) if l.endswith("AS runtime"))
        build = " ".join(self.lines[start:end])
        self.assertIn("-DPOWERFLEX_BUILD_TESTS=OFF", build)
        self.assertIn("-DPOWERFLEX_BUILD_BENCH=OFF", build)
        self.assertIn("install-deps.sh --build-only", build)
        for component in ("runtime", "container"):
            self.assertRegex(build, r"DESTDIR=/stage cmake --install /build --component %s\b"
                             % component)
        # No hand-copied file list: the install rules (cmake/PowerflexInstall.cmake) decide.
        self.assertIsNone(re.search(r"(^|&&|\s)(cp|mv|install)\s", build), build)
        self.assertIn("COPY --from=build /stage/ /", self.lines)

    def test_debian_packages_only(self):
        text = "\n".join(self.lines)
        for bad in (r"\bcurl\b", r"\bwget\b", r"\bpip3?\b", r"\bnpm\b", r"add-apt-repository",
                    r"sources\.list", r"^ADD\s+https?://", r"apt-key", r"\.deb\b"):
            self.assertIsNone(re.search(bad, text, re.M), bad)
        runtime_install = [l for l in self.lines if "apt-get install" in l]
        self.assertEqual(len(runtime_install), 1)
        words = runtime_install[0].split("apt-get install", 1)[1].split("&&")[0].split()
        pkgs = [w for w in words if not w.startswith("-")]
        self.assertIn("python3", pkgs)
        self.assertIn("libfastrtps2.9", pkgs)
        self.assertIn("fastdds-tools", pkgs)
        if shutil.which("apt-cache"):
            for p in pkgs:
                self.assertEqual(run(["apt-cache", "show", p]).returncode, 0,
                                 "%s is not a package apt knows" % p)

    def test_copied_sources_exist(self):
        text = " ".join(self.lines)
        for rel in re.findall(r"\b((?:tools|deploy)/[\w./*-]+)", text):
            self.assertTrue(glob.glob(path(rel)), rel)
        self.assertEqual(run(["sh", "-n", path("deploy/docker/entrypoint.sh")]).returncode, 0)


def k8s_docs():
    docs = []
    for f in sorted(glob.glob(path("deploy/k8s/*.yaml"))):
        if os.path.basename(f) == "kustomization.yaml":
            continue
        with open(f) as fh:
            docs += [(os.path.basename(f), d) for d in yaml.safe_load_all(fh) if d is not None]
    return docs


class Kubernetes(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.docs = k8s_docs()
        cls.by_kind = {}
        for f, d in cls.docs:
            cls.by_kind.setdefault(d.get("kind"), {})[d.get("metadata", {}).get("name")] = d

    def test_every_document_is_named_and_listed(self):
        with open(path("deploy/k8s/kustomization.yaml")) as f:
            kust = yaml.safe_load(f)
        files = {os.path.basename(f) for f in glob.glob(path("deploy/k8s/*.yaml"))}
        self.assertEqual(set(kust["resources"]), files - {"kustomization.yaml"})
        for f, d in self.docs:
            for key in ("apiVersion", "kind"):
                self.assertTrue(d.get(key), "%s: %s" % (f, key))
            self.assertTrue(d.get("metadata", {}).get("name"), f)
        kinds = {k: set(v) for k, v in self.by_kind.items()}
        self.assertEqual(kinds["Deployment"], {"powerflex-worker", "powerflex-controller"})
        self.assertEqual(kinds["Job"], {"powerflex-coordinator"})
        self.assertEqual(kinds["Service"], {"powerflex-coordinator"})
        self.assertIn("powerflex-jobs", kinds["PersistentVolumeClaim"])
        self.assertGreater(self.by_kind["Deployment"]["powerflex-worker"]["spec"]["replicas"], 1)

    def workloads(self):
        for kind in ("Deployment", "Job"):
            for name, d in self.by_kind.get(kind, {}).items():
                yield kind, name, d

    def test_workloads(self):
        claims = set(self.by_kind["PersistentVolumeClaim"])
        configmaps = self.by_kind.get("ConfigMap", {})
        for kind, name, d in self.workloads():
            tmpl = d["spec"]["template"]
            labels = tmpl["metadata"]["labels"]
            if kind == "Deployment":
                sel = d["spec"]["selector"]["matchLabels"]
                self.assertTrue(sel and all(labels.get(k) == v for k, v in sel.items()), name)
            else:
                self.assertIn(tmpl["spec"]["restartPolicy"], ("OnFailure", "Never"), name)
            vols = {v["name"]: v for v in tmpl["spec"].get("volumes", [])}
            for v in vols.values():
                if "persistentVolumeClaim" in v:
                    self.assertIn(v["persistentVolumeClaim"]["claimName"], claims, name)
            for c in tmpl["spec"]["containers"]:
                where = "%s/%s" % (name, c["name"])
                self.assertTrue(c.get("image"), where)
                self.assertTrue(c.get("command") or c.get("args"), where)
                probe = c.get("readinessProbe", {})
                self.assertTrue(probe.get("exec", {}).get("command"), where + ": readinessProbe")
                env = {e["name"] for e in c.get("env", [])}
                for e in c.get("env", []):
                    ref = e.get("valueFrom", {}).get("configMapKeyRef")
                    if ref:
                        self.assertIn(ref["key"], configmaps[ref["name"]]["data"], where)
                for arg in (c.get("command") or []) + (c.get("args") or []):
                    for var in re.findall(r"\$\(([A-Za-z_][A-Za-z0-9_]*)\)", arg):
                        self.assertIn(var, env, "%s: $(%s) undefined" % (where, var))
                for m in c.get("volumeMounts", []):
                    self.assertIn(m["name"], vols, where)
                args = c.get("args")
                self.assertEqual(probe["exec"]["command"][0], "check-health", where)
                self.assertEqual(args[args.index("--health-file") + 1],
                                 probe["exec"]["command"][1], where)
                mounted = [m["mountPath"] for m in c["volumeMounts"]]
                self.assertIn(os.path.dirname(probe["exec"]["command"][1]), mounted, where)
                self.assertIn("POWERFLEX_ROLE", env, where)
                self.assertNotIn("POWERFLEX_DISCOVERY_SERVER", env, where)

    def test_coordinator_job_dir_on_the_claim(self):
        spec = self.by_kind["Job"]["powerflex-coordinator"]["spec"]["template"]["spec"]
        c = spec["containers"][0]
        job_dir = c["args"][c["args"].index("--job-dir") + 1]
        mount = next(m for m in c["volumeMounts"] if job_dir.startswith(m["mountPath"] + "/"))
        vol = next(v for v in spec["volumes"] if v["name"] == mount["name"])
        self.assertEqual(vol["persistentVolumeClaim"]["claimName"], "powerflex-jobs")

    def test_workers_have_unique_ids(self):
        c = self.by_kind["Deployment"]["powerflex-worker"]["spec"]["template"]["spec"]["containers"][0]
        self.assertEqual(c["args"][c["args"].index("--id") + 1], "$(POD_NAME)")
        pod = next(e for e in c["env"] if e["name"] == "POD_NAME")
        self.assertEqual(pod["valueFrom"]["fieldRef"]["fieldPath"], "metadata.name")

    def test_service_selects_the_coordinator(self):
        # The Service every other process announces itself to (ConfigMap `peers`) selects the
        # one-job coordinator's pod and the training service's, nothing else, on the discovery
        # port of participant 0 of the ConfigMap's domain (7410 + 250 x domain, Fast DDS).
        svc = self.by_kind["Service"]["powerflex-coordinator"]
        sel = svc["spec"]["selector"]
        with open(path("deploy/k8s/service/training-service.yaml")) as f:
            service_docs = [d for d in yaml.safe_load_all(f) if d]
        pods = {n: d["spec"]["template"]["metadata"]["labels"] for _, n, d in self.workloads()}
        pods.update({d["metadata"]["name"]: d["spec"]["template"]["metadata"]["labels"]
                     for d in service_docs if d["kind"] == "Deployment"})
        selects = lambda labels: all(labels.get(k) == v for k, v in sel.items())
        self.assertEqual({n for n, l in pods.items() if selects(l)},
                         {"powerflex-coordinator", "powerflex-training-service"})
        data = self.by_kind["ConfigMap"]["powerflex-job"]["data"]
        port = 7410 + 250 * int(data["domain"])
        sport = svc["spec"]["ports"]
        self.assertEqual([(p["port"], p["targetPort"], p["protocol"]) for p in sport],
                         [(port, port, "UDP")])
        self.assertEqual(data["peers"], svc["metadata"]["name"])


class Systemd(unittest.TestCase):
    UNIT = "deploy/systemd/powerflex-worker@.service"

    def setUp(self):
        with open(path(self.UNIT)) as f:
            self.text = f.read()
        self.keys = {}
        for line in re.sub(r"\\\n", " ", self.text).splitlines():
            m = re.match(r"^([A-Za-z]+)=(.*)$", line.strip())
            if m:
                self.keys.setdefault(m.group(1), []).append(m.group(2))

    def test_structure(self):
        for section in ("[Unit]", "[Service]", "[Install]"):
            self.assertIn(section, self.text)
        self.assertEqual(self.keys["Restart"], ["on-failure"])
        self.assertIn("/etc/powerflex/worker.env", self.keys["EnvironmentFile"])
        self.assertIn("--id %i", self.keys["ExecStart"][0])
        for key, want in (("NoNewPrivileges", "yes"), ("ProtectSystem", "strict"),
                          ("ProtectHome", "yes"), ("PrivateTmp", "yes"),
                          ("CapabilityBoundingSet", "")):
            self.assertEqual(self.keys.get(key), [want], key)
        with open(path("deploy/systemd/worker.env")) as f:
            defined = set(re.findall(r"^([A-Z_]+)=", f.read(), re.M))
        used = set(re.findall(r"\$\{([A-Z_]+)\}", self.keys["ExecStart"][0]))
        self.assertTrue(used and used <= defined, used - defined)

    @unittest.skipUnless(shutil.which("systemd-analyze"), "systemd-analyze not installed")
    def test_systemd_analyze_verify(self):
        with tempfile.TemporaryDirectory(prefix="deploy-unit-") as d:
            # verify checks that the binary exists; point it at one that does.
            text = self.text.replace("/usr/local/bin/powerflex-worker", shutil.which("true"))
            unit = os.path.join(d, "powerflex-worker@.service")
            with open(unit, "w") as f:
                f.write(text)
            os.symlink(unit, os.path.join(d, "powerflex-worker@w1.service"))
            p = run(["systemd-analyze", "verify", os.path.join(d, "powerflex-worker@w1.service")])
            self.assertEqual(p.returncode, 0, p.stderr)
            self.assertEqual(p.stderr.strip(), "")
            with open(unit, "a") as f:  # the check can fail
                f.write("[Service]\nRestartt=always\n")
            p = run(["systemd-analyze", "verify", os.path.join(d, "powerflex-worker@w1.service")])
            self.assertIn("Restartt", p.stderr)


class CheckHealth(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory(prefix="deploy-health-")
        self.file = os.path.join(self.tmp.name, "health.json")

    def tearDown(self):
        self.tmp.cleanup()

    def check(self, doc, *args):
        if doc is not None:
            with open(self.file, "w") as f:
                f.write(doc if isinstance(doc, str) else json.dumps(doc))
        return run(["/usr/bin/python3", path("tools/health/check-health"), self.file, *args])

    def doc(self, **kw):
        d = {"role": "worker", "id": "w1", "state": "idle", "ready": True,
             "updated_unix_s": time.time()}
        d.update(kw)
        return d

    def test_ready_and_fresh(self):
        self.assertEqual(self.check(self.doc()).returncode, 0)
        self.assertEqual(self.check(self.doc(), "--role", "worker").returncode, 0)

    def test_not_ready(self):
        now = time.time()
        for doc, args, why in (
                (self.doc(ready=False, state="starting"), (), "not ready"),
                (self.doc(updated_unix_s=now - 60), ("--max-age", "15"), "stale"),
                (self.doc(updated_unix_s=now + 3600), (), "future"),
                (self.doc(ready="yes"), (), "'ready'"),
                ({"role": "worker", "ready": True, "updated_unix_s": now}, (), "missing key"),
                (self.doc(), ("--role", "coordinator"), "role"),
                ("{not json", (), "unreadable"),
                ("[1, 2]", (), "not a JSON object")):
            p = self.check(doc, *args)
            self.assertEqual(p.returncode, 1, (doc, p.stderr))
            self.assertIn(why, p.stderr)
            self.assertIn(self.file, p.stderr)
        os.remove(self.file)
        p = self.check(None)
        self.assertEqual(p.returncode, 1)
        self.assertIn("no health file", p.stderr)

    def test_usage(self):
        self.assertEqual(self.check(self.doc(), "--max-age").returncode, 2)
        self.assertEqual(self.check(self.doc(), "--max-age", "-1").returncode, 2)
        self.assertEqual(self.check(self.doc(), "--bogus").returncode, 2)


class MakeProfiles(unittest.TestCase):
    def test_bad_server_arguments(self):
        with tempfile.TemporaryDirectory(prefix="deploy-qos-") as d:
            out = os.path.join(d, "c.xml")
            script = path("deploy/qos/make_profiles.py")
            for value, why in (("nohost", "HOST:PORT"), ("h:0", "1..65535"),
                               ("h:70000", "1..65535"),
                               ("no-such-host.invalid:11811", "does not resolve")):
                p = run(["/usr/bin/python3", script, "--discovery-server", value, "--out", out])
                self.assertEqual(p.returncode, 2, value)
                self.assertIn(why, p.stderr)
                self.assertFalse(os.path.exists(out))
            p = run(["/usr/bin/python3", script, "--discovery-server", "127.0.0.1:7777",
                     "--server-id", "3", "--out", out])
            self.assertEqual(p.returncode, 0, p.stderr)
            with open(out) as f:
                text = f.read()
            self.assertIn('<RemoteServer prefix="44.53.03.5f.45.50.52.4f.53.49.4d.41">', text)
            self.assertIn("<port>7777</port>", text)
            self.assertNotIn("PLACEHOLDER", text)

    def test_peers(self):
        # --peers: the LAN participant with these initial peers (resolved, deduplicated, no
        # port: Fast DDS fills in the domain's discovery ports), the endpoints unchanged.
        with tempfile.TemporaryDirectory(prefix="deploy-qos-") as d:
            out = os.path.join(d, "p.xml")
            script = path("deploy/qos/make_profiles.py")
            for args, why in ((["--peers", "h:7410"], "no ports"), (["--peers", ""], "HOST[,HOST"),
                              (["--peers", "no-such-host.invalid"], "does not resolve"),
                              (["--peers", "a", "--discovery-server", "a:1"], "exclude each other")):
                p = run(["/usr/bin/python3", script] + args + ["--out", out])
                self.assertEqual(p.returncode, 2, args)
                self.assertIn(why, p.stderr, args)
                self.assertFalse(os.path.exists(out))
            p = run(["/usr/bin/python3", script, "--peers", "localhost,127.0.0.1,10.1.2.3",
                     "--out", out])
            self.assertEqual(p.returncode, 0, p.stderr)
            ns = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"
            root = ET.parse(out).getroot()
            parts = root.findall("%sprofiles/%sparticipant" % (ns, ns))
            self.assertEqual([x.get("profile_name") for x in parts], ["powerflex_participant"])
            peers = parts[0].findall("%srtps/%sbuiltin/%sinitialPeersList/%slocator/%sudpv4"
                                     % ((ns,) * 5))
            self.assertEqual([(x.findtext(ns + "address"), x.find(ns + "port")) for x in peers],
                             [("127.0.0.1", None), ("10.1.2.3", None)])
            src = ET.parse(path("deploy/qos/powerflex_profiles.xml")).getroot()
            canon = lambda r: sorted(ET.canonicalize(ET.tostring(e), strip_text=True)
                                     for e in r.iter() if e.tag in (ns + "data_writer", ns + "data_reader"))
            self.assertEqual(canon(root), canon(src))


if __name__ == "__main__":
    SRC = os.path.abspath(sys.argv[1])
    unittest.main(argv=[sys.argv[0], "-v"])
