# Scales the transeg StatefulSet on the gRPC streams each pod has open
# (transeg_active_streams, a gauge of the server). Kubernetes reads that
# metric through the custom metrics API, which prometheus-adapter serves from
# Prometheus: install it with the rule in deploy/prometheus/adapter-rules.yml,
# or the HPA reports "unable to get metric transeg_active_streams".
#
# This HPA belongs to the embedded store (statefulset.yaml) and its
# maxReplicas stays 1: each replica of the StatefulSet would mount its own
# PVC, so a second replica would be a second, disjoint store, and uploads
# routed to it would be invisible to the first. Here the HPA only reports
# the load it would act on. To scale, run the replicas over PostgreSQL and
# a bucket instead (replicas/, docs/deploy.md "Beyond one replica"): their
# HPA, replicas/hpa.yaml, has the same name and replaces this one, with
# minReplicas 2 and maxReplicas 8.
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
    kind: StatefulSet
    name: transeg
  minReplicas: 1
  maxReplicas: 1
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
    # Streams are long (a sequence, a robot's drive): scale down slowly so a
    # pause between sequences does not drain a pod.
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
