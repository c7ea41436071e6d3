# transeg-server as stateless replicas: rows and jobs in PostgreSQL, frame
# and mask bytes in an S3-compatible bucket, nothing on the pod but /tmp
# (docs/deploy.md, "Beyond one replica"). It needs, in the same namespace:
#   - the ConfigMap transeg-store (where PostgreSQL and the bucket are):
#     ../external/store-config.yaml for your own, or
#     ../try-in-cluster/store-config.yaml for the in-cluster trial;
#   - the Secrets transeg-postgres and transeg-s3, made with
#     `kubectl create secret` (docs/deploy.md; no secret is kept in git);
#   - ../service.yaml: the same two Services as the StatefulSet, which
#     select these pods too (name transeg, component server).
# Run this or the StatefulSet (../statefulset.yaml), never both: they would
# be two stores behind one Service. docs/deploy.md moves a StatefulSet's
# store here (../migrate-store/job.yaml).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: transeg
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: server
spec:
  # The HPA (hpa.yaml) owns the count once it runs; it never goes below 2.
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: transeg
      app.kubernetes.io/component: server
      # Tells these pods from the StatefulSet's, whose selector lacks it.
      transeg/store: external
  strategy:
    type: RollingUpdate
    # A new pod is ready before an old one goes: capacity never drops
    # during a rollout.
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: transeg
        app.kubernetes.io/component: server
        transeg/store: external
    spec:
      # preStop sleep (5 s) + --shutdown_grace_seconds (25 s) + margin; on
      # SIGTERM the server also hands its running jobs back to the board.
      terminationGracePeriodSeconds: 40
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      # Replicas on different nodes where the cluster has them, so that one
      # node's loss leaves a replica serving.
      affinity:
        podAntiAffinity:
          preferredDuringSchedulingIgnoredDuringExecution:
            - weight: 100
              podAffinityTerm:
                topologyKey: kubernetes.io/hostname
                labelSelector:
                  matchLabels:
                    app.kubernetes.io/name: transeg
                    app.kubernetes.io/component: server
                    transeg/store: external
      containers:
        - name: transeg
          image: transeg:0.1.0
          imagePullPolicy: IfNotPresent
          # Appended to the image's ENTRYPOINT (--listen 0.0.0.0:50051
          # --metrics_listen 0.0.0.0:9464 --data_dir /var/lib/transeg; the
          # data directory is not used with --store postgres://). $(VAR) is
          # expanded by the kubelet from env below. --replica_id defaults to
          # HOSTNAME, the pod's name.
          args:
            - --shutdown_grace_seconds=25
            - --store=$(TRANSEG_STORE)
            - --blobs=$(TRANSEG_BLOBS)
            - --s3_endpoint=$(TRANSEG_S3_ENDPOINT)
            - --s3_region=$(TRANSEG_S3_REGION)
            # A Propagate or SelectFrames job keeps about one core busy and
            # a pod requests two.
            - --job_workers=2
            # A replica that dies leaves its jobs to the others this long
            # after its last lease renewal.
            - --job_lease_seconds=15
          env:
            - name: TRANSEG_STORE
              valueFrom:
                configMapKeyRef:
                  name: transeg-store
                  key: store
            - name: TRANSEG_BLOBS
              valueFrom:
                configMapKeyRef:
                  name: transeg-store
                  key: blobs
            - name: TRANSEG_S3_ENDPOINT
              valueFrom:
                configMapKeyRef:
                  name: transeg-store
                  key: s3_endpoint
            - name: TRANSEG_S3_REGION
              valueFrom:
                configMapKeyRef:
                  name: transeg-store
                  key: s3_region
            # Credentials only through the environment, read by libpq and
            # the S3 client; never in args, logs or metrics.
            - name: PGPASSWORD
              valueFrom:
                secretKeyRef:
                  name: transeg-postgres
                  key: password
            - name: AWS_ACCESS_KEY_ID
              valueFrom:
                secretKeyRef:
                  name: transeg-s3
                  key: access_key_id
            - name: AWS_SECRET_ACCESS_KEY
              valueFrom:
                secretKeyRef:
                  name: transeg-s3
                  key: secret_access_key
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: metrics
              containerPort: 9464
              protocol: TCP
          # The probes of the StatefulSet (docs/deploy.md, "Probes and
          # shutdown"); "" turns SERVING once PostgreSQL and the bucket
          # answer and the models are loaded.
          startupProbe:
            grpc:
              port: 50051
              service: ""
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 60
          readinessProbe:
            grpc:
              port: 50051
              service: transeg.v1.LabellingService
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          livenessProbe:
            grpc:
              port: 50051
              service: ""
            periodSeconds: 20
            timeoutSeconds: 5
            failureThreshold: 6
          lifecycle:
            preStop:
              exec:
                command: ["sleep", "5"]
          # As the StatefulSet (docs/deploy.md, "Resources").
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
            # Temporary files; the root filesystem is read-only and the
            # replica keeps no state of its own.
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
