"""configs/k8s/rayjob.yaml against the KubeRay RayJob CRD (ray.io/v1), offline.

No cluster or CRD can be had here, so the schema below was written from reading KubeRay's
``ray.io_rayjobs.yaml`` (v1): the field names at each level the manifest uses (a misspelt field is
silently pruned by the API server, so here it is an error), the required ones, and the types the API
server checks: ``rayStartParams`` values are strings (``num-cpus: 0`` unquoted is rejected), replica
counts are int32, resource quantities are integers or quantity strings.
"""

from __future__ import annotations

from pathlib import Path

import jsonschema
import pytest
import yaml

MANIFEST = Path(__file__).resolve().parents[1] / "configs" / "k8s" / "rayjob.yaml"
NUMBER = r"(([0-9]+(\.[0-9]*)?)|(\.[0-9]+))"
QUANTITY = {  # Kubernetes' resource.Quantity: an integer or a string such as "500m", "16Gi", "1e3"
    "anyOf": [
        {"type": "integer"},
        {"type": "string", "pattern": rf"^(\+|-)?{NUMBER}(([KMGTPE]i)|[numkMGTPE]|([eE](\+|-)?{NUMBER}))?$"},
    ]
}
INT32 = {"type": "integer", "minimum": -(2**31), "maximum": 2**31 - 1}
STRING_MAP = {"type": "object", "additionalProperties": {"type": "string"}}
CONTAINER = {
    "type": "object",
    "required": ["name"],
    "properties": {
        "name": {"type": "string"},
        "image": {"type": "string"},
        "resources": {
            "type": "object",
            "additionalProperties": False,
            "properties": {
                "limits": {"type": "object", "additionalProperties": QUANTITY},
                "requests": {"type": "object", "additionalProperties": QUANTITY},
                "claims": {"type": "array"},
            },
        },
        "envFrom": {
            "type": "array",
            "items": {
                "type": "object",
                "additionalProperties": False,
                "properties": {
                    "prefix": {"type": "string"},
                    "secretRef": {"type": "object", "properties": {"name": {"type": "string"}}},
                    "configMapRef": {"type": "object", "properties": {"name": {"type": "string"}}},
                },
            },
        },
    },
}
POD_TEMPLATE = {
    "type": "object",
    "additionalProperties": False,
    "properties": {
        "metadata": {"type": "object"},
        "spec": {
            "type": "object",
            "required": ["containers"],
            "properties": {"containers": {"type": "array", "minItems": 1, "items": CONTAINER}},
        },
    },
}
HEAD_KEYS = ("enableIngress", "headService", "ingressOptions", "labels", "resources", "serviceType")
WORKER_KEYS = ("idleTimeoutSeconds", "labels", "numOfHosts", "priority", "resources", "scaleStrategy", "suspend")
CLUSTER_KEYS = (
    *("authOptions", "autoscalerOptions", "enableInTreeAutoscaling", "gcsFaultToleranceOptions"),
    *("headServiceAnnotations", "historyServerOptions", "managedBy", "networkPolicy", "suspend"),
    *("tlsOptions", "upgradeStrategy"),
)
JOB_KEYS = (
    *("activeDeadlineSeconds", "backoffLimit", "clusterSelector", "deletionStrategy", "entrypointNumCpus"),
    *("entrypointNumGpus", "entrypointResources", "jobId", "managedBy", "metadata", "preRunningDeadlineSeconds"),
    *("submissionMode", "submitterConfig", "submitterPodTemplate", "suspend"),
)
RAYJOB_V1 = {
    "type": "object",
    "required": ["apiVersion", "kind", "metadata", "spec"],
    "additionalProperties": False,
    "properties": {
        "apiVersion": {"const": "ray.io/v1"},
        "kind": {"const": "RayJob"},
        "metadata": {"type": "object", "required": ["name"], "properties": {"name": {"type": "string"}}},
        "spec": {
            "type": "object",
            "additionalProperties": False,
            "properties": {
                **{key: {} for key in JOB_KEYS},
                "entrypoint": {"type": "string"},
                "shutdownAfterJobFinishes": {"type": "boolean"},
                "ttlSecondsAfterFinished": INT32,
                "runtimeEnvYAML": {"type": "string"},
                "rayClusterSpec": {
                    "type": "object",
                    "required": ["headGroupSpec"],
                    "additionalProperties": False,
                    "properties": {
                        **{key: {} for key in CLUSTER_KEYS},
                        "rayVersion": {"type": "string"},
                        "headGroupSpec": {
                            "type": "object",
                            "required": ["template"],
                            "additionalProperties": False,
                            "properties": {
                                **{key: {} for key in HEAD_KEYS},
                                "rayStartParams": STRING_MAP,
                                "template": POD_TEMPLATE,
                            },
                        },
                        "workerGroupSpecs": {
                            "type": "array",
                            "items": {
                                "type": "object",
                                "required": ["groupName", "maxReplicas", "minReplicas", "template"],
                                "additionalProperties": False,
                                "properties": {
                                    **{key: {} for key in WORKER_KEYS},
                                    "groupName": {"type": "string"},
                                    "replicas": INT32,
                                    "minReplicas": INT32,
                                    "maxReplicas": INT32,
                                    "rayStartParams": STRING_MAP,
                                    "template": POD_TEMPLATE,
                                },
                            },
                        },
                    },
                },
            },
        },
    },
}


def manifest() -> dict:
    return yaml.safe_load(MANIFEST.read_text())


def test_the_shipped_rayjob_fits_the_kuberay_crd():
    jsonschema.validate(manifest(), RAYJOB_V1)


def test_the_runtime_env_and_the_entrypoint_are_what_the_project_runs():
    job = manifest()["spec"]
    env = yaml.safe_load(job["runtimeEnvYAML"])
    assert env["env_vars"]["MUJOCO_GL"] == "osmesa" and env["working_dir"] == "/app"
    assert job["entrypoint"].split()[:5] == ["python", "-m", "pipeline.cli", "run", "configs/cluster.yaml"]
    assert (MANIFEST.parents[1] / "cluster.yaml").is_file()
    import ray

    assert job["rayClusterSpec"]["rayVersion"] == ray.__version__, "the cluster's Ray is the one the lock installs"


@pytest.mark.parametrize(
    "path, value, message",
    [
        (("spec", "rayClusterSpec", "headGroupSpec", "rayStartParams", "num-cpus"), 0, "is not of type 'string'"),
        (("spec", "rayClusterSpec", "workerGroupSpecs", 0, "replica"), 2, "Additional properties"),
        (("spec", "shutdownAfterJobFinish"), True, "Additional properties"),
        (("spec", "rayClusterSpec", "workerGroupSpecs", 0, "replicas"), "2", "is not of type 'integer'"),
        (
            (
                "spec",
                "rayClusterSpec",
                "headGroupSpec",
                "template",
                "spec",
                "containers",
                0,
                "resources",
                "limits",
                "memory",
            ),
            "16 GB",
            "does not match",
        ),
    ],
)
def test_the_schema_catches_what_the_api_server_would_reject_or_prune(path, value, message):
    broken = manifest()
    node = broken
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(jsonschema.ValidationError, match=message):
        jsonschema.validate(broken, RAYJOB_V1)
