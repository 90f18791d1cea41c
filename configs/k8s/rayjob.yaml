# KubeRay RayJob: a fresh Ray cluster that runs configs/cluster.yaml and is torn down afterwards.
# The image must hold the project's dependencies (install requirements.lock into it); the
# project's code comes from the image's /app working tree. kubectl apply -f configs/k8s/rayjob.yaml
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: compose-pipeline
spec:
  entrypoint: python -m pipeline.cli run configs/cluster.yaml --address auto --no-progress
  shutdownAfterJobFinishes: true
  ttlSecondsAfterFinished: 600
  runtimeEnvYAML: |
    working_dir: /app
    env_vars:
      MUJOCO_GL: osmesa
  rayClusterSpec:
    rayVersion: "2.61.0"
    headGroupSpec:
      rayStartParams:
        dashboard-host: "0.0.0.0"
        num-cpus: "0"
      template:
        spec:
          containers:
            - name: ray-head
              image: compose-pipeline:latest
              resources:
                limits: {cpu: "4", memory: 16Gi}
              envFrom:
                - secretRef: {name: compose-pipeline-s3}
    workerGroupSpecs:
      - groupName: gpu-workers
        replicas: 2
        minReplicas: 0
        maxReplicas: 8
        rayStartParams: {}
        template:
          spec:
            containers:
              - name: ray-worker
                image: compose-pipeline:latest
                resources:
                  limits: {cpu: "8", memory: 32Gi, nvidia.com/gpu: "1"}
                envFrom:
                  - secretRef: {name: compose-pipeline-s3}
