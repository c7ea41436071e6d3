# PostgreSQL 15 for trying the replicas in a cluster: one pod, its data on a
# PersistentVolumeClaim, no replication, no backups, no TLS. For production
# use a managed or operated PostgreSQL (../external/store-config.yaml).
# The password is the Secret transeg-postgres, key password
# (docs/deploy.md, "Trying it in the cluster"), which the replicas read as
# PGPASSWORD; the image's entrypoint creates the role and database on the
# first start, into an empty volume.
apiVersion: v1
kind: Service
metadata:
  name: transeg-postgres
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: postgres
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: postgres
  ports:
    - name: postgres
      port: 5432
      targetPort: postgres
      protocol: TCP
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: transeg-postgres
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: postgres
spec:
  serviceName: transeg-postgres
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: transeg
      app.kubernetes.io/component: postgres
  template:
    metadata:
      labels:
        app.kubernetes.io/name: transeg
        app.kubernetes.io/component: postgres
    spec:
      # The image's STOPSIGNAL is SIGINT, PostgreSQL's fast shutdown (it
      # ends the replicas' sessions; they reconnect). A checkpoint of a
      # busy database can take a while.
      terminationGracePeriodSeconds: 60
      # uid 999 is the image's postgres user; its entrypoint runs initdb as
      # that user when started without root. OnRootMismatch: once the
      # volume's root is ours the kubelet leaves PGDATA's mode 0700 alone
      # (Always would add group rights, which PostgreSQL refuses).
      securityContext:
        runAsNonRoot: true
        runAsUser: 999
        runAsGroup: 999
        fsGroup: 999
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: postgres
          image: postgres:15-bookworm
          imagePullPolicy: IfNotPresent
          env:
            - name: POSTGRES_USER
              value: transeg
            - name: POSTGRES_DB
              value: transeg
            - name: POSTGRES_PASSWORD
              valueFrom:
                secretKeyRef:
                  name: transeg-postgres
                  key: password
            # A directory below the mount: a fresh volume's root holds
            # lost+found, and initdb wants an empty directory.
            - name: PGDATA
              value: /var/lib/postgresql/data/pgdata
          ports:
            - name: postgres
              containerPort: 5432
              protocol: TCP
          # initdb and the entrypoint's first start listen on the socket
          # only, so TCP answers once the database is ready.
          startupProbe:
            exec:
              command: ["pg_isready", "-h", "127.0.0.1", "-p", "5432",
                        "-U", "transeg", "-d", "transeg"]
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 60
          readinessProbe:
            exec:
              command: ["pg_isready", "-h", "127.0.0.1", "-p", "5432",
                        "-U", "transeg", "-d", "transeg"]
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          livenessProbe:
            tcpSocket:
              port: postgres
            periodSeconds: 20
            timeoutSeconds: 5
            failureThreshold: 6
          resources:
            requests:
              cpu: 500m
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
            - name: data
              mountPath: /var/lib/postgresql/data
            # The server's socket and lock file; the root is read-only.
            - name: run
              mountPath: /var/run/postgresql
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: run
          emptyDir: {}
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
  volumeClaimTemplates:
    - metadata:
        name: data
        labels:
          app.kubernetes.io/name: transeg
          app.kubernetes.io/component: postgres
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            # Rows only (frames are in the bucket): about 1 KB per frame.
            storage: 10Gi
