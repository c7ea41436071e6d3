# Strategic merge patch that turns deploy/k8s/statefulset.yaml into a TLS
# server with bearer tokens (docs/deploy.md, "TLS and tokens"):
#   kubectl patch --local -f deploy/k8s/statefulset.yaml \
#     --patch-file deploy/k8s/tls/statefulset-tls-patch.yaml -o yaml |
#     kubectl apply -n NAMESPACE -f -
# It needs the Secret transeg-tls (keys tls.crt, tls.key and ca.crt, the CA
# that signed tls.crt; cert-manager writes exactly these) and the ConfigMap
# of auth-configmap.yaml. The server certificate must name "transeg", the
# name the probes verify.
#
# kubelet's native gRPC probes cannot speak TLS, so the probes become exec
# probes running transeg-health inside the container (health needs no token).
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: transeg
spec:
  template:
    spec:
      containers:
        - name: transeg
          args:
            - --shutdown_grace_seconds=25
            - --tls_cert=/etc/transeg/tls/tls.crt
            - --tls_key=/etc/transeg/tls/tls.key
            - --auth_config=/etc/transeg/auth/tokens.json
          startupProbe:
            grpc: null
            exec:
              command:
                - transeg-health
                - --tls_ca=/etc/transeg/tls/ca.crt
                - --tls_server_name=transeg
                - --timeout_seconds=2
            timeoutSeconds: 3
          readinessProbe:
            grpc: null
            exec:
              command:
                - transeg-health
                - --tls_ca=/etc/transeg/tls/ca.crt
                - --tls_server_name=transeg
                - --service=transeg.v1.LabellingService
                - --timeout_seconds=2
            timeoutSeconds: 3
          livenessProbe:
            grpc: null
            exec:
              command:
                - transeg-health
                - --tls_ca=/etc/transeg/tls/ca.crt
                - --tls_server_name=transeg
                - --timeout_seconds=4
            timeoutSeconds: 5
          volumeMounts:
            - name: tls
              mountPath: /etc/transeg/tls
              readOnly: true
            - name: auth
              mountPath: /etc/transeg/auth
              readOnly: true
      volumes:
        - name: tls
          secret:
            secretName: transeg-tls
        - name: auth
          configMap:
            name: transeg-auth
