# Prometheus configuration for transeg on Kubernetes without the Prometheus
# Operator (with it, apply deploy/k8s/servicemonitor.yaml instead and load
# alerts.yml through a PrometheusRule). Finds every transeg pod through the
# Kubernetes API and scrapes its "metrics" container port (9464).
# Outside Kubernetes, replace kubernetes_sd_configs and relabel_configs with
#   static_configs: [{targets: ["HOST:9464"]}]
global:
  scrape_interval: 15s
  evaluation_interval: 15s

rule_files:
  - alerts.yml

scrape_configs:
  - job_name: transeg
    metrics_path: /metrics
    scrape_timeout: 10s
    kubernetes_sd_configs:
      - role: pod
    relabel_configs:
      # Only transeg server pods, only their metrics port.
      - source_labels: [__meta_kubernetes_pod_label_app_kubernetes_io_name]
        regex: transeg
        action: keep
      - source_labels: [__meta_kubernetes_pod_container_port_name]
        regex: metrics
        action: keep
      # namespace and pod labels, as prometheus-adapter expects them
      # (adapter-rules.yml maps them to Kubernetes objects).
      - source_labels: [__meta_kubernetes_namespace]
        target_label: namespace
      - source_labels: [__meta_kubernetes_pod_name]
        target_label: pod
