# Where the replicas (../replicas/deployment.yaml) and the store migration
# (../migrate-store/job.yaml) find your PostgreSQL and bucket. Replace the
# values before applying: the .example hosts never resolve (RFC 2606), so a
# forgotten one fails the startup probe, with the host in the pod's log.
# No credentials here: the password and the access key are the Secrets
# transeg-postgres and transeg-s3 (docs/deploy.md, "Secrets").
#   kubectl apply -n NAMESPACE -f deploy/k8s/external/store-config.yaml
apiVersion: v1
kind: ConfigMap
metadata:
  name: transeg-store
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: server
data:
  # --store: a libpq URI without a password (PGPASSWORD holds it). The role
  # needs CREATE on the database once: the server creates and migrates its
  # schema. sslmode=require encrypts; verify-full also checks the server's
  # certificate, and needs its CA mounted in the pod
  # (sslrootcert=/path/in/the/pod).
  store: postgres://transeg@postgres.example:5432/transeg?sslmode=require
  # --blobs: the bucket, made beforehand, and an optional key prefix.
  blobs: s3://transeg-frames
  # --s3_endpoint: scheme://host[:port] of the S3 API, e.g.
  # https://s3.eu-west-1.amazonaws.com, a MinIO, Ceph RGW or Swift s3api.
  s3_endpoint: https://s3.example
  # --s3_region: the bucket's region, which SigV4 signatures name.
  s3_region: us-east-1
