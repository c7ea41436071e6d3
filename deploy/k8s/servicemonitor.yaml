# For clusters that run the Prometheus Operator (the ServiceMonitor CRD must
# exist; without the operator use deploy/prometheus/prometheus.yml instead).
# Scrapes the metrics port of every pod behind the "transeg" Service; the
# job label becomes "transeg", which the alert rules and dashboard expect.
apiVersion: monitoring.coreos.com/v1
kind: ServiceMonitor
metadata:
  name: transeg
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: server
spec:
  jobLabel: app.kubernetes.io/name
  selector:
    matchLabels:
      app.kubernetes.io/name: transeg
      app.kubernetes.io/component: server
  endpoints:
    - port: metrics
      path: /metrics
      interval: 15s
      scrapeTimeout: 10s
