# An S3-compatible bucket for trying the replicas in a cluster: OpenStack
# Swift all-in-one with s3api and tempauth, built from Debian 12's packages
# by deploy/swift/Dockerfile (image transeg-swift:0.1.0; push it where the
# cluster pulls from). One copy of every object on one volume: not for
# production, where a real bucket goes in ../external/store-config.yaml.
# tempauth's one user is the Secret transeg-s3, the same access key the
# replicas sign with (its id is ACCOUNT:USER, e.g. transeg:transeg).
# bucket-job.yaml creates the bucket.
apiVersion: v1
kind: Service
metadata:
  name: transeg-s3
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: s3
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: s3
  ports:
    - name: s3
      port: 8080
      targetPort: s3
      protocol: TCP
      appProtocol: http
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: transeg-s3
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: s3
spec:
  serviceName: transeg-s3
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: transeg
      app.kubernetes.io/component: s3
  template:
    metadata:
      labels:
        app.kubernetes.io/name: transeg
        app.kubernetes.io/component: s3
    spec:
      terminationGracePeriodSeconds: 30
      # uid 10002 is the image's swift-aio user.
      securityContext:
        runAsNonRoot: true
        runAsUser: 10002
        runAsGroup: 10002
        fsGroup: 10002
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: swift
          image: transeg-swift:0.1.0
          imagePullPolicy: IfNotPresent
          env:
            - name: S3_ACCESS_KEY_ID
              valueFrom:
                secretKeyRef:
                  name: transeg-s3
                  key: access_key_id
            - name: S3_SECRET_ACCESS_KEY
              valueFrom:
                secretKeyRef:
                  name: transeg-s3
                  key: secret_access_key
          ports:
            - name: s3
              containerPort: 8080
              protocol: TCP
          # The proxy's /healthcheck (no authentication). Building the
          # rings at start takes about 30 s on 2 busy cores.
          startupProbe:
            httpGet:
              path: /healthcheck
              port: s3
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 60
          readinessProbe:
            httpGet:
              path: /healthcheck
              port: s3
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          livenessProbe:
            httpGet:
              path: /healthcheck
              port: s3
            periodSeconds: 20
            timeoutSeconds: 5
            failureThreshold: 6
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            # The objects (SWIFT_DATA_DIR of swift-aio).
            - name: data
              mountPath: /srv/swift
            # Configuration and rings, rebuilt at every start
            # (SWIFT_RUN_DIR).
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 256Mi
  volumeClaimTemplates:
    - metadata:
        name: data
        labels:
          app.kubernetes.io/name: transeg
          app.kubernetes.io/component: s3
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            # ~100 KB per 854x480 JPEG frame: about 200k frames.
            storage: 20Gi
