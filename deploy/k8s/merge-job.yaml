# Joins the shards of sweep-job.yaml into /shards/$STUDY/study.jsonl: exactly the unsharded
# output (run lines in index order, then the summary). Its init container waits for the
# ad-sweep Job: it exits 0 once that Job is Complete and 1 if it Failed (a shard out of
# retries), so the merge never runs on a partial set and never hangs after a failure. The
# waiting needs read access to Jobs: the ServiceAccount, Role and RoleBinding below (in the
# namespace the Jobs run in). Each shard is named (0 … SHARDS-1), not globbed: a missing one is
# an error, and `merge` refuses shards of different studies or repeated runs.
apiVersion: v1
kind: ServiceAccount
metadata:
  name: ad-merge
---
apiVersion: rbac.authorization.k8s.io/v1
kind: Role
metadata:
  name: ad-merge-watch-jobs
rules:
  - apiGroups: ["batch"]
    resources: ["jobs"]
    verbs: ["get", "list", "watch"]
---
apiVersion: rbac.authorization.k8s.io/v1
kind: RoleBinding
metadata:
  name: ad-merge-watch-jobs
subjects:
  - kind: ServiceAccount
    name: ad-merge
roleRef:
  apiGroup: rbac.authorization.k8s.io
  kind: Role
  name: ad-merge-watch-jobs
---
apiVersion: batch/v1
kind: Job
metadata:
  name: ad-merge
spec:
  backoffLimit: 0   # a failed wait means a failed study: do not retry
  template:
    spec:
      restartPolicy: Never
      serviceAccountName: ad-merge
      initContainers:
        - name: wait-for-shards
          # Any image with kubectl and a POSIX shell.
          image: docker.io/bitnami/kubectl:latest
          command: ["/bin/sh", "-c"]
          args:
            - |
              while :; do
                c=$(kubectl get job ad-sweep -o jsonpath='{.status.conditions[?(@.status=="True")].type}') || c=""
                case " $c " in
                  *" Complete "*) exit 0 ;;
                  *" Failed "*) echo "job ad-sweep failed: no merge" >&2; exit 1 ;;
                esac
                sleep 15
              done
      containers:
        - name: merge
          image: registry.example/active-damping:latest
          env:
            - name: SHARDS   # = sweep-job.yaml's completions
              value: "16"
            - name: STUDY    # = sweep-job.yaml's STUDY
              value: "mc-100k-seed1"
          command: ["/bin/sh", "-c"]
          args:
            - >-
              d="/shards/$STUDY" && rm -f "$d/study.jsonl" && set -- && i=0 &&
              while [ "$i" -lt "$SHARDS" ]; do set -- "$@" "$d/shard-$i.jsonl"; i=$((i + 1)); done &&
              active-damping merge "$@" > "$d/study.jsonl.part" &&
              mv "$d/study.jsonl.part" "$d/study.jsonl"
          volumeMounts:
            - { name: shards, mountPath: /shards }
      volumes:
        - name: shards
          persistentVolumeClaim: { claimName: ad-shards }
