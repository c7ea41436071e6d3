# prometheus-adapter rule (the "rules" section of its config, e.g. the Helm
# chart's rules.custom) that serves transeg_active_streams through the
# Kubernetes custom metrics API, per pod, for deploy/k8s/hpa.yaml. The series
# must carry namespace and pod labels: prometheus.yml adds them, and so does
# a ServiceMonitor.
rules:
  - seriesQuery: 'transeg_active_streams{namespace!="",pod!=""}'
    resources:
      overrides:
        namespace: {resource: namespace}
        pod: {resource: pod}
    name:
      matches: "^transeg_active_streams$"
      as: "transeg_active_streams"
    # Every transeg stream of a pod together (uploads, selection, frame
    # reads, mask submission, propagation, live), what the HPA averages over
    # pods; grpc.health.v1 Watch streams of load balancers are not load.
    metricsQuery: 'sum(<<.Series>>{<<.LabelMatchers>>,service=~"transeg\\..*"}) by (<<.GroupBy>>)'
