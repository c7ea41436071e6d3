# Alert rules over the transeg_* families (docs/metrics.md) and the scrape
# itself. Loaded by prometheus.yml (rule_files); with the Prometheus Operator
# wrap the groups in a PrometheusRule. Thresholds are starting points chosen
# from docs/benchmarks.md, not service-level objectives: tune them per site.
groups:
  - name: transeg.availability
    rules:
      - alert: TransegDown
        expr: up{job="transeg"} == 0
        for: 2m
        labels:
          severity: critical
        annotations:
          summary: "transeg pod {{ $labels.pod }} does not answer scrapes"
          description: >-
            Prometheus could not scrape {{ $labels.instance }} for 2 minutes:
            the server is down, restarting, or its metrics port is blocked.
      - alert: TransegMetricsAbsent
        expr: absent(up{job="transeg"})
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "No transeg scrape target exists"
          description: >-
            No target with job="transeg" for 10 minutes: the StatefulSet is
            scaled to zero or the scrape configuration no longer finds the
            pods (label app.kubernetes.io/name, port name "metrics").
      - alert: TransegServerErrors
        expr: >-
          sum by (namespace, pod, service, method) (
            rate(transeg_rpc_errors_total{code=~"INTERNAL|UNKNOWN|UNAVAILABLE|DATA_LOSS"}[5m]))
          /
          sum by (namespace, pod, service, method) (
            rate(transeg_rpc_duration_seconds_count[5m]))
          > 0.05
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.method }} fails with server-side codes"
          description: >-
            More than 5% of {{ $labels.service }}/{{ $labels.method }} calls on
            {{ $labels.pod }} ended INTERNAL, UNKNOWN, UNAVAILABLE or DATA_LOSS
            over 10 minutes (client errors such as INVALID_ARGUMENT are not
            counted).
      - alert: TransegDataLoss
        expr: sum by (namespace, pod) (increase(transeg_rpc_errors_total{code="DATA_LOSS"}[10m])) > 0
        for: 0m
        labels:
          severity: critical
        annotations:
          summary: "transeg answered DATA_LOSS on {{ $labels.pod }}"
          description: >-
            A stored blob no longer matches its SHA-256 or a row lost its
            blob: the volume is corrupt. Stop writes and restore from backup
            (docs/deploy.md, Backups).
  - name: transeg.work
    rules:
      - alert: TransegIngestStalled
        expr: >-
          sum by (namespace, pod) (transeg_active_streams{method="UploadSequence"}) > 0
          and
          sum by (namespace, pod) (rate(transeg_frames_ingested_total[5m])) == 0
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "Uploads are open on {{ $labels.pod }} but no frame is stored"
          description: >-
            UploadSequence streams stayed open for 10 minutes without a newly
            stored frame (a store ingests ~60 frames/s per stream on 2 cores,
            docs/benchmarks.md): the volume may be full or stuck on fsync.
      - alert: TransegPropagationStalled
        expr: >-
          sum by (namespace, pod) (transeg_active_streams{method="Propagate"}) > 0
          and
          sum by (namespace, pod) (rate(transeg_propagated_frames_total[5m])) == 0
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "Propagate calls on {{ $labels.pod }} make no progress"
          description: >-
            Propagate streams stayed open for 10 minutes without a segmented
            frame.
      - alert: TransegPropagationSlow
        expr: >-
          histogram_quantile(0.95, sum by (namespace, pod, mode, le) (
            rate(transeg_propagation_frame_seconds_bucket[10m]))) > 5
        for: 15m
        labels:
          severity: warning
        annotations:
          summary: "Propagated frames take over 5 s at p95 on {{ $labels.pod }}"
          description: >-
            {{ $labels.mode }} propagation needs more than 5 s per frame
            (p95 over 10 minutes); streaming propagation measured ~0.1 s per
            frame with builtin features (docs/benchmarks.md). The pod is CPU
            starved or runs too many streams at once.
      - alert: TransegInferenceSlow
        expr: >-
          histogram_quantile(0.95, sum by (namespace, pod, model, le) (
            rate(transeg_model_inference_seconds_bucket[10m]))) > 10
        for: 15m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.model }} forward passes take over 10 s at p95"
          description: >-
            ViT-S/8 at 480x480 measured 2.7 s on 2 cores (docs/benchmarks.md);
            p95 above 10 s for 15 minutes means CPU throttling (see the CPU
            limit) or oversubscription.
      - alert: TransegSelectionSlow
        expr: >-
          histogram_quantile(0.95, sum by (namespace, pod, le) (
            rate(transeg_selection_seconds_bucket[30m]))) > 600
        for: 30m
        labels:
          severity: info
        annotations:
          summary: "Selection runs take over 10 minutes at p95 on {{ $labels.pod }}"
          description: >-
            Computing picks (descriptors and farthest point sampling) takes
            more than 10 minutes; FPS itself takes ~1 s for 100k frames
            (docs/benchmarks.md), so descriptor extraction dominates.
  - name: transeg.live
    rules:
      - alert: TransegLiveLatencyHigh
        expr: >-
          histogram_quantile(0.95, sum by (namespace, pod, le) (
            rate(transeg_live_latency_seconds_bucket[5m]))) > 1
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "SegmentLive p95 latency above 1 s on {{ $labels.pod }}"
          description: >-
            Robots receive label maps more than a second after sending the
            frame (p95 over 5 minutes).
      - alert: TransegLiveStalled
        expr: >-
          sum by (namespace, pod) (transeg_active_streams{method="SegmentLive"}) > 0
          and
          sum by (namespace, pod) (rate(transeg_live_frames_total[2m])) == 0
        for: 3m
        labels:
          severity: warning
        annotations:
          summary: "SegmentLive streams on {{ $labels.pod }} receive no labels"
          description: >-
            SegmentLive streams are open but no frame was segmented for
            3 minutes: robots have stopped sending or the server is stuck.
      - alert: TransegQueueBacklog
        expr: max by (namespace, pod, queue) (transeg_queue_depth) > 0
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "Queue {{ $labels.queue }} on {{ $labels.pod }} stays non-empty"
          description: >-
            The {{ $labels.queue }} queue held items at every evaluation for
            5 minutes: the server falls behind its producers (live:
            frames arrive faster than they are segmented; propagate: the
            client reads results slower than they are computed).
      - alert: TransegCallsRefusedAtCapacity
        expr: >-
          sum by (namespace, pod, method) (
            rate(transeg_rpc_errors_total{code="RESOURCE_EXHAUSTED",method=~"SelectFrames|Propagate|SegmentLive"}[5m]))
          > 0
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.method }} calls refused on {{ $labels.pod }}"
          description: >-
            {{ $labels.method }} calls ended RESOURCE_EXHAUSTED for 10
            minutes: the pod runs as many batch calls (--max_batch_calls)
            or live streams (--max_live_streams) as it takes (docs/api.md,
            Limits), or its volume is full. Add replicas or raise the cap
            if the cores and memory allow it.
  - name: transeg.storage
    rules:
      - alert: TransegStoreVolumeFilling
        expr: >-
          kubelet_volume_stats_available_bytes{persistentvolumeclaim=~"data-transeg-[0-9]+"}
          /
          kubelet_volume_stats_capacity_bytes{persistentvolumeclaim=~"data-transeg-[0-9]+"}
          < 0.10
        for: 15m
        labels:
          severity: warning
        annotations:
          summary: "Store volume {{ $labels.persistentvolumeclaim }} is over 90% full"
          description: >-
            Uploads fail once the volume is full. Expand the PVC (if the
            StorageClass allows it) or move old sequences out.
  - name: transeg.security
    rules:
      - alert: TransegAuthRejections
        expr: sum by (namespace, pod, code) (rate(transeg_auth_rejections_total[5m])) > 1
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "transeg refuses over 1 call/s with {{ $labels.code }}"
          description: >-
            For 10 minutes the bearer-token check refused more than one call
            per second on {{ $labels.pod }}: a client retries with a missing,
            revoked or wrong-role token (PERMISSION_DENIED), or someone is
            guessing tokens (UNAUTHENTICATED).
