# The merge of the campaign scripts/kubernetes/shards.yaml runs (docs/scale-out.md). UNTESTED, as
# that manifest. Apply it once the shards' Job is complete:
#
#   kubectl wait --for=condition=complete --timeout=24h job/mastsim-approach
#   kubectl apply -f scripts/kubernetes/merge.yaml
#
# It checks that every shard's records are present, intact and of the campaign, and writes the
# report a single-machine run writes (the same bytes); otherwise it exits 2 with one line naming
# the file and the field, and writes nothing.
apiVersion: batch/v1
kind: Job
metadata:
  name: mastsim-approach-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.org/mastsim:0.1.0
          command: ["mastsim", "approach", "merge", "/campaign/approach-300"]
          volumeMounts:
            - {name: campaign, mountPath: /campaign}
      volumes:
        - name: campaign
          persistentVolumeClaim: {claimName: mastsim-campaign}
