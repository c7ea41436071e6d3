# Two Services over the same pods. "transeg" is the ClusterIP clients dial.
# "transeg-headless" is the StatefulSet's governing Service and gives each pod
# a DNS name (transeg-0.transeg-headless); gRPC clients that balance
# themselves dial dns:///transeg-headless:50051 with round_robin, because
# HTTP/2 pins all calls of a connection to one pod (docs/deploy.md).
apiVersion: v1
kind: Service
metadata:
  name: transeg
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: server
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: kubernetes.io/h2c
    - name: metrics
      port: 9464
      targetPort: metrics
      protocol: TCP
      appProtocol: http
---
apiVersion: v1
kind: Service
metadata:
  name: transeg-headless
  # Not "server", so that the ServiceMonitor (which selects component
  # server) scrapes each pod once, through the "transeg" Service.
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: discovery
spec:
  # No virtual IP: DNS answers the ready pods' addresses themselves, which
  # is what client-side round robin needs.
  clusterIP: None
  selector:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: kubernetes.io/h2c
    - name: metrics
      port: 9464
      targetPort: metrics
      protocol: TCP
      appProtocol: http
