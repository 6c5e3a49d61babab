# A mastsim campaign's shards as a Kubernetes Indexed Job (docs/scale-out.md).
#
# UNTESTED: no Kubernetes cluster was available where this was written. It follows the Job API
# (batch/v1, completionMode: Indexed, Kubernetes 1.24 or later). The mastsim side of it,
# `--shard auto --shard-count N` reading JOB_COMPLETION_INDEX, is tested (tests/harness,
# tests/cli); this manifest is not.
#
#   kubectl apply -f scripts/kubernetes/shards.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/mastsim-approach
#   kubectl apply -f scripts/kubernetes/merge.yaml
#
# Kubernetes has no dependency between Jobs, hence the `kubectl wait` before the merge. Each pod
# gets its index in JOB_COMPLETION_INDEX (0 .. completions - 1); --shard auto makes it shard
# index + 1 of --shard-count, which must equal completions. A pod that fails is retried
# (backoffLimitPerIndex where the cluster has it, backoffLimit otherwise) with the same index and
# resumes, keeping the records it had written.
#
# The image: any image with mastsim installed, e.g. FROM debian:12 and
# `apt-get install -y ./mastsim_<version>_amd64.deb` (`make package` builds the .deb).
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: mastsim-campaign
spec:
  # Every pod writes into one campaign folder: a volume that many nodes mount at once.
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 50Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: mastsim-approach
spec:
  completionMode: Indexed
  completions: 30
  parallelism: 30
  backoffLimit: 60
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example.org/mastsim:0.1.0
          command: ["mastsim", "approach", "--trials", "300", "--timing", "off", "--threads", "1",
                    "--out", "/campaign/approach-300", "--shard", "auto", "--shard-count", "30"]
          resources:
            requests: {cpu: "1", memory: "1Gi"}
          volumeMounts:
            - {name: campaign, mountPath: /campaign}
      volumes:
        - name: campaign
          persistentVolumeClaim: {claimName: mastsim-campaign}
