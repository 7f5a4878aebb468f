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
  # The run files: a bucket every pod reads and writes (s3://, gs:// or az://). Workers
  # upload each run in parts while it runs; API pods serve downloads and finished runs'
  # streams from it. For MinIO or another S3-compatible server also set AWS_ENDPOINT_URL
  # (and AWS_ALLOW_HTTP: "true" for plain http). Without SPHONIC_STORE the run files live in
  # /data, which must then be one ReadWriteMany volume that every pod mounts.
  SPHONIC_STORE: s3://sphonic-runs/runs
  AWS_REGION: us-east-1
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
  # The bucket's credentials (or leave them out and give the pods an IAM role / workload
  # identity, which the S3, GCS and Azure clients find themselves).
  AWS_ACCESS_KEY_ID: CHANGE-ME
  AWS_SECRET_ACCESS_KEY: CHANGE-ME
