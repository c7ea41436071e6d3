#!/usr/bin/python3
"""Checks the deployment files in deploy/ against each other and the code.

kubectl --dry-run and kubeconform need a cluster or are not Debian packages,
so this script does the checks that matter for these manifests itself:

  Kubernetes (deploy/k8s/*.yaml and its folders K8S_DIRS): every object
    parses, has apiVersion, kind and metadata.name and no namespace; every
    field is one the Kubernetes API defines for it (a closed schema of the
    kinds used here, so a misspelt key fails); no Secret is in git; the
    StatefulSet's selector matches its pod labels, its probes use native
    gRPC on a declared container port and ask about services the protos
    define, resources have requests <= limits, the pod runs as the image's
    non-root uid with a read-only root, every flag in args is a
    transeg-server flag, the grace period outlasts the server's drain; each
    Service selects pods and targets declared ports; the HPA scales the
    StatefulSet on a metric the server exports (and stays at one replica
    while the store is embedded); the ServiceMonitor selects one Service.
  Replicas (deploy/k8s/replicas/): the Deployment passes the StatefulSet's
    pod checks, keeps no state (no volume but emptyDir /tmp, Secrets and
    ConfigMaps), rolls with maxUnavailable 0, prefers other nodes for its
    pods, selects none of the StatefulSet's pods, and runs with --store
    postgres://, --blobs s3:// and credentials from Secrets only; its HPA
    keeps minReplicas >= 2; its PodDisruptionBudget selects exactly its pods
    and lets one go at minReplicas.
  Store configuration (deploy/k8s/external/, deploy/k8s/try-in-cluster/):
    each folder's ConfigMap transeg-store, with $(VAR) expanded as the
    kubelet does, gives --store a libpq URI without a password and with
    sslmode (encrypting for an external server), --blobs a valid bucket,
    --s3_endpoint scheme://host[:port]; in the trial, the hosts and ports
    are Services of that folder in front of the PostgreSQL StatefulSet
    (postgres:15-bookworm, same user and database, PGDATA on its claim) and
    the Swift StatefulSet (the deploy/swift image, its proxy's port and
    s3api location, the same access key as the replicas), and the bucket
    Job makes that bucket. Every secretKeyRef names a Secret and key that a
    `kubectl create secret generic` of docs/deploy.md makes; credentials
    never have literal values.
  Store migration (deploy/k8s/migrate-store/): the Job runs
    transeg-server --migrate_store=sqlite:DIR where DIR is the StatefulSet's
    claim (data-transeg-0) mounted, into the replicas' own --store/--blobs.
  TLS variant (deploy/k8s/tls/): the patch merged into the StatefulSet
    passes the same checks, except that its probes are exec probes running
    transeg-health with that program's flags; every certificate, key and
    tokens path lies in a mounted Secret or ConfigMap key; the tokens file
    follows server/ops/auth.cc's rules.
  Prometheus (deploy/prometheus/*.yml): every alert rule has expr, for,
    labels.severity and annotations summary/description; every metric in an
    expression is a family of server/ops/telemetry.cc (or one of the few
    Kubernetes metrics named below); the adapter rule serves the HPA's metric.
  Grafana (deploy/grafana/*.json): parses, every panel query names existing
    metrics, and every family of server/ops/telemetry.cc is on the dashboard.
  Dockerfile: stages on Debian 12, every COPY source exists and is not
    excluded by .dockerignore, built files copied from the build stage are
    binaries CMake defines, non-root USER, a HEALTHCHECK through
    transeg-health, the ports, ENTRYPOINT flags that exist, no `# syntax=`
    parser directive (BuildKit would pull that frontend image from Docker
    Hub before building, which fails offline); the runtime
    packages exist in Debian, none is -dev, and (with --binary) they are
    exactly the packages of the libraries the binaries link.
  Swift image (deploy/swift/): on debian:12-slim, Debian packages that
    provide what its scripts run, non-root numeric USER, the proxy's port
    exposed, every COPY source present (scripts executable), the
    configuration where swift-aio.sh reads it, s3api before tempauth with a
    cache, storage servers on loopback only.

Flags: server/main.cc defines the transeg-server flags (ABSL_FLAG); every
flag a manifest passes must be one of them.

Usage:
  validate_manifests.py --repo ROOT [--binary FILE ...]   exit 0 when valid
  validate_manifests.py --repo ROOT --self-test           breaks copies of
      the files one way at a time and checks that each break is reported
"""

import argparse
import functools
import json
import os
import configparser
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import types
import urllib.parse

import yaml

# Non-transeg metrics the alert rules may use: kubelet volume statistics
# (the store's PVC filling up) and Prometheus' own scrape health.
EXTERNAL_METRICS = {
    "up",
    "kubelet_volume_stats_available_bytes",
    "kubelet_volume_stats_capacity_bytes",
}
# Packages every Debian image has (dpkg and apt depend on them): linked
# libraries from these need no line in the runtime stage.
BASE_IMAGE_PACKAGES = {"libc6", "libgcc-s1"}
# Roles of the tokens file (server/ops/auth.h).
TOKEN_ROLES = {"robot", "annotator", "ci", "admin"}
# Keys of the TLS Secret the TLS patch mounts (kubernetes.io/tls plus the
# CA, as cert-manager writes them).
TLS_SECRET_KEYS = {"tls.crt", "tls.key", "ca.crt"}
# Flags whose values are files the pod must mount.
FILE_FLAGS = {"tls_cert", "tls_key", "tls_client_ca", "auth_config", "tls_ca"}
# The uid the Dockerfile's USER line and the pod securityContext agree on.
IMAGE_UID = 10001
# The folders of deploy/k8s that hold manifests; another folder is an error
# (it would go unchecked).
K8S_DIRS = ["deploy/k8s", "deploy/k8s/tls", "deploy/k8s/replicas",
            "deploy/k8s/external", "deploy/k8s/try-in-cluster",
            "deploy/k8s/migrate-store"]
# Folders with a ConfigMap transeg-store each, used one at a time: where
# the replicas find PostgreSQL and the bucket.
STORE_VARIANTS = ("deploy/k8s/external", "deploy/k8s/try-in-cluster")
TRIAL = "deploy/k8s/try-in-cluster"
# Environment variables that hold credentials: only ever from a Secret.
CREDENTIAL_ENVS = {"PGPASSWORD", "AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY",
                   "AWS_SESSION_TOKEN", "POSTGRES_PASSWORD",
                   "S3_ACCESS_KEY_ID", "S3_SECRET_ACCESS_KEY"}
# The trial PostgreSQL: the Docker library image and its postgres uid.
POSTGRES_IMAGE = "postgres:15-bookworm"
POSTGRES_UID = 999
# The all-in-one Swift image of deploy/swift/Dockerfile.
SWIFT_IMAGE = "transeg-swift"
# Packages the Swift image needs for what swift-aio.sh and make-bucket.sh
# run (swift-*-server, swift-ring-builder, memcached, curl).
SWIFT_PACKAGES = {"swift", "swift-proxy", "swift-account", "swift-container",
                  "swift-object", "python3-swift", "memcached", "curl"}


# ---------------------------------------------------------------------------
# A closed schema of the Kubernetes fields these manifests may use. A dict
# maps field names to sub-schemas, a one-element list is "list of", and the
# leaves are types. Only fields of the Kubernetes API appear here, so an
# unknown key is a typo or a field of another kind.

STR, INT, BOOL = "string", "integer", "boolean"
INT_OR_STR, QUANTITY, ANY_MAP = "int-or-string", "quantity", "string-map"

LABEL_SELECTOR = {"matchLabels": ANY_MAP, "matchExpressions": [ANY_MAP]}
OBJECT_META = {"name": STR, "namespace": STR, "labels": ANY_MAP,
               "annotations": ANY_MAP}
EXEC = {"command": [STR]}
PROBE = {
    "grpc": {"port": INT, "service": STR},
    "exec": EXEC,
    "httpGet": {"path": STR, "port": INT_OR_STR, "scheme": STR},
    "tcpSocket": {"port": INT_OR_STR},
    "initialDelaySeconds": INT, "periodSeconds": INT, "timeoutSeconds": INT,
    "successThreshold": INT, "failureThreshold": INT,
    "terminationGracePeriodSeconds": INT,
}
RESOURCES = {"requests": {"cpu": QUANTITY, "memory": QUANTITY,
                          "ephemeral-storage": QUANTITY},
             "limits": {"cpu": QUANTITY, "memory": QUANTITY,
                        "ephemeral-storage": QUANTITY}}
CONTAINER = {
    "name": STR, "image": STR, "imagePullPolicy": STR,
    "command": [STR], "args": [STR], "workingDir": STR,
    "env": [{"name": STR, "value": STR,
             "valueFrom": {"secretKeyRef": {"name": STR, "key": STR},
                           "configMapKeyRef": {"name": STR, "key": STR}}}],
    "ports": [{"name": STR, "containerPort": INT, "protocol": STR}],
    "startupProbe": PROBE, "readinessProbe": PROBE, "livenessProbe": PROBE,
    "lifecycle": {"preStop": {"exec": EXEC, "sleep": {"seconds": INT}},
                  "postStart": {"exec": EXEC}},
    "resources": RESOURCES,
    "securityContext": {
        "allowPrivilegeEscalation": BOOL, "readOnlyRootFilesystem": BOOL,
        "runAsNonRoot": BOOL, "runAsUser": INT, "runAsGroup": INT,
        "privileged": BOOL,
        "capabilities": {"drop": [STR], "add": [STR]},
        "seccompProfile": {"type": STR},
    },
    "volumeMounts": [{"name": STR, "mountPath": STR, "readOnly": BOOL,
                      "subPath": STR}],
}
KEY_TO_PATH = [{"key": STR, "path": STR}]
VOLUME = {
    "name": STR,
    "emptyDir": {"medium": STR, "sizeLimit": QUANTITY},
    "configMap": {"name": STR, "optional": BOOL, "items": KEY_TO_PATH,
                  "defaultMode": INT},
    "secret": {"secretName": STR, "optional": BOOL, "items": KEY_TO_PATH,
               "defaultMode": INT},
    "persistentVolumeClaim": {"claimName": STR, "readOnly": BOOL},
}
POD_SPEC = {
    "containers": [CONTAINER], "initContainers": [CONTAINER],
    "volumes": [VOLUME],
    "terminationGracePeriodSeconds": INT,
    "serviceAccountName": STR, "automountServiceAccountToken": BOOL,
    "enableServiceLinks": BOOL,
    "securityContext": {
        "runAsNonRoot": BOOL, "runAsUser": INT, "runAsGroup": INT,
        "fsGroup": INT, "fsGroupChangePolicy": STR,
        "seccompProfile": {"type": STR},
    },
    "nodeSelector": ANY_MAP, "tolerations": [ANY_MAP],
    "affinity": {"podAntiAffinity": {
        "preferredDuringSchedulingIgnoredDuringExecution": [{
            "weight": INT,
            "podAffinityTerm": {"topologyKey": STR,
                                "labelSelector": LABEL_SELECTOR}}]}},
    "restartPolicy": STR,
}
PVC_SPEC = {"accessModes": [STR], "storageClassName": STR,
            "resources": {"requests": {"storage": QUANTITY}}}
SCHEMAS = {
    ("apps/v1", "StatefulSet"): {
        "spec": {
            "serviceName": STR, "replicas": INT, "selector": LABEL_SELECTOR,
            "updateStrategy": {"type": STR,
                               "rollingUpdate": {"partition": INT}},
            "podManagementPolicy": STR, "revisionHistoryLimit": INT,
            "minReadySeconds": INT,
            "persistentVolumeClaimRetentionPolicy": {"whenDeleted": STR,
                                                     "whenScaled": STR},
            "template": {"metadata": OBJECT_META, "spec": POD_SPEC},
            "volumeClaimTemplates": [{"metadata": OBJECT_META,
                                      "spec": PVC_SPEC}],
        },
    },
    ("apps/v1", "Deployment"): {
        "spec": {
            "replicas": INT, "selector": LABEL_SELECTOR,
            "strategy": {"type": STR,
                         "rollingUpdate": {"maxUnavailable": INT_OR_STR,
                                           "maxSurge": INT_OR_STR}},
            "template": {"metadata": OBJECT_META, "spec": POD_SPEC},
        },
    },
    ("policy/v1", "PodDisruptionBudget"): {
        "spec": {"selector": LABEL_SELECTOR, "minAvailable": INT_OR_STR,
                 "maxUnavailable": INT_OR_STR},
    },
    ("batch/v1", "Job"): {
        "spec": {"backoffLimit": INT,
                 "template": {"metadata": OBJECT_META, "spec": POD_SPEC}},
    },
    ("v1", "Service"): {
        "spec": {
            "type": STR, "clusterIP": STR, "selector": ANY_MAP,
            "publishNotReadyAddresses": BOOL, "sessionAffinity": STR,
            "ports": [{"name": STR, "port": INT, "targetPort": INT_OR_STR,
                       "protocol": STR, "appProtocol": STR}],
        },
    },
    ("v1", "ConfigMap"): {"data": ANY_MAP},
    ("autoscaling/v2", "HorizontalPodAutoscaler"): {
        "spec": {
            "scaleTargetRef": {"apiVersion": STR, "kind": STR, "name": STR},
            "minReplicas": INT, "maxReplicas": INT,
            "metrics": [{
                "type": STR,
                "pods": {"metric": {"name": STR, "selector": LABEL_SELECTOR},
                         "target": {"type": STR, "averageValue": QUANTITY}},
                "resource": {"name": STR,
                             "target": {"type": STR,
                                        "averageUtilization": INT}},
            }],
            "behavior": {
                direction: {"stabilizationWindowSeconds": INT,
                            "selectPolicy": STR,
                            "policies": [{"type": STR, "value": INT,
                                          "periodSeconds": INT}]}
                for direction in ("scaleUp", "scaleDown")
            },
        },
    },
    ("monitoring.coreos.com/v1", "ServiceMonitor"): {
        "spec": {
            "jobLabel": STR, "selector": LABEL_SELECTOR,
            "namespaceSelector": ANY_MAP,
            "endpoints": [{"port": STR, "path": STR, "interval": STR,
                           "scrapeTimeout": STR, "scheme": STR}],
        },
    },
}


def check_schema(value, schema, where, errors):
  """Appends an error for every field or type of `value` not in `schema`."""
  if isinstance(schema, dict):
    if not isinstance(value, dict):
      errors.append(f"{where}: expected a mapping, got {type(value).__name__}")
      return
    for key, item in value.items():
      if key not in schema:
        errors.append(f"{where}: unknown field '{key}'")
      else:
        check_schema(item, schema[key], f"{where}.{key}", errors)
  elif isinstance(schema, list):
    if not isinstance(value, list):
      errors.append(f"{where}: expected a list, got {type(value).__name__}")
      return
    for i, item in enumerate(value):
      check_schema(item, schema[0], f"{where}[{i}]", errors)
  else:
    ok = {
        STR: isinstance(value, str),
        INT: isinstance(value, int) and not isinstance(value, bool),
        BOOL: isinstance(value, bool),
        INT_OR_STR: isinstance(value, (int, str)) and
                    not isinstance(value, bool),
        QUANTITY: isinstance(value, str) or
                  (isinstance(value, int) and not isinstance(value, bool)),
        ANY_MAP: isinstance(value, dict),
    }[schema]
    if not ok:
      errors.append(f"{where}: expected {schema}, got {value!r}")


def parse_quantity(text):
  """Kubernetes quantity ("500m", "2", "1Gi", "4G") as a float."""
  m = re.fullmatch(r"([0-9.]+)(m|k|M|G|T|Ki|Mi|Gi|Ti)?", str(text))
  if not m:
    raise ValueError(f"not a quantity: {text!r}")
  factor = {None: 1, "m": 1e-3, "k": 1e3, "M": 1e6, "G": 1e9, "T": 1e12,
            "Ki": 2**10, "Mi": 2**20, "Gi": 2**30, "Ti": 2**40}[m.group(2)]
  return float(m.group(1)) * factor


# ---------------------------------------------------------------------------
# What the code defines.


class Code:
  """Names the deployment files may refer to, read from the sources."""

  def __init__(self, repo):
    telemetry = read(os.path.join(repo, "server/ops/telemetry.cc"))
    self.families = set(re.findall(r'\.Name\("(transeg_\w+)"\)', telemetry))
    histograms = re.findall(
        r'BuildHistogram\(\)\s*\.Name\("(transeg_\w+)"\)', telemetry)
    # Series names Prometheus derives from each family.
    self.series = set(self.families)
    for h in histograms:
      self.series |= {h + "_bucket", h + "_count", h + "_sum"}
    main = read(os.path.join(repo, "server/main.cc"))
    self.flags = dict(re.findall(
        r"ABSL_FLAG\(\s*[\w:]+\s*,\s*(\w+)\s*,\s*([^,]+),", main))
    probe = read(os.path.join(repo, "server/health_probe.cc"))
    self.probe_flags = dict(re.findall(
        r"ABSL_FLAG\(\s*[\w:]+\s*,\s*(\w+)\s*,\s*([^,]+),", probe))
    self.grpc_services = {""}
    proto_dir = os.path.join(repo, "proto/transeg/v1")
    for name in sorted(os.listdir(proto_dir)):
      text = read(os.path.join(proto_dir, name))
      package = re.search(r"^package\s+([\w.]+);", text, re.M)
      for service in re.findall(r"^service\s+(\w+)", text, re.M):
        self.grpc_services.add(f"{package.group(1)}.{service}")
    self.binaries = {}  # "server/transeg-server" -> True
    for cmake_dir in ("server", "client"):
      text = read(os.path.join(repo, cmake_dir, "CMakeLists.txt"))
      for name in re.findall(r"transeg_cc_binary\(NAME\s+([\w-]+)", text):
        self.binaries[f"{cmake_dir}/{name}"] = True


def read(path):
  with open(path, encoding="utf-8") as f:
    return f.read()


def documented_secrets(repo):
  """(name, key) of every Secret that a `kubectl create secret generic`
  command of docs/deploy.md makes (--from-literal=KEY=..., --from-file=
  KEY=PATH or --from-file=PATH, whose key is the file's name)."""
  text = re.sub(r"\\\n\s*", " ", read(os.path.join(repo, "docs/deploy.md")))
  made = set()
  for m in re.finditer(r"kubectl create secret generic\b([^\n]*)", text):
    try:
      words = shlex.split(m.group(1), comments=True)
    except ValueError:
      continue
    name, keys, skip = None, [], False
    for word in words:
      if skip:
        skip = False
      elif word in ("|", "&&", ";", "||"):
        break
      elif word in ("-n", "--namespace"):
        skip = True
      elif word.startswith("--from-literal="):
        keys.append(word[len("--from-literal="):].split("=", 1)[0])
      elif word.startswith("--from-file="):
        spec = word[len("--from-file="):]
        keys.append(spec.split("=", 1)[0] if "=" in spec
                    else os.path.basename(spec))
      elif not word.startswith("-") and name is None:
        name = word
    made |= {(name, key) for key in keys}
  return made


def metric_names(expr):
  """Metric names an expression selects: identifiers before '{' or '['."""
  without_strings = re.sub(r'"[^"]*"', '""', expr)
  return set(re.findall(r"\b([a-zA-Z_:][\w:]*)\s*[{\[]", without_strings)) - {
      "by", "without", "on", "ignoring", "group_left", "group_right"}


def check_expr(expr, where, code, errors):
  for name in metric_names(expr):
    if name.startswith("transeg_"):
      if name not in code.series:
        errors.append(f"{where}: unknown metric {name} (not a family of "
                      "server/ops/telemetry.cc)")
    elif name not in EXTERNAL_METRICS:
      errors.append(f"{where}: unknown metric {name}")


# ---------------------------------------------------------------------------
# Kubernetes.


def load_k8s(repo, errors):
  """(objects, patches): the objects of the *.yaml files in the folders
  K8S_DIRS, and the strategic merge patches (*-patch.yaml)."""
  objects = []
  patches = []
  files = []
  for folder in K8S_DIRS:
    path = os.path.join(repo, folder)
    if not os.path.isdir(path):
      errors.append(f"{folder}: missing")
      continue
    for n in sorted(os.listdir(path)):
      if n.endswith(".yaml"):
        files.append(f"{folder}/{n}")
      elif os.path.isdir(os.path.join(path, n)) and \
          f"{folder}/{n}" not in K8S_DIRS:
        errors.append(f"{folder}/{n}: a folder the validator does not check "
                      "(add it to K8S_DIRS)")
  for name in files:
    try:
      docs = [d for d in yaml.safe_load_all(read(os.path.join(repo, name)))
              if d is not None]
    except yaml.YAMLError as e:
      errors.append(f"{name}: YAML does not parse: {e}")
      continue
    if name.endswith("-patch.yaml"):
      patches += [(f"{name}#{i}", doc) for i, doc in enumerate(docs)]
      continue
    for i, doc in enumerate(docs):
      where = f"{name}#{i}"
      if not isinstance(doc, dict):
        errors.append(f"{where}: not a mapping")
        continue
      for field in ("apiVersion", "kind", "metadata"):
        if field not in doc:
          errors.append(f"{where}: missing {field}")
      meta = doc.get("metadata") or {}
      if not meta.get("name"):
        errors.append(f"{where}: missing metadata.name")
      if "namespace" in meta:
        errors.append(f"{where}: metadata.namespace set; the manifests are "
                      "namespace-agnostic (kubectl apply -n)")
      key = (doc.get("apiVersion"), doc.get("kind"))
      if key[1] == "Secret":
        errors.append(f"{where}: a Secret in git; make it with kubectl create "
                      "secret (docs/deploy.md) instead")
        continue
      schema = SCHEMAS.get(key)
      if schema is None:
        errors.append(f"{where}: no schema for {key[0]} {key[1]}")
        continue
      check_schema({k: v for k, v in doc.items()
                    if k not in ("apiVersion", "kind", "metadata")},
                   schema, f"{where} {key[1]}", errors)
      check_schema(meta, OBJECT_META, f"{where} metadata", errors)
      objects.append((where, doc))
  return objects, patches


# The list merge keys of the strategic merge patch for the fields used here
# (Kubernetes' patchMergeKey tags); other lists are replaced whole.
MERGE_KEYS = {"containers": "name", "volumes": "name",
              "volumeMounts": "mountPath", "ports": "containerPort",
              "env": "name"}


def strategic_merge(base, patch, key=None):
  """`patch` applied to `base` as kubectl patch --type strategic does for
  these manifests: maps merge, null deletes, keyed lists merge by their key
  (patched items first, as kubectl orders them), other lists are replaced."""
  if isinstance(base, dict) and isinstance(patch, dict):
    merged = dict(base)
    for k, v in patch.items():
      if v is None:
        merged.pop(k, None)
      elif k in merged:
        merged[k] = strategic_merge(merged[k], v, k)
      else:
        merged[k] = v
    return merged
  if isinstance(base, list) and isinstance(patch, list) and key in MERGE_KEYS:
    field = MERGE_KEYS[key]
    base_items = {item.get(field): item for item in base}
    merged = [strategic_merge(base_items.get(item.get(field), {}), item)
              for item in patch]
    patched = {item.get(field) for item in patch}
    return merged + [item for item in base if item.get(field) not in patched]
  return patch


def kubectl_agrees(repo, errors):
  """Where kubectl is installed (it is no Debian package), checks that
  `kubectl patch --local` merges each patch exactly as strategic_merge does;
  it needs no cluster."""
  kubectl = shutil.which("kubectl")
  if kubectl is None:
    print("note: no kubectl; the patch merge is not cross-checked")
    return
  objects, patches = load_k8s(repo, [])
  for where, patch in patches:
    for base_where, base in objects:
      if (base.get("kind"), base["metadata"]["name"]) != \
          (patch.get("kind"), (patch.get("metadata") or {}).get("name")):
        continue
      result = subprocess.run(
          [kubectl, "patch", "--local", "-o", "json",
           "-f", os.path.join(repo, base_where.split("#")[0]),
           "--patch-file", os.path.join(repo, where.split("#")[0])],
          capture_output=True, text=True, timeout=120)
      if result.returncode != 0:
        errors.append(f"{where}: kubectl patch --local failed: "
                      f"{result.stderr.strip()}")
      elif json.loads(result.stdout) != strategic_merge(base, patch):
        errors.append(f"{where}: kubectl patch --local merges it differently "
                      "from strategic_merge")


def check_tokens(where, config_map, errors):
  """The tokens file of a ConfigMap, by the rules of server/ops/auth.cc."""
  for key, text in (config_map.get("data") or {}).items():
    try:
      tokens = json.loads(text).get("tokens")
    except (json.JSONDecodeError, AttributeError) as e:
      errors.append(f"{where}: {key} is not a JSON object: {e}")
      continue
    if not isinstance(tokens, list) or not tokens:
      errors.append(f"{where}: {key}: \"tokens\" must be a non-empty array")
      continue
    for i, token in enumerate(tokens):
      if not isinstance(token, dict) or not token.get("name"):
        errors.append(f"{where}: {key} tokens[{i}] has no name")
        continue
      if not re.fullmatch(r"[0-9a-f]{64}", str(token.get("sha256"))):
        errors.append(f"{where}: {key} token {token['name']}: sha256 is not "
                      "64 lowercase hex digits")
      roles = token.get("roles")
      if not roles or not set(roles) <= TOKEN_ROLES:
        errors.append(f"{where}: {key} token {token['name']}: roles {roles} "
                      f"not a non-empty subset of {sorted(TOKEN_ROLES)}")


def labels_match(selector, labels):
  return bool(selector) and all(labels.get(k) == v
                                for k, v in selector.items())


def container_ports(pod_spec):
  ports = {}
  for c in pod_spec.get("containers", []):
    for p in c.get("ports", []):
      ports[p.get("containerPort")] = p
      if "name" in p:
        ports[p["name"]] = p
  return ports


def flag_values(args, code, where, errors):
  """--name=value / --name value args as a dict, unknown flags reported."""
  values = {}
  i = 0
  while i < len(args):
    arg = args[i]
    m = re.fullmatch(r"--(\w+)(?:=(.*))?", arg)
    if not m:
      errors.append(f"{where}: argument {arg!r} is not a --flag")
      i += 1
      continue
    name, value = m.group(1), m.group(2)
    if value is None and i + 1 < len(args) and \
        not args[i + 1].startswith("--"):
      value = args[i + 1]
      i += 1
    if name not in code.flags:
      errors.append(f"{where}: --{name} is not a transeg-server flag "
                    "(server/main.cc)")
    values[name] = value
    i += 1
  return values


def check_mounted_files(cw, flags, mounts, pod, config_maps, errors):
  """Every file flag's path lies in a mounted Secret or ConfigMap that has
  that key."""
  sources = {v.get("name"): v for v in pod.get("volumes", [])}
  for flag, path in sorted(flags.items()):
    if flag not in FILE_FLAGS or not path:
      continue
    directory, _, key = path.rpartition("/")
    volume = sources.get(mounts.get(directory))
    if volume is None:
      errors.append(f"{cw}: --{flag} {path} is not under a mounted volume")
    elif "secret" in volume and key not in TLS_SECRET_KEYS:
      errors.append(f"{cw}: --{flag} {path}: {key} is not one of the Secret "
                    f"keys {sorted(TLS_SECRET_KEYS)}")
    elif "configMap" in volume:
      data = config_maps.get(volume["configMap"].get("name"))
      if data is None:
        errors.append(f"{cw}: --{flag} {path}: ConfigMap "
                      f"{volume['configMap'].get('name')} is not in deploy/k8s")
      elif key not in (data.get("data") or {}):
        errors.append(f"{cw}: --{flag} {path}: key {key} is not in ConfigMap "
                      f"{data['metadata']['name']}")


def check_exec_probe(cw, probe_name, probe, code, errors):
  """An exec probe must run transeg-health with its own flags, within the
  probe's timeout. Returns the probe's flags."""
  command = probe.get("exec", {}).get("command", [])
  if command[:1] != ["transeg-health"]:
    errors.append(f"{cw}: {probe_name} exec does not run transeg-health")
    return {}
  flags = {}
  for arg in command[1:]:
    m = re.fullmatch(r"--(\w+)=(.*)", arg)
    if m is None or m.group(1) not in code.probe_flags:
      errors.append(f"{cw}: {probe_name}: {arg} is not a transeg-health flag "
                    "(--name=value, server/health_probe.cc)")
      continue
    flags[m.group(1)] = m.group(2)
  if flags.get("service", "") not in code.grpc_services:
    errors.append(f"{cw}: {probe_name} service {flags.get('service')!r} is "
                  f"not one of {sorted(code.grpc_services)}")
  deadline = float(flags.get("timeout_seconds") or
                   code.probe_flags.get("timeout_seconds", "0"))
  if probe.get("timeoutSeconds", 1) <= deadline:
    errors.append(f"{cw}: {probe_name} timeoutSeconds "
                  f"{probe.get('timeoutSeconds', 1)} does not outlast "
                  f"transeg-health --timeout_seconds {deadline:g}")
  return flags


def folder_of(where):
  """deploy/k8s/replicas for "deploy/k8s/replicas/hpa.yaml#0"."""
  return where.split("#")[0].rsplit("/", 1)[0]


def pod_template(obj):
  return obj.get("spec", {}).get("template", {})


def pod_labels(obj):
  return pod_template(obj).get("metadata", {}).get("labels", {})


def secret_ref(container, env_name):
  """(Secret, key) that env `env_name` of `container` reads, or None."""
  for e in container.get("env", []):
    if e.get("name") == env_name:
      ref = (e.get("valueFrom") or {}).get("secretKeyRef")
      return (ref.get("name"), ref.get("key")) if ref else None
  return None


def env_entry(container, env_name):
  return next((e for e in container.get("env", [])
               if e.get("name") == env_name), None)


def variants_for(folder):
  """The store configurations a pod of `folder` runs with: its own
  folder's, or each of STORE_VARIANTS."""
  return [folder] if folder in STORE_VARIANTS else list(STORE_VARIANTS)


def expand(text, container, config_maps, cw, errors):
  """`text` with $(VAR) replaced as the kubelet does from the container's
  env: literal values and keys of `config_maps` (one store configuration:
  name -> ConfigMap). A missing ConfigMap or key expands to "" (check_env
  reports it); a Secret on the command line is an error."""
  env = {e.get("name"): e for e in container.get("env", [])}

  def value(m):
    entry = env.get(m.group(1))
    if entry is None:
      errors.append(f"{cw}: $({m.group(1)}) is no env var of the container "
                    "(the kubelet would pass it as it is)")
      return m.group(0)
    if "value" in entry:
      return str(entry["value"])
    source = entry.get("valueFrom") or {}
    if "secretKeyRef" in source:
      errors.append(f"{cw}: $({m.group(1)}) puts a Secret on the command "
                    "line (ps, logs); read it from the environment")
      return ""
    ref = source.get("configMapKeyRef") or {}
    data = (config_maps.get(ref.get("name")) or {}).get("data") or {}
    return str(data.get(ref.get("key"), ""))

  return re.sub(r"\$\((\w+)\)", value, text)


def check_resources(cw, c, errors):
  resources = c.get("resources", {})
  for kind in ("requests", "limits"):
    for resource in ("cpu", "memory"):
      if resource not in resources.get(kind, {}):
        errors.append(f"{cw}: resources.{kind}.{resource} not set")
  for resource in ("cpu", "memory"):
    try:
      request = parse_quantity(resources["requests"][resource])
      limit = parse_quantity(resources["limits"][resource])
    except (KeyError, ValueError):
      continue
    if request > limit:
      errors.append(f"{cw}: {resource} request above its limit")


def check_container_security(cw, c, errors):
  security = c.get("securityContext", {})
  if security.get("readOnlyRootFilesystem") is not True:
    errors.append(f"{cw}: securityContext.readOnlyRootFilesystem must be "
                  "true")
  if security.get("allowPrivilegeEscalation") is not False:
    errors.append(f"{cw}: securityContext.allowPrivilegeEscalation must be "
                  "false")


def check_pod_security(where, pod, uid, errors):
  pod_security = pod.get("securityContext", {})
  if pod_security.get("runAsNonRoot") is not True:
    errors.append(f"{where}: pod securityContext.runAsNonRoot must be true")
  if pod_security.get("runAsUser") != uid:
    errors.append(f"{where}: pod runAsUser {pod_security.get('runAsUser')} is "
                  f"not the image's USER {uid}")


def check_mounts(cw, c, volumes, errors):
  for m in c.get("volumeMounts", []):
    if m.get("name") not in volumes:
      errors.append(f"{cw}: volumeMount {m.get('mountPath')} uses unknown "
                    f"volume {m.get('name')}")


def on_empty_dir(path, c, pod):
  """Whether `path` lies in an emptyDir mounted into container `c`."""
  volumes = {v.get("name"): v for v in pod.get("volumes", [])}
  for m in c.get("volumeMounts", []):
    mount = m.get("mountPath", "").rstrip("/")
    if path == mount or path.startswith(mount + "/"):
      if "emptyDir" in volumes.get(m.get("name"), {}):
        return True
  return False


def check_server_workload(where, obj, services, code, docker, errors,
                          config_maps=None, tls=False):
  """Checks the transeg-server pods of a StatefulSet (the embedded store)
  or a Deployment (the replicas); `tls`: the TLS variant, whose probes are
  exec probes through transeg-health and whose server runs TLS. Returns
  (pod labels, container ports, {container name: its flags})."""
  kind = obj.get("kind")
  spec = obj.get("spec", {})
  template = spec.get("template", {})
  labels = template.get("metadata", {}).get("labels", {})
  selector = spec.get("selector", {}).get("matchLabels", {})
  if not labels_match(selector, labels):
    errors.append(f"{where}: selector {selector} does not match the template "
                  f"labels {labels}")
  claims = set()
  if kind == "StatefulSet":
    governing = services.get(spec.get("serviceName"))
    if governing is None:
      errors.append(f"{where}: serviceName {spec.get('serviceName')!r} is not "
                    "a Service of deploy/k8s")
    elif governing.get("spec", {}).get("clusterIP") != "None":
      errors.append(f"{where}: serviceName must name a headless Service")
    claims = {c.get("metadata", {}).get("name")
              for c in spec.get("volumeClaimTemplates", [])}
    if claims and spec.get("replicas", 1) != 1:
      errors.append(f"{where}: replicas must be 1 with the embedded store "
                    "(each replica would get its own PVC)")
  pod = template.get("spec", {})
  check_pod_security(where, pod, docker.uid, errors)
  volumes = {v.get("name") for v in pod.get("volumes", [])} | claims
  ports = container_ports(pod)
  all_flags = {}
  for c in pod.get("containers", []):
    cw = f"{where} container {c.get('name')}"
    mounts = {m.get("mountPath"): m.get("name")
              for m in c.get("volumeMounts", [])}
    for probe_name in ("startupProbe", "readinessProbe", "livenessProbe"):
      probe = c.get(probe_name)
      if probe is None:
        errors.append(f"{cw}: no {probe_name}")
        continue
      if tls:
        if "grpc" in probe:
          errors.append(f"{cw}: {probe_name} is a native gRPC probe, which "
                        "cannot speak TLS")
        probe_flags = check_exec_probe(cw, probe_name, probe, code, errors)
        if "tls_ca" not in probe_flags:
          errors.append(f"{cw}: {probe_name} probes a TLS server without "
                        "--tls_ca")
        check_mounted_files(f"{cw} {probe_name}", probe_flags, mounts, pod,
                            config_maps, errors)
        continue
      grpc = probe.get("grpc")
      if grpc is None:
        errors.append(f"{cw}: {probe_name} is not a native gRPC probe")
        continue
      if grpc.get("port") not in ports:
        errors.append(f"{cw}: {probe_name} port {grpc.get('port')} is not a "
                      "containerPort")
      if grpc.get("service", "") not in code.grpc_services:
        errors.append(f"{cw}: {probe_name} service {grpc.get('service')!r} is "
                      f"not one of {sorted(code.grpc_services)}")
    check_resources(cw, c, errors)
    check_container_security(cw, c, errors)
    check_mounts(cw, c, volumes, errors)
    if kind == "StatefulSet":
      for path in docker.volumes:
        if mounts.get(path) not in claims:
          errors.append(f"{cw}: the image's data VOLUME {path} is not "
                        "mounted from a volumeClaimTemplate")
    flags = {} if c.get("command") else dict(docker.entrypoint_flags)
    flags.update(flag_values(c.get("args", []), code, f"{cw} args", errors))
    if tls:
      if not flags.get("tls_cert") or not flags.get("tls_key"):
        errors.append(f"{cw}: the TLS variant lacks --tls_cert/--tls_key")
      check_mounted_files(f"{cw} args", flags, mounts, pod, config_maps,
                          errors)
    grace = float(flags.get("shutdown_grace_seconds") or
                  code.flags.get("shutdown_grace_seconds") or "0")
    pre_stop = c.get("lifecycle", {}).get("preStop", {}).get("exec", {})
    command = pre_stop.get("command", [])
    sleep = float(command[1]) if command[:1] == ["sleep"] else 0.0
    period = pod.get("terminationGracePeriodSeconds", 30)
    if period <= grace + sleep:
      errors.append(f"{where}: terminationGracePeriodSeconds {period} does not "
                    f"outlast the preStop sleep ({sleep:g} s) plus "
                    f"--shutdown_grace_seconds ({grace:g} s)")
    all_flags[c.get("name")] = flags
  return labels, ports, all_flags


def check_deployment(where, dep, flags_by_container, ctx, errors):
  """What the replicas need beyond the server pod checks: no state of
  their own, rollouts without a capacity dip, spread over nodes, one shared
  store with credentials from Secrets."""
  spec = dep.get("spec", {})
  labels = pod_labels(dep)
  selector = spec.get("selector", {}).get("matchLabels", {})
  for _, sts in ctx.server_statefulsets:
    if labels_match(selector, pod_labels(sts)):
      errors.append(f"{where}: selector {selector} also selects the pods of "
                    f"StatefulSet {sts['metadata']['name']}")
  if spec.get("replicas", 1) < 2:
    errors.append(f"{where}: replicas {spec.get('replicas', 1)}; at least 2, "
                  "so that one serves while another restarts")
  strategy = spec.get("strategy", {})
  rolling = strategy.get("rollingUpdate", {})
  if strategy.get("type", "RollingUpdate") != "RollingUpdate" or \
      rolling.get("maxUnavailable") not in (0, "0", "0%"):
    errors.append(f"{where}: strategy must be RollingUpdate with "
                  "maxUnavailable 0 (a rollout would drop capacity)")
  if rolling.get("maxSurge") in (0, "0", "0%"):
    errors.append(f"{where}: maxSurge 0 with maxUnavailable 0 cannot roll out")
  pod = pod_template(dep).get("spec", {})
  terms = pod.get("affinity", {}).get("podAntiAffinity", {}).get(
      "preferredDuringSchedulingIgnoredDuringExecution", [])
  if not any(t.get("podAffinityTerm", {}).get("topologyKey") ==
             "kubernetes.io/hostname" and
             labels_match(t.get("podAffinityTerm", {}).get(
                 "labelSelector", {}).get("matchLabels", {}), labels)
             for t in terms):
    errors.append(f"{where}: no podAntiAffinity term on kubernetes.io/hostname "
                  "selects the Deployment's pods (replicas may share a node)")
  for v in pod.get("volumes", []):
    if not {"emptyDir", "secret", "configMap"} & set(v):
      errors.append(f"{where}: volume {v.get('name')} is not an emptyDir, "
                    "Secret or ConfigMap: a replica keeps no state of its own")
  for c in pod.get("containers", []):
    cw = f"{where} container {c.get('name')}"
    flags = flags_by_container.get(c.get("name"), {})
    if not on_empty_dir("/tmp", c, pod):
      errors.append(f"{cw}: /tmp is not an emptyDir (the root filesystem is "
                    "read-only)")
    if env_entry(c, "HOSTNAME") is not None:
      errors.append(f"{cw}: env HOSTNAME overrides the pod's name, which "
                    "--replica_id defaults to")
    if "replica_id" in flags:
      errors.append(f"{cw}: --replica_id is the same in every pod of a "
                    "Deployment; leave it to HOSTNAME (the pod's name)")
    env_names = {e.get("name") for e in c.get("env", [])}
    if not {"PGPASSWORD", "PGPASSFILE"} & env_names:
      errors.append(f"{cw}: no PGPASSWORD (or PGPASSFILE) for --store")
    if "s3_credentials_file" not in flags and \
        not {"AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY"} <= env_names:
      errors.append(f"{cw}: no AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY "
                    "(or --s3_credentials_file) for --blobs")
    for flag, what in (("store", "postgres://..."), ("blobs", "s3://BUCKET")):
      if not flags.get(flag):
        errors.append(f"{cw}: needs --{flag} {what}: replicas share one "
                      "store, and the default is each pod's own")
    for variant in STORE_VARIANTS:
      maps = ctx.config_maps_by_folder.get(variant, {})
      values = {f: expand(flags[f], c, maps, cw, errors)
                for f in ("store", "blobs", "s3_endpoint", "s3_region")
                if flags.get(f)}
      vw = f"{cw} with {variant}"
      if "store" in values:
        check_store_uri(vw, c, values["store"], variant, ctx, errors)
      if "blobs" in values:
        check_blobs(vw, values["blobs"], errors)
      if "s3_endpoint" in values:
        check_s3_endpoint(vw, c, values["s3_endpoint"],
                          values.get("s3_region") or "us-east-1", variant,
                          ctx, errors)


def is_bucket_name(name):
  """S3's bucket naming rules, as core/store/store_location.cc has them."""
  return bool(re.fullmatch(r"[a-z0-9][a-z0-9.-]{1,61}[a-z0-9]", name))


def bucket_of(blobs):
  return (blobs or "").removeprefix("s3://").split("/", 1)[0]


def trial_target(vw, flag, host, port, ctx, errors):
  """The StatefulSet behind Service `host`:`port` of the trial folder."""
  svc = ctx.services_by_folder.get(TRIAL, {}).get(host)
  if svc is None:
    errors.append(f"{vw}: {flag} host {host} names no Service of {TRIAL}")
    return None
  if port not in [p.get("port") for p in svc["spec"].get("ports", [])]:
    errors.append(f"{vw}: {flag} port {port} is not a port of Service {host}")
    return None
  selected = [obj for w, obj in ctx.workloads if folder_of(w) == TRIAL and
              labels_match(svc["spec"].get("selector"), pod_labels(obj))]
  return selected[0] if selected else None


def first_container(obj):
  containers = pod_template(obj).get("spec", {}).get("containers", [])
  return containers[0] if containers else {}


def check_store_uri(vw, c, uri, variant, ctx, errors):
  """--store: a libpq URI without a password, with sslmode; in the trial,
  the PostgreSQL StatefulSet's Service, user, database and password."""
  u = urllib.parse.urlsplit(uri)
  if u.scheme not in ("postgres", "postgresql") or not u.hostname:
    errors.append(f"{vw}: --store {uri!r} is not a postgres://USER@HOST:PORT/DB"
                  " URI")
    return
  query = urllib.parse.parse_qs(u.query)
  if u.password is not None or "password" in query:
    errors.append(f"{vw}: --store has a password in the URI; PGPASSWORD from "
                  "a Secret holds it")
  database = u.path.lstrip("/")
  if not u.username or not database:
    errors.append(f"{vw}: --store {uri!r} names no user or no database")
  sslmode = query.get("sslmode", [None])[0]
  if sslmode is None:
    errors.append(f"{vw}: --store sets no sslmode (libpq's default, prefer, "
                  "falls back to plaintext silently)")
  elif variant != TRIAL and sslmode not in ("require", "verify-ca",
                                            "verify-full"):
    errors.append(f"{vw}: --store sslmode={sslmode} leaves the traffic to an "
                  "external PostgreSQL unencrypted; use require, verify-ca or "
                  "verify-full")
  if variant != TRIAL:
    return
  try:
    port = u.port or 5432
  except ValueError:
    errors.append(f"{vw}: --store {uri!r} has a bad port")
    return
  target = trial_target(vw, "--store", u.hostname, port, ctx, errors)
  if target is None:
    return
  pg = first_container(target)
  if pg.get("image") != POSTGRES_IMAGE:
    errors.append(f"{vw}: --store Service {u.hostname} is not in front of "
                  "the PostgreSQL StatefulSet")
    return
  user = (env_entry(pg, "POSTGRES_USER") or {}).get("value", "postgres")
  db = (env_entry(pg, "POSTGRES_DB") or {}).get("value", user)
  if u.username != user:
    errors.append(f"{vw}: --store user {u.username} is not POSTGRES_USER "
                  f"{user} of {target['metadata']['name']}")
  if database != db:
    errors.append(f"{vw}: --store database {database} is not POSTGRES_DB {db} "
                  f"of {target['metadata']['name']}")
  if secret_ref(c, "PGPASSWORD") != secret_ref(pg, "POSTGRES_PASSWORD"):
    errors.append(f"{vw}: PGPASSWORD {secret_ref(c, 'PGPASSWORD')} is not the "
                  f"POSTGRES_PASSWORD {secret_ref(pg, 'POSTGRES_PASSWORD')} of "
                  f"{target['metadata']['name']}")


def check_blobs(vw, blobs, errors):
  if blobs.startswith("file:"):
    errors.append(f"{vw}: --blobs {blobs} is a directory per pod; replicas "
                  "share one bucket (s3://)")
  elif not re.fullmatch(r"s3://[^/]+(/.*)?", blobs) or \
      not is_bucket_name(bucket_of(blobs)):
    errors.append(f"{vw}: --blobs {blobs!r} is not s3://BUCKET[/PREFIX] with "
                  "an S3 bucket name")


def check_s3_endpoint(vw, c, endpoint, region, variant, ctx, errors):
  """--s3_endpoint: scheme://host[:port]; in the trial, the Swift
  StatefulSet's Service, its s3api location and its tempauth key."""
  m = re.fullmatch(r"(https?)://([A-Za-z0-9.-]+)(?::(\d+))?/?", endpoint)
  if m is None:
    errors.append(f"{vw}: --s3_endpoint {endpoint!r} is not "
                  "scheme://host[:port]")
    return
  if variant != TRIAL:
    return
  port = int(m.group(3) or (443 if m.group(1) == "https" else 80))
  target = trial_target(vw, "--s3_endpoint", m.group(2), port, ctx, errors)
  if target is None:
    return
  swift = first_container(target)
  if swift.get("image", "").split(":")[0] != SWIFT_IMAGE:
    errors.append(f"{vw}: --s3_endpoint Service {m.group(2)} is not in front "
                  "of the Swift StatefulSet")
    return
  if region != ctx.swift.location:
    errors.append(f"{vw}: --s3_region {region} is not the s3api location "
                  f"{ctx.swift.location} of deploy/swift/proxy-server.conf "
                  "(it refuses other signatures)")
  for mine, theirs in (("AWS_ACCESS_KEY_ID", "S3_ACCESS_KEY_ID"),
                       ("AWS_SECRET_ACCESS_KEY", "S3_SECRET_ACCESS_KEY")):
    if secret_ref(c, mine) != secret_ref(swift, theirs):
      errors.append(f"{vw}: {mine} {secret_ref(c, mine)} is not the key "
                    f"{theirs} {secret_ref(swift, theirs)} that "
                    f"{target['metadata']['name']} accepts")


def check_env(cw, c, folder, ctx, errors):
  """Credentials only from Secrets that docs/deploy.md makes; every
  ConfigMap key in each store configuration the pod runs with."""
  for e in c.get("env", []):
    name = e.get("name")
    source = e.get("valueFrom") or {}
    if name in CREDENTIAL_ENVS and "secretKeyRef" not in source:
      errors.append(f"{cw}: env {name} is a credential; it must come from a "
                    "Secret (secretKeyRef), not a literal value")
    ref = source.get("secretKeyRef")
    if ref and (ref.get("name"), ref.get("key")) not in ctx.docs_secrets:
      errors.append(f"{cw}: env {name} reads Secret {ref.get('name')} key "
                    f"{ref.get('key')}, which no `kubectl create secret "
                    "generic` of docs/deploy.md makes")
    ref = source.get("configMapKeyRef")
    if ref:
      for variant in variants_for(folder):
        config_map = ctx.config_maps_by_folder.get(variant, {}).get(
            ref.get("name"))
        if config_map is None:
          errors.append(f"{cw}: env {name}: ConfigMap {ref.get('name')} is not "
                        f"in {variant}")
        elif ref.get("key") not in (config_map.get("data") or {}):
          errors.append(f"{cw}: env {name}: key {ref.get('key')} is not in "
                        f"ConfigMap {ref.get('name')} of {variant}")


def check_secret_volumes(where, pod, ctx, errors):
  made = {name for name, _ in ctx.docs_secrets}
  for v in pod.get("volumes", []):
    name = (v.get("secret") or {}).get("secretName")
    if name is not None and name not in made:
      errors.append(f"{where}: volume {v.get('name')} mounts Secret {name}, "
                    "which no `kubectl create secret generic` of "
                    "docs/deploy.md makes")


def check_backing_statefulset(where, sts, ctx, errors):
  """PostgreSQL or Swift of the trial: selector, Service, probes on its
  ports, resources, non-root read-only pod, data on a claim, credentials."""
  spec = sts.get("spec", {})
  labels = pod_labels(sts)
  selector = spec.get("selector", {}).get("matchLabels", {})
  if not labels_match(selector, labels):
    errors.append(f"{where}: selector {selector} does not match the template "
                  f"labels {labels}")
  svc = ctx.services_by_folder.get(folder_of(where), {}).get(
      spec.get("serviceName"))
  if svc is None or not labels_match(svc["spec"].get("selector"), labels):
    errors.append(f"{where}: serviceName {spec.get('serviceName')!r} is not a "
                  "Service of its folder selecting its pods")
  claims = {c.get("metadata", {}).get("name")
            for c in spec.get("volumeClaimTemplates", [])}
  if not claims:
    errors.append(f"{where}: no volumeClaimTemplate; the data would go with "
                  "the pod")
  pod = pod_template(sts).get("spec", {})
  image = first_container(sts).get("image", "")
  if image.split(":")[0] == SWIFT_IMAGE:
    kind, uid = "swift", ctx.swift.uid
  elif image.split(":")[0] == "postgres":
    kind, uid = "postgres", POSTGRES_UID
    if image != POSTGRES_IMAGE:
      errors.append(f"{where}: image {image} is not {POSTGRES_IMAGE}")
  else:
    errors.append(f"{where}: image {image!r} is neither transeg, "
                  f"{POSTGRES_IMAGE} nor {SWIFT_IMAGE} (deploy/swift)")
    return
  check_pod_security(where, pod, uid, errors)
  volumes = {v.get("name") for v in pod.get("volumes", [])} | claims
  ports = container_ports(pod)
  for c in pod.get("containers", []):
    cw = f"{where} container {c.get('name')}"
    for probe_name in ("readinessProbe", "livenessProbe"):
      probe = c.get(probe_name)
      if probe is None:
        errors.append(f"{cw}: no {probe_name}")
        continue
      port = (probe.get("httpGet") or probe.get("tcpSocket") or {}).get("port")
      if port is not None and port not in ports:
        errors.append(f"{cw}: {probe_name} port {port!r} is not a "
                      "containerPort")
    check_resources(cw, c, errors)
    check_container_security(cw, c, errors)
    check_mounts(cw, c, volumes, errors)
    mounts = {m.get("mountPath", "").rstrip("/"): m.get("name")
              for m in c.get("volumeMounts", [])}
    if kind == "postgres":
      pgdata = (env_entry(c, "PGDATA") or {}).get(
          "value", "/var/lib/postgresql/data")
      if not any(pgdata == path or pgdata.startswith(path + "/")
                 for path, name in mounts.items() if name in claims):
        errors.append(f"{cw}: PGDATA {pgdata} is not on the "
                      "volumeClaimTemplate")
      if secret_ref(c, "POSTGRES_PASSWORD") is None:
        errors.append(f"{cw}: no POSTGRES_PASSWORD from a Secret (the image "
                      "does not initialise without one)")
    else:
      if ctx.swift.port not in ports:
        errors.append(f"{cw}: the proxy's bind_port {ctx.swift.port} "
                      "(deploy/swift/proxy-server.conf) is not a containerPort")
      if mounts.get(ctx.swift.data_dir) not in claims:
        errors.append(f"{cw}: the image's data VOLUME {ctx.swift.data_dir} is "
                      "not mounted from a volumeClaimTemplate")
      if not on_empty_dir(ctx.swift.run_dir, c, pod):
        errors.append(f"{cw}: SWIFT_RUN_DIR {ctx.swift.run_dir} is not on an "
                      "emptyDir (the root filesystem is read-only)")
      for name in ("S3_ACCESS_KEY_ID", "S3_SECRET_ACCESS_KEY"):
        if secret_ref(c, name) is None:
          errors.append(f"{cw}: no {name} from a Secret (tempauth's user)")


def check_job(where, job, ctx, code, docker, errors):
  """The store migration (the transeg image) or the trial's bucket Job (the
  Swift image)."""
  pod = pod_template(job).get("spec", {})
  if pod.get("restartPolicy") not in ("Never", "OnFailure"):
    errors.append(f"{where}: restartPolicy must be Never or OnFailure")
  volumes = {v.get("name"): v for v in pod.get("volumes", [])}
  image = first_container(job).get("image", "").split(":")[0]
  if image == "transeg":
    check_pod_security(where, pod, docker.uid, errors)
  elif image == SWIFT_IMAGE:
    check_pod_security(where, pod, ctx.swift.uid, errors)
  else:
    errors.append(f"{where}: image {image!r} is neither transeg nor "
                  f"{SWIFT_IMAGE}")
    return
  for c in pod.get("containers", []):
    cw = f"{where} container {c.get('name')}"
    check_resources(cw, c, errors)
    check_container_security(cw, c, errors)
    check_mounts(cw, c, set(volumes), errors)
    if image == "transeg":
      check_migration(cw, c, volumes, ctx, code, docker, errors)
    else:
      check_bucket_job(cw, c, folder_of(where), ctx, errors)


def check_migration(cw, c, volumes, ctx, code, docker, errors):
  """transeg-server --migrate_store=sqlite:DIR, DIR the StatefulSet's
  claim, into exactly the replicas' store."""
  if c.get("command") not in (None, ["transeg-server"]):
    errors.append(f"{cw}: command must be [transeg-server]")
  flags = {} if c.get("command") else dict(docker.entrypoint_flags)
  flags.update(flag_values(c.get("args", []), code, f"{cw} args", errors))
  source = flags.get("migrate_store") or ""
  if not source.startswith("sqlite:"):
    errors.append(f"{cw}: needs --migrate_store=sqlite:DIR, the embedded store "
                  "to copy")
  else:
    directory = source[len("sqlite:"):].rstrip("/")
    mounts = {m.get("mountPath", "").rstrip("/"): m.get("name")
              for m in c.get("volumeMounts", [])}
    claim = (volumes.get(mounts.get(directory)) or {}).get(
        "persistentVolumeClaim", {}).get("claimName")
    if claim is None:
      errors.append(f"{cw}: --migrate_store {source}: {directory} is not a "
                    "mounted PersistentVolumeClaim")
    elif claim not in ctx.server_claims:
      errors.append(f"{cw}: --migrate_store reads claim {claim}, not the "
                    f"StatefulSet's {sorted(ctx.server_claims)}")
  replicas = ctx.replica_container
  if replicas is None:
    return
  for flag in ("store", "blobs", "s3_endpoint", "s3_region"):
    mine, theirs = flags.get(flag), ctx.replica_flags.get(flag)
    if mine != theirs:
      errors.append(f"{cw}: --{flag} {mine!r} is not the replicas' {theirs!r} "
                    "(deploy/k8s/replicas): it would fill another store")
      continue
    for var in re.findall(r"\$\((\w+)\)", mine or ""):
      if env_entry(c, var) != env_entry(replicas, var):
        errors.append(f"{cw}: env {var} is not the replicas'")
  for name in ("PGPASSWORD", "AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY"):
    if secret_ref(c, name) != secret_ref(replicas, name):
      errors.append(f"{cw}: env {name} {secret_ref(c, name)} is not the "
                    f"replicas' {secret_ref(replicas, name)}")


def check_bucket_job(cw, c, folder, ctx, errors):
  """make-bucket ENDPOINT BUCKET REGION of the store configuration, with
  the replicas' access key."""
  command = c.get("command") or []
  if command[:1] != ["make-bucket"] or \
      ctx.swift.copies.get("/usr/local/bin/make-bucket") != "make-bucket.sh":
    errors.append(f"{cw}: command must run make-bucket (make-bucket.sh, which "
                  "deploy/swift/Dockerfile copies to /usr/local/bin)")
    return
  for variant in variants_for(folder):
    maps = ctx.config_maps_by_folder.get(variant, {})
    args = [expand(a, c, maps, cw, errors) for a in command[1:]]
    data = (maps.get("transeg-store") or {}).get("data") or {}
    got = [args[0] if args else None, bucket_of(args[1] if len(args) > 1
                                                else None),
           args[2] if len(args) > 2 else "us-east-1"]
    want = [data.get("s3_endpoint"), bucket_of(data.get("blobs")),
            data.get("s3_region", "us-east-1")]
    if got != want:
      errors.append(f"{cw}: make-bucket {got} is not the endpoint, bucket and "
                    f"region {want} of ConfigMap transeg-store in {variant}")
  if ctx.replica_container is not None:
    for name in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY"):
      if secret_ref(c, name) != secret_ref(ctx.replica_container, name):
        errors.append(f"{cw}: env {name} {secret_ref(c, name)} is not the "
                      f"replicas' {secret_ref(ctx.replica_container, name)}")


def check_pdb(where, pdb, ctx, errors):
  """Selects exactly the replicas' pods and lets one go at minReplicas."""
  spec = pdb.get("spec", {})
  selector = spec.get("selector", {}).get("matchLabels", {})
  targets = [d for _, d in ctx.deployments
             if labels_match(selector, pod_labels(d))]
  for _, sts in ctx.server_statefulsets:
    if labels_match(selector, pod_labels(sts)):
      errors.append(f"{where}: selector {selector} also selects the pod of "
                    f"StatefulSet {sts['metadata']['name']}")
  if not targets:
    errors.append(f"{where}: selector {selector} selects no Deployment's pods")
    return
  name = targets[0]["metadata"]["name"]
  floor = ctx.hpa_min.get(name, targets[0].get("spec", {}).get("replicas", 1))
  budgets = {"minAvailable", "maxUnavailable"} & set(spec)
  if len(budgets) != 1:
    errors.append(f"{where}: set one of minAvailable and maxUnavailable")
  value = spec.get("maxUnavailable")
  if isinstance(value, int) and not 1 <= value < floor:
    errors.append(f"{where}: maxUnavailable {value} at minReplicas {floor}: "
                  "must let at least one pod go and keep one")
  value = spec.get("minAvailable")
  if isinstance(value, int) and not 1 <= value < floor:
    errors.append(f"{where}: minAvailable {value} at minReplicas {floor}: "
                  "it blocks every eviction (drains hang) or protects nothing")


def check_k8s(repo, code, docker, swift, errors):
  objects, patches = load_k8s(repo, errors)
  by_kind = {}
  for where, doc in objects:
    by_kind.setdefault(doc["kind"], []).append((where, doc))
  services = {d["metadata"]["name"]: d for _, d in by_kind.get("Service", [])}
  ctx = types.SimpleNamespace(
      swift=swift, docs_secrets=documented_secrets(repo),
      services_by_folder={}, config_maps_by_folder={},
      workloads=by_kind.get("StatefulSet", []) + by_kind.get("Deployment", []),
      deployments=by_kind.get("Deployment", []), server_statefulsets=[],
      replica_container=None, replica_flags={}, server_claims=set(),
      hpa_min={})
  for where, svc in by_kind.get("Service", []):
    ctx.services_by_folder.setdefault(folder_of(where), {})[
        svc["metadata"]["name"]] = svc
  config_maps = {}
  for where, config_map in by_kind.get("ConfigMap", []):
    if folder_of(where) in STORE_VARIANTS:
      ctx.config_maps_by_folder.setdefault(folder_of(where), {})[
          config_map["metadata"]["name"]] = config_map
    else:
      config_maps[config_map["metadata"]["name"]] = config_map
      check_tokens(where, config_map, errors)
  for variant in STORE_VARIANTS:
    if "transeg-store" not in ctx.config_maps_by_folder.get(variant, {}):
      errors.append(f"{variant}: no ConfigMap transeg-store")
  statefulsets = {}
  backing = []
  if not by_kind.get("StatefulSet"):
    errors.append("deploy/k8s: no StatefulSet")
  for where, sts in by_kind.get("StatefulSet", []):
    if pod_labels(sts).get("app.kubernetes.io/component") != "server":
      backing.append((where, sts))
      continue
    ctx.server_statefulsets.append((where, sts))
    statefulsets[sts["metadata"]["name"]] = (
        sts, *check_server_workload(where, sts, services, code, docker,
                                    errors))
    for claim in sts["spec"].get("volumeClaimTemplates", []):
      for i in range(sts["spec"].get("replicas", 1)):
        ctx.server_claims.add(f"{claim['metadata']['name']}-"
                              f"{sts['metadata']['name']}-{i}")
  for where, patch in patches:
    base = statefulsets.get((patch.get("metadata") or {}).get("name"))
    if patch.get("kind") != "StatefulSet" or base is None:
      errors.append(f"{where}: patches no StatefulSet of deploy/k8s")
      continue
    merged = strategic_merge(base[0], patch)
    check_schema({k: v for k, v in merged.items()
                  if k not in ("apiVersion", "kind", "metadata")},
                 SCHEMAS[("apps/v1", "StatefulSet")], f"{where} merged", errors)
    # The patch repeats the base's args (lists are replaced whole): they
    # must stay a prefix, or the variants drift apart.
    for base_c, merged_c in zip(base[0]["spec"]["template"]["spec"]["containers"],
                                merged["spec"]["template"]["spec"]["containers"]):
      base_args = base_c.get("args", [])
      if merged_c.get("args", [])[:len(base_args)] != base_args:
        errors.append(f"{where}: container {merged_c.get('name')} args do not "
                      f"start with the base args {base_args}")
    check_server_workload(f"{where} merged", merged, services, code, docker,
                          errors, config_maps, tls=True)
    check_secret_volumes(f"{where} merged", pod_template(merged).get("spec", {}),
                         ctx, errors)
  for where, hpa in by_kind.get("HorizontalPodAutoscaler", []):
    ref = hpa.get("spec", {}).get("scaleTargetRef", {})
    if ref.get("kind") == "Deployment":
      ctx.hpa_min[ref.get("name")] = hpa["spec"].get("minReplicas", 1)
  deployment_flags = []
  for where, dep in ctx.deployments:
    _, _, flags = check_server_workload(where, dep, services, code, docker,
                                        errors)
    deployment_flags.append((where, dep, flags))
    if ctx.replica_container is None:
      ctx.replica_container = first_container(dep)
      ctx.replica_flags = flags.get(ctx.replica_container.get("name"), {})
  if not ctx.deployments:
    errors.append("deploy/k8s/replicas: no Deployment")
  for where, dep, flags in deployment_flags:
    check_deployment(where, dep, flags, ctx, errors)
  for where, sts in backing:
    check_backing_statefulset(where, sts, ctx, errors)
  for where, job in by_kind.get("Job", []):
    check_job(where, job, ctx, code, docker, errors)
  for where, obj in ctx.workloads + by_kind.get("Job", []):
    pod = pod_template(obj).get("spec", {})
    check_secret_volumes(where, pod, ctx, errors)
    for c in pod.get("containers", []):
      check_env(f"{where} container {c.get('name')}", c, folder_of(where), ctx,
                errors)
  for where, svc in by_kind.get("Service", []):
    spec = svc.get("spec", {})
    selected = [(w, obj) for w, obj in ctx.workloads
                if labels_match(spec.get("selector"), pod_labels(obj))]
    if not selected:
      errors.append(f"{where}: selector {spec.get('selector')} selects no "
                    "StatefulSet's or Deployment's pods")
      continue
    for _, obj in selected:
      ports = container_ports(pod_template(obj).get("spec", {}))
      for port in spec.get("ports", []):
        if port.get("targetPort", port.get("port")) not in ports:
          errors.append(f"{where}: port {port.get('name')} targetPort "
                        f"{port.get('targetPort')!r} is not a containerPort of "
                        f"{obj['kind']} {obj['metadata']['name']}")
  for where, hpa in by_kind.get("HorizontalPodAutoscaler", []):
    spec = hpa.get("spec", {})
    ref = spec.get("scaleTargetRef", {})
    deployments = {d["metadata"]["name"]: d for _, d in ctx.deployments}
    if ref.get("kind") == "Deployment" and ref.get("name") in deployments:
      if spec.get("minReplicas", 1) < 2:
        errors.append(f"{where}: minReplicas {spec.get('minReplicas', 1)} "
                      "below 2: one replica down would stop the service")
    else:
      target = statefulsets.get(ref.get("name"))
      if ref.get("kind") != "StatefulSet" or target is None:
        errors.append(f"{where}: scaleTargetRef {ref} is not the StatefulSet "
                      "or the Deployment of deploy/k8s")
      if target is not None and \
          target[0]["spec"].get("volumeClaimTemplates") and \
          spec.get("maxReplicas") != 1:
        errors.append(f"{where}: maxReplicas {spec.get('maxReplicas')} with "
                      "the embedded store (volumeClaimTemplates); must be 1")
    if spec.get("minReplicas", 1) > spec.get("maxReplicas", 0):
      errors.append(f"{where}: minReplicas above maxReplicas")
    for metric in spec.get("metrics", []):
      name = metric.get("pods", {}).get("metric", {}).get("name")
      if metric.get("type") == "Pods" and name not in code.families:
        errors.append(f"{where}: Pods metric {name} is not a family of "
                      "server/ops/telemetry.cc")
  for where, pdb in by_kind.get("PodDisruptionBudget", []):
    check_pdb(where, pdb, ctx, errors)
  for where, monitor in by_kind.get("ServiceMonitor", []):
    spec = monitor.get("spec", {})
    selector = spec.get("selector", {}).get("matchLabels", {})
    selected = [s for s in services.values()
                if labels_match(selector, s["metadata"].get("labels", {}))]
    if len(selected) != 1:
      errors.append(f"{where}: selects {len(selected)} Services, not 1 (each "
                    "pod would be scraped once per Service)")
      continue
    port_names = {p.get("name") for p in selected[0]["spec"].get("ports", [])}
    for endpoint in spec.get("endpoints", []):
      if endpoint.get("port") not in port_names:
        errors.append(f"{where}: endpoint port {endpoint.get('port')!r} is not "
                      "a port name of the Service")
  return [d["spec"]["metrics"][0]["pods"]["metric"]["name"]
          for _, d in by_kind.get("HorizontalPodAutoscaler", [])
          if d.get("spec", {}).get("metrics")]


# ---------------------------------------------------------------------------
# Prometheus and Grafana.


def load_yaml(path, errors):
  try:
    return yaml.safe_load(read(path))
  except (OSError, yaml.YAMLError) as e:
    errors.append(f"{path}: YAML does not parse: {e}")
    return None


def check_prometheus(repo, code, hpa_metrics, errors):
  prom_dir = os.path.join(repo, "deploy/prometheus")
  config = load_yaml(os.path.join(prom_dir, "prometheus.yml"), errors) or {}
  jobs = [j.get("job_name") for j in config.get("scrape_configs", [])]
  if "transeg" not in jobs:
    errors.append("prometheus.yml: no scrape job named transeg")
  for rule_file in config.get("rule_files", []):
    if not os.path.exists(os.path.join(prom_dir, rule_file)):
      errors.append(f"prometheus.yml: rule file {rule_file} does not exist")
  alerts = load_yaml(os.path.join(prom_dir, "alerts.yml"), errors) or {}
  seen = set()
  for group in alerts.get("groups", []):
    for rule in group.get("rules", []):
      where = f"alerts.yml {rule.get('alert', '?')}"
      for field in ("alert", "expr", "for", "labels", "annotations"):
        if field not in rule:
          errors.append(f"{where}: missing {field}")
      if rule.get("alert") in seen:
        errors.append(f"{where}: duplicate alert name")
      seen.add(rule.get("alert"))
      if "severity" not in (rule.get("labels") or {}):
        errors.append(f"{where}: labels.severity missing")
      for field in ("summary", "description"):
        if field not in (rule.get("annotations") or {}):
          errors.append(f"{where}: annotations.{field} missing")
      check_expr(str(rule.get("expr", "")), where, code, errors)
  if not seen:
    errors.append("alerts.yml: no alert rules")
  adapter = load_yaml(os.path.join(prom_dir, "adapter-rules.yml"),
                      errors) or {}
  served = set()
  for rule in adapter.get("rules", []):
    check_expr(rule.get("seriesQuery", ""), "adapter-rules.yml seriesQuery",
               code, errors)
    served.add(rule.get("name", {}).get("as"))
  for metric in hpa_metrics:
    if metric not in served:
      errors.append(f"adapter-rules.yml: no rule serves the HPA metric "
                    f"{metric}")


def check_grafana(repo, code, errors):
  grafana_dir = os.path.join(repo, "deploy/grafana")
  dashboards = [n for n in sorted(os.listdir(grafana_dir))
                if n.endswith(".json")]
  if not dashboards:
    errors.append("deploy/grafana: no dashboard")
  shown = set()
  for name in dashboards:
    try:
      dash = json.loads(read(os.path.join(grafana_dir, name)))
    except json.JSONDecodeError as e:
      errors.append(f"deploy/grafana/{name}: JSON does not parse: {e}")
      continue
    for field in ("title", "uid", "panels", "schemaVersion"):
      if field not in dash:
        errors.append(f"deploy/grafana/{name}: missing {field}")
    ids = [p.get("id") for p in dash.get("panels", [])]
    if len(ids) != len(set(ids)):
      errors.append(f"deploy/grafana/{name}: duplicate panel ids")
    for panel in dash.get("panels", []):
      if panel.get("type") == "row":
        continue
      where = f"deploy/grafana/{name} panel {panel.get('title')!r}"
      if not panel.get("targets"):
        errors.append(f"{where}: no queries")
      for target in panel.get("targets", []):
        expr = target.get("expr", "")
        check_expr(expr, where, code, errors)
        shown |= metric_names(expr)
  for family in sorted(code.families):
    derived = {family, family + "_bucket", family + "_count", family + "_sum"}
    if not derived & shown:
      errors.append(f"metric family {family} is not on the dashboard")


# ---------------------------------------------------------------------------
# Dockerfile.


class Dockerfile:
  """The instructions of deploy/Dockerfile, continuation lines joined."""

  def __init__(self, text):
    self.instructions = []  # (KEYWORD, arguments)
    pending = ""
    for line in text.splitlines():
      stripped = line.strip()
      if not pending and (not stripped or stripped.startswith("#")):
        continue
      if pending and stripped.startswith("#"):
        continue
      if stripped.endswith("\\"):
        pending += stripped[:-1] + " "
        continue
      full = pending + stripped
      pending = ""
      keyword, _, args = full.partition(" ")
      self.instructions.append((keyword.upper(), args.strip()))
    self.uid = None
    self.volumes = []
    self.entrypoint_flags = {}

  def all(self, keyword):
    return [a for k, a in self.instructions if k == keyword]


def dockerignore_patterns(repo):
  path = os.path.join(repo, ".dockerignore")
  if not os.path.exists(path):
    return []
  return [l.strip() for l in read(path).splitlines()
          if l.strip() and not l.startswith("#")]


def ignored(path, patterns):
  first = path.split("/")[0]
  return any(re.fullmatch(p.replace("*", ".*"), first) or
             re.fullmatch(p.replace("**/", "(.*/)?").replace("*", "[^/]*"),
                          path) for p in patterns)


def runtime_packages(run):
  """Packages named by `apt-get install` in one RUN instruction."""
  m = re.search(r"apt-get install((?:\s+[\w.+-]+)+)", run)
  if not m:
    return []
  return [w for w in m.group(1).split() if not w.startswith("-")]


@functools.lru_cache(maxsize=None)
def apt_candidates(packages):
  """The subset of `packages` (a tuple) apt can install, from one
  apt-cache policy call (each call costs seconds), or None when apt has no
  package lists."""
  try:
    out = subprocess.run(["apt-cache", "policy", "libc6", *packages],
                         capture_output=True, text=True).stdout
  except FileNotFoundError:
    return None
  known = set()
  for block in re.split(r"^(?=\S)", out, flags=re.M):
    m = re.match(r"(\S+):\n", block)
    if m and "Candidate: (none)" not in block:
      known.add(m.group(1))
  if "libc6" not in known:
    return None
  return known


@functools.lru_cache(maxsize=None)
def linked_packages(binary):
  """Debian packages of the libraries `binary` lists as NEEDED, as a tuple
  of (library, package or None) (cached: the self-test validates many
  copies against the same binaries)."""
  dynamic = subprocess.run(["readelf", "-d", binary], capture_output=True,
                           text=True, check=True).stdout
  needed = re.findall(r"Shared library: \[(.+?)\]", dynamic)
  cache = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True,
                         check=True).stdout
  paths = {}
  for line in cache.splitlines():
    m = re.match(r"\s*(\S+) \((.*)\) => (\S+)", line)
    if m and "x86-64" in m.group(2) and m.group(1) not in paths:
      paths[m.group(1)] = m.group(3)
  # usrmerge: dpkg may know a file under /usr or without it, by its link
  # name or its real name. One dpkg -S call for every candidate path.
  candidates = {}
  for lib in needed:
    if lib in paths:
      real = os.path.realpath(paths[lib])
      for path in {paths[lib], real, "/usr" + paths[lib], "/usr" + real,
                   re.sub(r"^/usr", "", real)}:
        candidates[path] = lib
  out = subprocess.run(["dpkg", "-S", *sorted(candidates)],
                       capture_output=True, text=True).stdout
  owners = {}
  for line in out.splitlines():
    package, _, path = line.rpartition(": ")
    if path in candidates and "diversion" not in package:
      owners[candidates[path]] = package.split(":")[0]
  return tuple((lib, owners.get(lib)) for lib in needed)


def check_dockerfile(repo, code, binaries, errors):
  path = os.path.join(repo, "deploy/Dockerfile")
  text = read(path)
  docker = Dockerfile(text)
  if syntax_directive(text):
    errors.append("Dockerfile: a `# syntax=` directive pulls the frontend "
                  "image from a registry before the build")
  stages = [a.split() for a in docker.all("FROM")]
  if len(stages) < 2 or stages[0][0] != "debian:12" or \
      stages[-1][0] != "debian:12-slim":
    errors.append("Dockerfile: stages must build on debian:12 and run on "
                  "debian:12-slim")
  stage_names = [s[2] for s in stages if len(s) == 3 and s[1].upper() == "AS"]
  patterns = dockerignore_patterns(repo)
  copied_binaries = []
  for args in docker.all("COPY"):
    words = args.split()
    options = [w for w in words if w.startswith("--")]
    sources = [w for w in words if not w.startswith("--")][:-1]
    from_stage = [o.split("=", 1)[1] for o in options
                  if o.startswith("--from=")]
    if from_stage:
      if from_stage[0] not in stage_names:
        errors.append(f"Dockerfile: COPY --from={from_stage[0]} names no "
                      "stage")
      for source in sources:
        m = re.fullmatch(r"/src/build/(\w+/[\w-]+)", source)
        if m is None or m.group(1) not in code.binaries:
          errors.append(f"Dockerfile: COPY --from {source} is not a binary "
                        "that CMake builds under /src/build")
        else:
          copied_binaries.append(m.group(1))
      continue
    for source in sources:
      if not os.path.exists(os.path.join(repo, source)):
        errors.append(f"Dockerfile: COPY source {source} does not exist")
      elif ignored(source, patterns):
        errors.append(f"Dockerfile: COPY source {source} is excluded by "
                      ".dockerignore")
  build_targets = " ".join(docker.all("RUN"))
  for binary in copied_binaries:
    if binary.split("/")[1] not in build_targets.split():
      errors.append(f"Dockerfile: {binary} is copied but not built "
                    "(--target)")
  users = docker.all("USER")
  if not users or users[-1].split(":")[0] in ("0", "root"):
    errors.append("Dockerfile: the runtime stage must end with a non-root "
                  "USER")
  else:
    docker.uid = int(users[-1].split(":")[0]) if \
        users[-1].split(":")[0].isdigit() else users[-1]
  if docker.uid != IMAGE_UID:
    errors.append(f"Dockerfile: USER {docker.uid} is not uid {IMAGE_UID}")
  healthchecks = docker.all("HEALTHCHECK")
  if not healthchecks or "transeg-health" not in healthchecks[-1]:
    errors.append("Dockerfile: HEALTHCHECK must call transeg-health "
                  "(grpc.health.v1)")
  exposed = " ".join(docker.all("EXPOSE")).split()
  for port in ("50051", "9464"):
    if port not in exposed:
      errors.append(f"Dockerfile: EXPOSE {port} missing")
  for volume in docker.all("VOLUME"):
    docker.volumes += volume.split()
  entrypoints = docker.all("ENTRYPOINT")
  try:
    entrypoint = json.loads(entrypoints[-1]) if entrypoints else []
  except json.JSONDecodeError:
    entrypoint = []
    errors.append("Dockerfile: ENTRYPOINT must be in exec (JSON) form")
  if entrypoint[:1] != ["transeg-server"]:
    errors.append("Dockerfile: ENTRYPOINT must run transeg-server")
  docker.entrypoint_flags = flag_values(entrypoint[1:], code,
                                        "Dockerfile ENTRYPOINT", errors)
  for flag, value in (("listen", "0.0.0.0:50051"),
                      ("metrics_listen", "0.0.0.0:9464")):
    if docker.entrypoint_flags.get(flag) != value:
      errors.append(f"Dockerfile: ENTRYPOINT needs --{flag} {value}")
  if docker.entrypoint_flags.get("data_dir") not in docker.volumes:
    errors.append("Dockerfile: --data_dir is not the VOLUME")

  runs = docker.all("RUN")
  runtime_runs = [r for r in runs if "apt-get install" in r]
  packages = runtime_packages(runtime_runs[-1]) if runtime_runs else []
  if not packages:
    errors.append("Dockerfile: no runtime apt-get install")
  for package in packages:
    if package.endswith("-dev"):
      errors.append(f"Dockerfile: runtime package {package} is a -dev package")
  known = apt_candidates(tuple(packages))
  if known is None:
    print("note: apt has no package lists; package names not checked")
  else:
    for package in packages:
      if package not in known:
        errors.append(f"Dockerfile: runtime package {package} is not a Debian "
                      "package (apt-cache policy)")
  if binaries:
    needed = {}
    for binary in binaries:
      if not os.path.isfile(binary):
        errors.append(f"--binary {binary} does not exist")
        continue
      needed.update(linked_packages(os.path.realpath(binary)))
    for lib, owner in sorted(needed.items()):
      if owner is None:
        errors.append(f"{lib}: no Debian package owns it")
    wanted = {o for o in needed.values() if o} - BASE_IMAGE_PACKAGES
    for package in sorted(wanted - set(packages)):
      errors.append(f"Dockerfile: runtime stage lacks {package} (linked by "
                    "the binaries)")
    for package in sorted(set(packages) - wanted):
      errors.append(f"Dockerfile: runtime package {package} is linked by none "
                    "of the binaries")
  deps = read(os.path.join(repo, "deploy/install-deps.sh"))
  if not re.search(r"\bpython3-yaml\b", deps):
    errors.append("deploy/install-deps.sh lacks python3-yaml (this test)")
  return docker


def syntax_directive(text):
  """Whether `text` (a Dockerfile) starts with a `# syntax=` parser
  directive: BuildKit then fetches that frontend image (from Docker Hub for
  docker/dockerfile:1) before anything else, which fails without a
  registry, and the built-in frontend of Docker >= 20.10 has the
  RUN --mount syntax anyway."""
  for line in text.splitlines():
    m = re.match(r"#\s*(\w+)\s*=", line)
    if not m:
      return False
    if m.group(1).lower() == "syntax":
      return True
  return False


def check_swift_image(repo, errors):
  """deploy/swift: the all-in-one Swift image of the in-cluster trial.
  Returns what the manifests must agree with: uid, the proxy's port and
  s3api location, the data and run directories of swift-aio.sh, and the
  files COPY puts in the image (destination -> source)."""
  base = os.path.join(repo, "deploy/swift")
  where = "deploy/swift/Dockerfile"
  info = types.SimpleNamespace(uid=None, port=None, location="us-east-1",
                               data_dir=None, run_dir=None, copies={})
  text = read(os.path.join(base, "Dockerfile"))
  if syntax_directive(text):
    errors.append(f"{where}: a `# syntax=` directive pulls the frontend image "
                  "from a registry before the build")
  docker = Dockerfile(text)
  if [a.split()[0] for a in docker.all("FROM")] != ["debian:12-slim"]:
    errors.append(f"{where}: must be one stage FROM debian:12-slim")
  for args in docker.all("COPY"):
    words = [w for w in args.split() if not w.startswith("--")]
    destination = words[-1] if words else ""
    for source in words[:-1]:
      path = os.path.join(base, source)
      if not os.path.isfile(path):
        errors.append(f"{where}: COPY source {source} does not exist in "
                      "deploy/swift (the build context)")
        continue
      target = destination + os.path.basename(source) \
          if destination.endswith("/") else destination
      info.copies[target] = source
      if source.endswith(".sh") and not os.access(path, os.X_OK):
        errors.append(f"{where}: {source} is not executable (COPY keeps the "
                      "file's mode)")
  installs = [r for r in docker.all("RUN") if "apt-get install" in r]
  packages = runtime_packages(installs[-1]) if installs else []
  for package in packages:
    if package.endswith("-dev"):
      errors.append(f"{where}: package {package} is a -dev package")
  for package in sorted(SWIFT_PACKAGES - set(packages)):
    errors.append(f"{where}: lacks package {package} (swift-aio.sh and "
                  "make-bucket.sh run what it provides)")
  known = apt_candidates(tuple(packages))
  if known is not None:
    for package in packages:
      if package not in known:
        errors.append(f"{where}: package {package} is not a Debian package "
                      "(apt-cache policy)")
  users = docker.all("USER")
  uid = users[-1].split(":")[0] if users else "0"
  if not uid.isdigit() or int(uid) == 0:
    errors.append(f"{where}: USER must be a numeric uid other than 0 (the "
                  "kubelet checks runAsNonRoot on numbers)")
  else:
    info.uid = int(uid)
  script = read(os.path.join(base, "swift-aio.sh"))

  def default(variable):
    m = re.search(r"\$\{" + variable + r":-([^}]+)\}", script)
    return m.group(1) if m else None

  conf_src = default("SWIFT_CONF_SRC")
  info.data_dir = default("SWIFT_DATA_DIR")
  info.run_dir = default("SWIFT_RUN_DIR")
  if info.data_dir not in " ".join(docker.all("VOLUME")).split():
    errors.append(f"{where}: VOLUME is not swift-aio.sh's SWIFT_DATA_DIR "
                  f"{info.data_dir}")
  if info.copies.get("/etc/swift/swift.conf") != "swift.conf":
    errors.append(f"{where}: swift.conf must go to /etc/swift/swift.conf "
                  "(Swift reads it from there only)")
  for name in ("account", "container", "object", "proxy"):
    if info.copies.get(f"{conf_src}/{name}-server.conf") != \
        f"{name}-server.conf":
      errors.append(f"{where}: {name}-server.conf is not copied to "
                    f"{conf_src}/, where swift-aio.sh reads it")
  entrypoints = docker.all("ENTRYPOINT")
  try:
    entrypoint = json.loads(entrypoints[-1]) if entrypoints else []
  except json.JSONDecodeError:
    entrypoint = []
  if not entrypoint or \
      info.copies.get(f"/usr/local/bin/{entrypoint[0]}") != "swift-aio.sh":
    errors.append(f"{where}: ENTRYPOINT must run swift-aio.sh (exec form), "
                  "copied to /usr/local/bin")
  if info.copies.get("/usr/local/bin/make-bucket") != "make-bucket.sh":
    errors.append(f"{where}: make-bucket.sh is not copied to "
                  "/usr/local/bin/make-bucket (the bucket Job runs it)")

  def load(name):
    conf = configparser.ConfigParser(interpolation=None)
    try:
      conf.read_string(read(os.path.join(base, name)))
    except (OSError, configparser.Error) as e:
      errors.append(f"deploy/swift/{name}: does not parse: {e}")
    return conf

  proxy = load("proxy-server.conf")
  try:
    info.port = proxy.getint("DEFAULT", "bind_port")
  except (configparser.Error, ValueError):
    errors.append("deploy/swift/proxy-server.conf: no bind_port")
  if str(info.port) not in " ".join(docker.all("EXPOSE")).split():
    errors.append(f"{where}: EXPOSE {info.port} (the proxy's bind_port) "
                  "missing")
  pipeline = proxy.get("pipeline:main", "pipeline", fallback="").split()
  needed = ["healthcheck", "cache", "s3api", "tempauth"]
  for name in needed:
    if name not in pipeline:
      errors.append(f"deploy/swift/proxy-server.conf: the pipeline lacks "
                    f"{name}")
  if set(needed) <= set(pipeline) and not (
      pipeline.index("cache") < pipeline.index("s3api") <
      pipeline.index("tempauth")):
    errors.append("deploy/swift/proxy-server.conf: the pipeline must run "
                  "cache, then s3api, then tempauth")
  sections = re.findall(r"^\[([^\]]+)\]",
                        read(os.path.join(base, "proxy-server.conf")), re.M)
  if sections[-1:] != ["filter:tempauth"]:
    errors.append("deploy/swift/proxy-server.conf: [filter:tempauth] must be "
                  "the last section (swift-aio.sh appends the user to it)")
  info.location = proxy.get("filter:s3api", "location", fallback="us-east-1")
  for name in ("account", "container", "object"):
    conf = load(f"{name}-server.conf")
    if conf.get("DEFAULT", "bind_ip", fallback=None) != "127.0.0.1":
      errors.append(f"deploy/swift/{name}-server.conf: bind_ip must be "
                    "127.0.0.1 (only the proxy is reachable)")
  return info


def validate(repo, binaries):
  errors = []
  code = Code(repo)
  docker = check_dockerfile(repo, code, binaries, errors)
  swift = check_swift_image(repo, errors)
  hpa_metrics = check_k8s(repo, code, docker, swift, errors)
  check_prometheus(repo, code, hpa_metrics, errors)
  check_grafana(repo, code, errors)
  return errors


# ---------------------------------------------------------------------------
# Self-test: each break must be reported, and the unbroken copy must pass.

BREAKS = [
    # (file, text, replacement, expected error fragment)
    ("deploy/k8s/statefulset.yaml", "  port: 50051\n              service: "
     "transeg.v1.LabellingService", "  port: 50052\n              service: "
     "transeg.v1.LabellingService", "port 50052 is not a containerPort"),
    ("deploy/k8s/statefulset.yaml", "service: transeg.v1.LabellingService",
     "service: transeg.v1.LabelingService", "service 'transeg.v1.Labeling"),
    ("deploy/k8s/statefulset.yaml", "readinessProbe:", "readinesProbe:",
     "unknown field 'readinesProbe'"),
    ("deploy/k8s/statefulset.yaml", "    matchLabels:\n      "
     "app.kubernetes.io/name: transeg", "    matchLabels:\n      "
     "app.kubernetes.io/name: transeg-x", "does not match the template"),
    ("deploy/k8s/statefulset.yaml", "              memory: 4Gi\n", "",
     "resources.limits.memory not set"),
    ("deploy/k8s/statefulset.yaml", "cpu: \"2\"", "cpu: \"8\"",
     "cpu request above its limit"),
    ("deploy/k8s/statefulset.yaml", "readOnlyRootFilesystem: true",
     "readOnlyRootFilesystem: false", "readOnlyRootFilesystem must be true"),
    ("deploy/k8s/statefulset.yaml", "--shutdown_grace_seconds=25",
     "--shutdown_grace=25", "--shutdown_grace is not a transeg-server flag"),
    ("deploy/k8s/statefulset.yaml", "terminationGracePeriodSeconds: 40",
     "terminationGracePeriodSeconds: 30", "does not outlast"),
    ("deploy/k8s/statefulset.yaml", "replicas: 1", "replicas: 2",
     "replicas must be 1"),
    ("deploy/k8s/statefulset.yaml", "runAsUser: 10001", "runAsUser: 1000",
     "is not the image's USER"),
    ("deploy/k8s/statefulset.yaml", "mountPath: /var/lib/transeg",
     "mountPath: /var/lib/transeg-data", "VOLUME /var/lib/transeg is not"),
    ("deploy/k8s/statefulset.yaml", "  name: transeg\n  labels:",
     "  name: transeg\n  namespace: prod\n  labels:", "namespace-agnostic"),
    ("deploy/k8s/statefulset.yaml", "serviceName: transeg-headless",
     "serviceName: transeg", "headless Service"),
    ("deploy/k8s/statefulset.yaml", "kind: StatefulSet\n",
     "kind: StatefulSet\n  bad: [\n", "YAML does not parse"),
    ("deploy/k8s/tls/statefulset-tls-patch.yaml",
     "--service=transeg.v1.LabellingService", "--service=transeg.v1.Labelling",
     "service 'transeg.v1.Labelling'"),
    ("deploy/k8s/tls/statefulset-tls-patch.yaml", "- --timeout_seconds=4",
     "- --timeout=4", "--timeout=4 is not a transeg-health flag"),
    ("deploy/k8s/tls/statefulset-tls-patch.yaml",
     "--timeout_seconds=4\n            timeoutSeconds: 5",
     "--timeout_seconds=4\n            timeoutSeconds: 4",
     "does not outlast transeg-health --timeout_seconds 4"),
    ("deploy/k8s/tls/statefulset-tls-patch.yaml", "          startupProbe:\n"
     "            grpc: null\n", "          startupProbe:\n",
     "startupProbe is a native gRPC probe, which cannot speak TLS"),
    ("deploy/k8s/tls/statefulset-tls-patch.yaml",
     "mountPath: /etc/transeg/auth", "mountPath: /etc/transeg/authz",
     "--auth_config /etc/transeg/auth/tokens.json is not under a mounted"),
    ("deploy/k8s/tls/statefulset-tls-patch.yaml",
     "--tls_key=/etc/transeg/tls/tls.key",
     "--tls_key=/etc/transeg/tls/server.key",
     "server.key is not one of the Secret keys"),
    ("deploy/k8s/tls/statefulset-tls-patch.yaml",
     "- --shutdown_grace_seconds=25", "- --shutdown_grace_seconds=20",
     "args do not start with the base args"),
    ("deploy/k8s/tls/auth-configmap.yaml", "tokens.json: |", "tokens: |",
     "key tokens.json is not in ConfigMap transeg-auth"),
    ("deploy/k8s/tls/auth-configmap.yaml", '"roles": ["admin"]',
     '"roles": ["root"]', "roles ['root'] not a non-empty subset"),
    ("deploy/k8s/tls/auth-configmap.yaml", '"sha256": "0000', '"sha256": "000',
     "sha256 is not 64 lowercase hex digits"),
    ("deploy/k8s/service.yaml", "targetPort: metrics\n      protocol: TCP\n"
     "      appProtocol: http\n---", "targetPort: metric\n      protocol: TCP\n"
     "      appProtocol: http\n---",
     "targetPort 'metric' is not a containerPort"),
    ("deploy/k8s/hpa.yaml", "    name: transeg\n  minReplicas",
     "    name: transeg-server\n  minReplicas", "is not the StatefulSet"),
    ("deploy/k8s/hpa.yaml", "maxReplicas: 1", "maxReplicas: 4",
     "maxReplicas 4 with the embedded store"),
    ("deploy/k8s/hpa.yaml", "name: transeg_active_streams",
     "name: transeg_active_stream", "transeg_active_stream is not a family"),
    ("deploy/k8s/servicemonitor.yaml", "- port: metrics", "- port: metric",
     "endpoint port 'metric' is not"),
    ("deploy/k8s/servicemonitor.yaml",
     "      app.kubernetes.io/component: server\n  endpoints", "  endpoints",
     "selects 4 Services"),
    ("deploy/prometheus/alerts.yml", "        for: 2m\n", "",
     "TransegDown: missing for"),
    ("deploy/prometheus/alerts.yml", "transeg_frames_ingested_total[5m]",
     "transeg_frames_ingested[5m]", "unknown metric transeg_frames_ingested "),
    ("deploy/prometheus/alerts.yml", "          severity: critical\n"
     "        annotations:\n          summary: \"transeg pod",
     "          team: ml\n        annotations:\n          summary: "
     "\"transeg pod", "labels.severity missing"),
    ("deploy/prometheus/adapter-rules.yml", 'as: "transeg_active_streams"',
     'as: "transeg_streams"', "no rule serves the HPA metric"),
    ("deploy/grafana/transeg-dashboard.json",
     "transeg_ingested_bytes_total{", "transeg_ingest_bytes_total{",
     "transeg_ingested_bytes_total is not on the dashboard"),
    ("deploy/grafana/transeg-dashboard.json", '"uid": "transeg-overview",',
     '"uid": "transeg-overview",,', "JSON does not parse"),
    ("deploy/Dockerfile", "# transeg-server image.",
     "# syntax=docker/dockerfile:1\n# transeg-server image.",
     "`# syntax=` directive pulls the frontend"),
    ("deploy/Dockerfile", "COPY client client", "COPY clients client",
     "COPY source clients does not exist"),
    (".dockerignore", "compile_commands.json", "compile_commands.json\nclient",
     "COPY source client is excluded by .dockerignore"),
    ("deploy/Dockerfile", "      libsqlite3-0 \\\n",
     "      libsqlite3-dev \\\n", "libsqlite3-dev is a -dev package"),
    ("deploy/Dockerfile", "      libpng16-16 \\\n",
     "      libpng16-16 \\\n      libtranseg-not-a-package9 \\\n",
     "libtranseg-not-a-package9 is not a Debian package"),
    ("deploy/Dockerfile", "USER 10001:10001", "USER root",
     "non-root USER"),
    ("deploy/Dockerfile", "CMD [\"transeg-health\"",
     "CMD [\"grpc_health_probe\"", "HEALTHCHECK must call transeg-health"),
    ("deploy/Dockerfile", '"--metrics_listen", "0.0.0.0:9464"',
     '"--metrics_address", "0.0.0.0:9464"',
     "--metrics_address is not a transeg-server flag"),
    ("deploy/Dockerfile", "/src/build/server/transeg-health /usr",
     "/src/build/server/transeg-probe /usr", "transeg-probe is not a binary"),
    # The replicas (deploy/k8s/replicas/).
    ("deploy/k8s/replicas/deployment.yaml", "  port: 50051\n              "
     "service: transeg.v1.LabellingService", "  port: 50052\n              "
     "service: transeg.v1.LabellingService",
     "readinessProbe port 50052 is not a containerPort"),
    ("deploy/k8s/replicas/deployment.yaml", "    rollingUpdate:\n      "
     "maxUnavailable: 0", "    rollingUpdate:\n      maxUnavailable: 1",
     "maxUnavailable 0 (a rollout would drop capacity)"),
    ("deploy/k8s/replicas/deployment.yaml", "  replicas: 2", "  replicas: 1",
     "replicas 1; at least 2"),
    ("deploy/k8s/replicas/deployment.yaml",
     "      # Tells these pods from the StatefulSet's, whose selector lacks "
     "it.\n      transeg/store: external\n", "",
     "also selects the pods of StatefulSet transeg"),
    ("deploy/k8s/replicas/deployment.yaml",
     "                topologyKey: kubernetes.io/hostname",
     "                topologyKey: topology.kubernetes.io/zone",
     "no podAntiAffinity term on kubernetes.io/hostname"),
    ("deploy/k8s/replicas/deployment.yaml", "          emptyDir:\n"
     "            sizeLimit: 1Gi", "          persistentVolumeClaim:\n"
     "            claimName: transeg-data",
     "a replica keeps no state of its own"),
    ("deploy/k8s/replicas/deployment.yaml", "            - --store=$(TRANSEG_STORE)\n",
     "", "needs --store postgres://"),
    ("deploy/k8s/replicas/deployment.yaml", "--blobs=$(TRANSEG_BLOBS)",
     "--blob=$(TRANSEG_BLOBS)", "--blob is not a transeg-server flag"),
    ("deploy/k8s/replicas/deployment.yaml", "--s3_endpoint=$(TRANSEG_S3_ENDPOINT)",
     "--s3_endpoint=$(TRANSEG_S3_ENDPIONT)",
     "$(TRANSEG_S3_ENDPIONT) is no env var"),
    ("deploy/k8s/replicas/deployment.yaml", "            - --job_workers=2\n",
     "            - --job_workers=2\n            - --replica_id=transeg\n",
     "--replica_id is the same in every pod"),
    ("deploy/k8s/replicas/deployment.yaml", "                  name: "
     "transeg-postgres\n", "                  name: transeg-postgress\n",
     "Secret transeg-postgress key password, which no `kubectl create"),
    ("deploy/k8s/replicas/deployment.yaml", "            - name: "
     "AWS_SECRET_ACCESS_KEY\n              valueFrom:\n                "
     "secretKeyRef:\n                  name: transeg-s3\n                  "
     "key: secret_access_key", "            - name: AWS_SECRET_ACCESS_KEY\n"
     "              value: replace-me",
     "env AWS_SECRET_ACCESS_KEY is a credential"),
    ("deploy/k8s/replicas/deployment.yaml", "                  key: store",
     "                  key: stores",
     "key stores is not in ConfigMap transeg-store of deploy/k8s/external"),
    ("deploy/k8s/replicas/deployment.yaml",
     "terminationGracePeriodSeconds: 40",
     "terminationGracePeriodSeconds: 30", "does not outlast"),
    ("deploy/k8s/replicas/deployment.yaml", "            readOnlyRootFilesystem"
     ": true", "            readOnlyRootFilesystem: false",
     "readOnlyRootFilesystem must be true"),
    ("deploy/k8s/replicas/hpa.yaml", "minReplicas: 2", "minReplicas: 1",
     "minReplicas 1 below 2"),
    ("deploy/k8s/replicas/hpa.yaml", "    name: transeg\n  minReplicas",
     "    name: transeg-replicas\n  minReplicas",
     "is not the StatefulSet or the Deployment"),
    ("deploy/k8s/replicas/pdb.yaml", "maxUnavailable: 1", "minAvailable: 2",
     "minAvailable 2 at minReplicas 2"),
    ("deploy/k8s/replicas/pdb.yaml", "      transeg/store: external\n", "",
     "also selects the pod of StatefulSet transeg"),
    # Store configurations and the trial.
    ("deploy/k8s/external/store-config.yaml", "postgres://transeg@postgres",
     "postgres://transeg:secret@postgres", "password in the URI"),
    ("deploy/k8s/external/store-config.yaml", "?sslmode=require",
     "?sslmode=prefer", "sslmode=prefer leaves the traffic"),
    ("deploy/k8s/external/store-config.yaml", "blobs: s3://transeg-frames",
     "blobs: file:/var/lib/transeg/blobs", "a directory per pod"),
    ("deploy/k8s/external/store-config.yaml", "s3_endpoint: https://s3.example",
     "s3_endpoint: https://s3.example/transeg-frames",
     "is not scheme://host[:port]"),
    ("deploy/k8s/try-in-cluster/store-config.yaml", "@transeg-postgres:",
     "@transeg-pg:", "host transeg-pg names no Service of"),
    ("deploy/k8s/try-in-cluster/store-config.yaml", ":5432/", ":5433/",
     "port 5433 is not a port of Service transeg-postgres"),
    ("deploy/k8s/try-in-cluster/store-config.yaml", "5432/transeg?",
     "5432/labels?", "database labels is not POSTGRES_DB transeg"),
    ("deploy/k8s/try-in-cluster/store-config.yaml", "http://transeg-s3:8080",
     "http://transeg-postgres:5432",
     "Service transeg-postgres is not in front of the Swift"),
    ("deploy/k8s/try-in-cluster/store-config.yaml", "s3_region: us-east-1",
     "s3_region: eu-west-1", "is not the s3api location us-east-1"),
    ("deploy/k8s/try-in-cluster/store-config.yaml", "s3_region: us-east-1\n",
     "", "key s3_region is not in ConfigMap transeg-store of "
     "deploy/k8s/try-in-cluster"),
    ("deploy/k8s/try-in-cluster/postgres.yaml", "image: postgres:15-bookworm",
     "image: postgres:16", "is not postgres:15-bookworm"),
    ("deploy/k8s/try-in-cluster/postgres.yaml",
     "value: /var/lib/postgresql/data/pgdata", "value: /pgdata",
     "PGDATA /pgdata is not on the volumeClaimTemplate"),
    ("deploy/k8s/try-in-cluster/postgres.yaml", "      targetPort: postgres",
     "      targetPort: postgresql",
     "targetPort 'postgresql' is not a containerPort"),
    ("deploy/k8s/try-in-cluster/postgres.yaml", "runAsUser: 999",
     "runAsUser: 0", "pod runAsUser 0 is not the image's USER 999"),
    ("deploy/k8s/try-in-cluster/postgres.yaml", "                  key: "
     "password", "                  key: postgres-password",
     "PGPASSWORD ('transeg-postgres', 'password') is not the "
     "POSTGRES_PASSWORD"),
    ("deploy/k8s/try-in-cluster/s3.yaml", "containerPort: 8080",
     "containerPort: 8081", "the proxy's bind_port 8080"),
    ("deploy/k8s/try-in-cluster/s3.yaml", "mountPath: /srv/swift",
     "mountPath: /srv/objects", "data VOLUME /srv/swift is not mounted"),
    ("deploy/k8s/try-in-cluster/s3.yaml", "                  key: "
     "secret_access_key", "                  key: secret_key",
     "that transeg-s3 accepts"),
    ("deploy/k8s/try-in-cluster/s3.yaml", "    spec:\n        accessModes",
     "    spec:\n        accesModes", "unknown field 'accesModes'"),
    ("deploy/k8s/try-in-cluster/bucket-job.yaml", "restartPolicy: OnFailure",
     "restartPolicy: Always", "restartPolicy must be Never or OnFailure"),
    ("deploy/k8s/try-in-cluster/bucket-job.yaml", '"$(TRANSEG_BLOBS)"',
     '"s3://transeg-masks"', "is not the endpoint, bucket and region"),
    ("deploy/k8s/try-in-cluster/bucket-job.yaml", '["make-bucket",',
     '["make_bucket",', "command must run make-bucket"),
    ("deploy/k8s/try-in-cluster/postgres.yaml", "      volumes:\n",
     "      volumes:\n        - name: x\n          secret:\n            "
     "secretName: transeg-postgres-tls\n",
     "mounts Secret transeg-postgres-tls, which no"),
    ("deploy/k8s/try-in-cluster/postgres.yaml",
     "apiVersion: v1\nkind: Service\n", "apiVersion: v1\nkind: Secret\n"
     "metadata:\n  name: transeg-postgres\nstringData:\n  password: x\n"
     "---\napiVersion: v1\nkind: Service\n", "a Secret in git"),
    # The store migration.
    ("deploy/k8s/migrate-store/job.yaml", "--migrate_store=sqlite:/var/lib/"
     "transeg", "--migrate_store=sqlite:/data",
     "/data is not a mounted PersistentVolumeClaim"),
    ("deploy/k8s/migrate-store/job.yaml", "claimName: data-transeg-0",
     "claimName: data-transeg-1", "reads claim data-transeg-1, not"),
    ("deploy/k8s/migrate-store/job.yaml", "- --blobs=$(TRANSEG_BLOBS)",
     "- --blobs=s3://transeg-frames", "is not the replicas'"),
    ("deploy/k8s/migrate-store/job.yaml", "--migrate_store=sqlite",
     "--migrate-store=sqlite", "is not a --flag"),
    # The Swift image (deploy/swift/).
    ("deploy/swift/Dockerfile", "      swift-proxy \\\n", "",
     "lacks package swift-proxy"),
    ("deploy/swift/Dockerfile", "      memcached \\\n",
     "      memcached \\\n      swift-not-a-package9 \\\n",
     "swift-not-a-package9 is not a Debian package"),
    ("deploy/swift/Dockerfile", "USER 10002:10002", "USER swift-aio",
     "USER must be a numeric uid"),
    ("deploy/swift/Dockerfile", "COPY make-bucket.sh /usr/local/bin/"
     "make-bucket", "COPY make-bucket.sh /usr/local/bin/mkbucket",
     "make-bucket.sh is not copied to /usr/local/bin/make-bucket"),
    ("deploy/swift/Dockerfile", "object-server.conf /etc/swift-aio/",
     "object-server.conf /etc/swift/", "is not copied to /etc/swift-aio/"),
    ("deploy/swift/Dockerfile", "COPY swift.conf", "COPY swift-hash.conf",
     "COPY source swift-hash.conf does not exist in deploy/swift"),
    ("deploy/swift/Dockerfile", "EXPOSE 8080", "EXPOSE 80",
     "EXPOSE 8080 (the proxy's bind_port) missing"),
    ("deploy/swift/proxy-server.conf", "listing_formats s3api tempauth",
     "listing_formats tempauth s3api", "cache, then s3api, then tempauth"),
    ("deploy/swift/proxy-server.conf", "[filter:tempauth]\nuse = egg:swift#"
     "tempauth\n", "[filter:tempauth]\nuse = egg:swift#tempauth\n\n"
     "[filter:ratelimit]\nuse = egg:swift#ratelimit\n",
     "[filter:tempauth] must be the last section"),
    ("deploy/swift/object-server.conf", "bind_ip = 127.0.0.1",
     "bind_ip = 0.0.0.0", "bind_ip must be 127.0.0.1"),
    # Docs and flags.
    ("docs/deploy.md", "kubectl create secret generic -n $NS transeg-tls",
     "kubectl create secret generic -n $NS transeg-tls-certs",
     "mounts Secret transeg-tls, which no"),
    ("server/main.cc", "ABSL_FLAG(std::string, blobs,",
     "ABSL_FLAG(std::string, blobz,",
     "--blobs is not a transeg-server flag"),
]

# What the validator reads besides deploy/, copied for the self-test.
INPUTS = ["deploy", ".dockerignore", "CMakeLists.txt", "cmake", "proto",
          "core", "server", "client", "docs/deploy.md"]


def self_test(repo, binaries):
  failures = []
  with tempfile.TemporaryDirectory() as tmp:
    for item in INPUTS:
      source = os.path.join(repo, item)
      target = os.path.join(tmp, item)
      os.makedirs(os.path.dirname(target), exist_ok=True)
      if os.path.isdir(source):
        shutil.copytree(source, target)
      else:
        shutil.copy(source, target)
    baseline = validate(tmp, binaries)
    if baseline:
      failures.append("the unbroken copy fails:\n  " + "\n  ".join(baseline))
    has_apt = apt_candidates(()) is not None
    for path, text, replacement, expected in BREAKS:
      if "not a Debian package" in expected and not has_apt:
        print(f"skipped (no apt package lists): {expected}")
        continue
      full = os.path.join(tmp, path)
      original = read(full)
      if original.count(text) != 1:
        failures.append(f"break of {path}: {text!r} occurs "
                        f"{original.count(text)} times, not once")
        continue
      with open(full, "w", encoding="utf-8") as f:
        f.write(original.replace(text, replacement))
      errors = validate(tmp, binaries)
      with open(full, "w", encoding="utf-8") as f:
        f.write(original)
      if not any(expected in e for e in errors):
        failures.append(f"break of {path} ({text!r} -> {replacement!r}) was "
                        f"not reported as {expected!r}; errors: {errors}")
  print(f"self-test: {len(BREAKS)} breaks, {len(failures)} failures")
  for failure in failures:
    print("FAIL:", failure)
  return 1 if failures else 0


def main():
  parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  parser.add_argument("--repo", required=True, help="repository root")
  parser.add_argument("--binary", action="append", default=[],
                      help="a built binary the runtime image ships")
  parser.add_argument("--self-test", action="store_true")
  options = parser.parse_args()
  if options.self_test:
    return self_test(options.repo, options.binary)
  errors = validate(options.repo, options.binary)
  kubectl_agrees(options.repo, errors)
  for error in errors:
    print("ERROR:", error)
  print(f"{len(errors)} errors")
  return 1 if errors else 0


if __name__ == "__main__":
  sys.exit(main())
