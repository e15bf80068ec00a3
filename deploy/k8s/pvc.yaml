# The volume the shard pods write to and the merge reads (ReadWriteMany: pods on many nodes).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: ad-shards
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 10Gi
