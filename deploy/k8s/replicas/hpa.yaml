# Scales the replicas (deployment.yaml) on the gRPC streams each pod has
# open (transeg_active_streams), like ../hpa.yaml, which it replaces: both
# are named transeg, and only one of the two setups runs. It needs
# prometheus-adapter with deploy/prometheus/adapter-rules.yml. Without the
# adapter the Deployment still keeps minReplicas.
#
# minReplicas 2: one replica down (a node drained, a rollout, a crash)
# leaves one serving and running the jobs. maxReplicas 8: 16 requested
# cores; every replica also holds PostgreSQL connections, so check the
# server's max_connections before raising it.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: transeg
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: server
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: transeg
  minReplicas: 2
  maxReplicas: 8
  metrics:
    - type: Pods
      pods:
        metric:
          name: transeg_active_streams
        target:
          # A propagation or live stream keeps about one core busy and a pod
          # requests two.
          type: AverageValue
          averageValue: "2"
  behavior:
    # Streams are long: scale down slowly. A replica that goes hands its
    # jobs back on SIGTERM, and others take them over.
    scaleDown:
      stabilizationWindowSeconds: 600
      policies:
        - type: Pods
          value: 1
          periodSeconds: 300
    scaleUp:
      stabilizationWindowSeconds: 60
      policies:
        - type: Pods
          value: 2
          periodSeconds: 60
