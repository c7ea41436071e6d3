# Creates the bucket of store-config.yaml on the trial Swift (s3.yaml), with
# the replicas' own access key; it waits for the Service to answer, and a
# bucket that is ours already counts as success. Its pod is the swift
# image's make-bucket (deploy/swift/make-bucket.sh: curl --aws-sigv4).
apiVersion: batch/v1
kind: Job
metadata:
  name: transeg-s3-bucket
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: s3-bucket
spec:
  backoffLimit: 6
  template:
    metadata:
      labels:
        app.kubernetes.io/name: transeg
        app.kubernetes.io/component: s3-bucket
    spec:
      restartPolicy: OnFailure
      securityContext:
        runAsNonRoot: true
        runAsUser: 10002
        runAsGroup: 10002
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: make-bucket
          image: transeg-swift:0.1.0
          imagePullPolicy: IfNotPresent
          command: ["make-bucket", "$(TRANSEG_S3_ENDPOINT)", "$(TRANSEG_BLOBS)",
                    "$(TRANSEG_S3_REGION)"]
          env:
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
              cpu: 50m
              memory: 32Mi
            limits:
              cpu: 500m
              memory: 128Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            # make-bucket's netrc file (mktemp).
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 16Mi
