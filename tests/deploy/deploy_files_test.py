#!/usr/bin/python3
"""Structure of the deployment files, checked without Docker, Kubernetes or a systemd boot:

  compose   `docker-compose config` (Debian's docker-compose) accepts deploy/docker/compose.yaml;
            the services, a scalable worker (no container_name, hostname, fixed id or host
            port), the job volume, every process pointed at the discovery server's port
  Dockerfile  every stage FROM debian:12, a build and a runtime stage, no non-Debian sources,
            runtime packages known to apt, files it copies exist, entrypoint parses (sh -n),
            the build stage installs with `cmake --install` (no hand-copied file list)
            (tests/container/container_test.sh builds and runs the image; k8s_manifests_test.py
            checks the manifests against the Kubernetes API schema)
  k8s       every document has apiVersion/kind/metadata.name; selectors match template labels;
            containers have image and command/args, readiness probes, env for every $(VAR),
            mounts for declared volumes; claims and ConfigMap keys referenced exist; the Service
            selects the discovery server's pods on its port
  systemd   `systemd-analyze verify` of the worker unit (binary path pointed at an executable
            that exists), restart policy, EnvironmentFile, hardening, variables defined
  check-health and make_profiles.py's argument errors

  deploy_files_test.py SOURCE_DIR
"""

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
        self.assertEqual(set(s), {"discovery-server", "coordinator", "worker", "controller"})
        self.assertIn("powerflex-data", self.doc["volumes"])
        for name in ("coordinator", "controller"):
            vols = [v if isinstance(v, str) else "%s:%s" % (v["source"], v["target"])
                    for v in s[name].get("volumes", [])]
            self.assertTrue(any(v.startswith("powerflex-data:/var/lib/powerflex") for v in vols),
                            "%s: %s" % (name, vols))
        self.assertIn("build", s["discovery-server"])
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

    def test_processes_use_the_discovery_server(self):
        s = self.doc["services"]
        server = s["discovery-server"]["command"]
        self.assertEqual(server[0], "fast-discovery-server")
        port = server[server.index("-p") + 1]
        self.assertEqual(server[server.index("-i") + 1], "0")  # the prefix the profile names
        for name in ("coordinator", "worker", "controller"):
            env = s[name]["environment"]
            self.assertEqual(env["POWERFLEX_DISCOVERY_SERVER"], "discovery-server:" + port, name)
            self.assertIn("discovery-server", s[name]["depends_on"])
            self.assertIn("--health-file", " ".join(s[name]["command"]), name)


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
        self.assertEqual(kinds["Deployment"], {"powerflex-discovery", "powerflex-worker",
                                               "powerflex-controller"})
        self.assertEqual(kinds["Job"], {"powerflex-coordinator"})
        self.assertEqual(kinds["Service"], {"powerflex-discovery"})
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
                if name != "powerflex-discovery":
                    args = c.get("args")
                    self.assertEqual(probe["exec"]["command"][0], "check-health", where)
                    self.assertEqual(args[args.index("--health-file") + 1],
                                     probe["exec"]["command"][1], where)
                    mounted = [m["mountPath"] for m in c["volumeMounts"]]
                    self.assertIn(os.path.dirname(probe["exec"]["command"][1]), mounted, where)
                    self.assertIn("POWERFLEX_DISCOVERY_SERVER", env, where)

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

    def test_service_selects_the_discovery_server(self):
        svc = self.by_kind["Service"]["powerflex-discovery"]
        dep = self.by_kind["Deployment"]["powerflex-discovery"]["spec"]["template"]
        labels = dep["metadata"]["labels"]
        sel = svc["spec"]["selector"]
        self.assertTrue(sel and all(labels.get(k) == v for k, v in sel.items()))
        for other in ("powerflex-worker", "powerflex-controller"):
            ol = self.by_kind["Deployment"][other]["spec"]["template"]["metadata"]["labels"]
            self.assertFalse(all(ol.get(k) == v for k, v in sel.items()), other)
        cmd = dep["spec"]["containers"][0]["command"]
        port = int(cmd[cmd.index("-p") + 1])
        self.assertEqual(cmd[cmd.index("-i") + 1], "0")
        sport = svc["spec"]["ports"][0]
        self.assertEqual((sport["port"], sport["targetPort"], sport["protocol"]), (port, port, "UDP"))
        addr = self.by_kind["ConfigMap"]["powerflex-job"]["data"]["discovery_server"]
        self.assertEqual(addr, "%s:%d" % (svc["metadata"]["name"], port))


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


if __name__ == "__main__":
    SRC = os.path.abspath(sys.argv[1])
    unittest.main(argv=[sys.argv[0], "-v"])
