# One shard of an active-damping study per pod: a Kubernetes Indexed Job. Each pod runs
# `active-damping sweep ARGS --shard $JOB_COMPLETION_INDEX/N` and writes its shard to a shared
# volume; merge-job.yaml joins them. Set N in BOTH `completions` and SHARDS below, the study's
# flags in `args`, and the image to one that contains the `active-damping` binary.
#   kubectl apply -f deploy/k8s/pvc.yaml -f deploy/k8s/sweep-job.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/ad-sweep
#   kubectl apply -f deploy/k8s/merge-job.yaml
apiVersion: batch/v1
kind: Job
metadata:
  name: ad-sweep
spec:
  completionMode: Indexed
  completions: 16          # = SHARDS
  parallelism: 16
  backoffLimitPerIndex: 2  # a failed shard is retried on its own
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example/active-damping:latest
          env:
            - name: SHARDS
              value: "16"
            - name: RAYON_NUM_THREADS
              value: "4"
          command: ["/bin/sh", "-c"]
          # "$@" are the study flags from `args`; the shard lands in place only when complete.
          args:
            - >-
              active-damping sweep "$@" --shard "$JOB_COMPLETION_INDEX/$SHARDS"
              > /shards/shard-$JOB_COMPLETION_INDEX.jsonl.part &&
              mv /shards/shard-$JOB_COMPLETION_INDEX.jsonl.part /shards/shard-$JOB_COMPLETION_INDEX.jsonl
            - sweep-shard
            - --monte-carlo
            - "100000"
            - --spread
            - base_stiffness=0.2,base_mass=0.1,mhat=0.3,friction_scale=0.5
            - --seed
            - "1"
            - --kbd
            - "40"
          resources:
            requests: { cpu: "4", memory: 1Gi }
            limits: { cpu: "4", memory: 2Gi }
          volumeMounts:
            - { name: shards, mountPath: /shards }
      volumes:
        - name: shards
          persistentVolumeClaim: { claimName: ad-shards }
