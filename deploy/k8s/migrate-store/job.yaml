# Copies the StatefulSet's embedded store (SQLite + blobs on its PVC
# data-transeg-0) into PostgreSQL + the bucket of the ConfigMap
# transeg-store, then exits 0 (docs/deploy.md, "Moving an embedded store").
# Scale the StatefulSet to 0 first: the volume is ReadWriteOnce and the
# SQLite store has one writer. The copy is idempotent and resumable: what
# the destination holds already is skipped, so a retry (backoffLimit) or a
# second run of this Job finishes an interrupted copy, and a finished one
# copies nothing again.
#   kubectl apply -n NAMESPACE -f deploy/k8s/migrate-store/job.yaml
#   kubectl wait -n NAMESPACE --for=condition=complete --timeout=24h job/transeg-migrate-store
#   kubectl logs -n NAMESPACE job/transeg-migrate-store
apiVersion: batch/v1
kind: Job
metadata:
  name: transeg-migrate-store
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: migrate-store
spec:
  # Each try resumes where the last stopped.
  backoffLimit: 6
  template:
    metadata:
      labels:
        app.kubernetes.io/name: transeg
        app.kubernetes.io/component: migrate-store
    spec:
      # Never: every try is a new pod whose log stays for kubectl logs.
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: migrate
          image: transeg:0.1.0
          imagePullPolicy: IfNotPresent
          # Instead of the image's ENTRYPOINT: no --listen, nothing served.
          command: ["transeg-server"]
          # FROM is the StatefulSet's data directory, mounted below; the
          # destination is what the replicas use, from the same ConfigMap
          # and Secrets as ../replicas/deployment.yaml.
          args:
            - --migrate_store=sqlite:/var/lib/transeg
            - --store=$(TRANSEG_STORE)
            - --blobs=$(TRANSEG_BLOBS)
            - --s3_endpoint=$(TRANSEG_S3_ENDPOINT)
            - --s3_region=$(TRANSEG_S3_REGION)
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
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            # Writable: SQLite in WAL mode writes its -shm file even to
            # read, and the store clears its blobs/tmp/ on open.
            - name: data
              mountPath: /var/lib/transeg
            - name: tmp
              mountPath: /tmp
      volumes:
        # The claim the StatefulSet's volumeClaimTemplate "data" made for
        # its pod transeg-0; it outlives the StatefulSet.
        - name: data
          persistentVolumeClaim:
            claimName: data-transeg-0
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
