# Joins the shards of sweep-job.yaml into /shards/study.jsonl: exactly the unsharded output
# (run lines in index order, then the summary). Refuses missing or repeated shards.
apiVersion: batch/v1
kind: Job
metadata:
  name: ad-merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example/active-damping:latest
          command: ["/bin/sh", "-c"]
          args:
            - active-damping merge /shards/shard-*.jsonl > /shards/study.jsonl.part && mv /shards/study.jsonl.part /shards/study.jsonl
          volumeMounts:
            - { name: shards, mountPath: /shards }
      volumes:
        - name: shards
          persistentVolumeClaim: { claimName: ad-shards }
