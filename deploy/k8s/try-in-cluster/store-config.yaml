# The replicas' ConfigMap for the in-cluster trial: PostgreSQL and the Swift
# bucket of this directory (postgres.yaml, s3.yaml, bucket-job.yaml). Use
# it instead of ../external/store-config.yaml, never both.
# sslmode=disable: the trial PostgreSQL has no certificate, and the traffic
# stays inside the cluster network.
apiVersion: v1
kind: ConfigMap
metadata:
  name: transeg-store
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: server
data:
  store: postgres://transeg@transeg-postgres:5432/transeg?sslmode=disable
  blobs: s3://transeg-frames
  s3_endpoint: http://transeg-s3:8080
  s3_region: us-east-1
