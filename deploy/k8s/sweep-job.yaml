# One shard of an active-damping study per pod: a Kubernetes Indexed Job. Each pod runs
# `active-damping sweep ARGS --shard $JOB_COMPLETION_INDEX/N` and writes its shard into the
# study's own directory /shards/$STUDY on a shared volume; merge-job.yaml joins them once this
# Job is complete. Set N in BOTH `completions` and SHARDS below (and in merge-job.yaml), a new
# STUDY name per study (in both files), the study's flags in `args`, and the image to one built
# from deploy/Containerfile. Apply all three at once; the merge waits for this Job:
#   kubectl apply -f deploy/k8s/pvc.yaml -f deploy/k8s/sweep-job.yaml -f deploy/k8s/merge-job.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/ad-merge   # then read the result
apiVersion: batch/v1
kind: Job
metadata:
  name: ad-sweep
spec:
  completionMode: Indexed
  completions: 16          # = SHARDS
  parallelism: 16
  backoffLimitPerIndex: 2  # a failed shard is retried on its own; then the Job fails
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example/active-damping:latest
          env:
            - name: SHARDS
              value: "16"
            - name: STUDY      # the study's own directory under /shards
              value: "mc-100k-seed1"
            - name: RAYON_NUM_THREADS
              value: "4"
          command: ["/bin/sh", "-c"]
          # "$@" are the study flags from `args`. A shard lands in place only when complete; an
          # old result in the directory is removed first, so it never passes for this study's.
          args:
            - >-
              d="/shards/$STUDY" && mkdir -p "$d" && rm -f "$d/study.jsonl" &&
              active-damping sweep "$@" --shard "$JOB_COMPLETION_INDEX/$SHARDS"
              > "$d/shard-$JOB_COMPLETION_INDEX.jsonl.part" &&
              mv "$d/shard-$JOB_COMPLETION_INDEX.jsonl.part" "$d/shard-$JOB_COMPLETION_INDEX.jsonl"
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
