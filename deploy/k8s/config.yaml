# Settings every sphonic pod reads. Edit the Secret's values before applying:
#   kubectl apply -f deploy/k8s/
apiVersion: v1
kind: ConfigMap
metadata:
  name: sphonic
  labels:
    app.kubernetes.io/name: sphonic
data:
  SPHONIC_LOG: info
---
apiVersion: v1
kind: Secret
metadata:
  name: sphonic
  labels:
    app.kubernetes.io/name: sphonic
type: Opaque
stringData:
  # The shared run store and queue: a PostgreSQL database (13 or later).
  SPHONIC_DATABASE: postgres://sphonic:CHANGE-ME@postgres:5432/sphonic
  # Every request to the API must carry `Authorization: Bearer <token>`.
  SPHONIC_TOKEN: CHANGE-ME
---
# The run files: one volume that API pods and workers all mount (ReadWriteMany: NFS, CephFS,
# EFS, Filestore, Azure Files...). Workers write runs into it; API pods serve downloads and
# finished runs' streams from it.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: sphonic-data
  labels:
    app.kubernetes.io/name: sphonic
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 100Gi
