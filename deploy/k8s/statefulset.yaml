# transeg-server with its embedded store (SQLite + content-addressed blobs) on
# a PersistentVolumeClaim. One replica: the store has a single writer, and a
# second replica would get a second, disjoint PVC (docs/deploy.md). No
# namespace is set: kubectl apply -n NAMESPACE, after service.yaml (apply
# order in docs/deploy.md).
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: transeg
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: server
spec:
  serviceName: transeg-headless
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: transeg
      app.kubernetes.io/component: server
  updateStrategy:
    type: RollingUpdate
  podManagementPolicy: OrderedReady
  template:
    metadata:
      labels:
        app.kubernetes.io/name: transeg
        app.kubernetes.io/component: server
    spec:
      # preStop sleep (5 s) + --shutdown_grace_seconds (25 s) + margin for
      # closing the store; the kubelet SIGKILLs after this.
      terminationGracePeriodSeconds: 40
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: transeg
          image: transeg:0.1.0
          imagePullPolicy: IfNotPresent
          # Appended to the image's ENTRYPOINT (--listen 0.0.0.0:50051
          # --metrics_listen 0.0.0.0:9464 --data_dir /var/lib/transeg).
          args:
            - --shutdown_grace_seconds=25
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: metrics
              containerPort: 9464
              protocol: TCP
          # Native gRPC probes (Kubernetes >= 1.24) call
          # grpc.health.v1.Health/Check in plaintext. "" is the whole server;
          # it turns SERVING once the store is open and the models are
          # loaded, and NOT_SERVING at the start of a drain.
          startupProbe:
            grpc:
              port: 50051
              service: ""
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 60
          # Traffic only while the store-backed service answers SERVING.
          readinessProbe:
            grpc:
              port: 50051
              service: transeg.v1.LabellingService
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          # Lenient on purpose: a CPU-saturated server (ViT forward passes)
          # answers late, and restarting it would lose the work in flight.
          livenessProbe:
            grpc:
              port: 50051
              service: ""
            periodSeconds: 20
            timeoutSeconds: 5
            failureThreshold: 6
          lifecycle:
            # Lets endpoint removal reach the load balancers before the
            # server stops accepting calls.
            preStop:
              exec:
                command: ["sleep", "5"]
          # Sizing from docs/benchmarks.md: ViT-S/8 at 480x480 peaks at
          # 184 MB, a propagation stream at ~80 MiB, FPS selection over a
          # 1M x 384 pool at 1.5 GiB. Forward passes use 2 threads.
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              cpu: "4"
              memory: 4Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /var/lib/transeg
            # SQLite's temporary files; the root filesystem is read-only.
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
  volumeClaimTemplates:
    - metadata:
        name: data
        labels:
          app.kubernetes.io/name: transeg
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            # ~100 KB per 854x480 JPEG frame: about 500k frames.
            storage: 50Gi
