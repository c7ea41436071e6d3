# Voluntary disruptions (node drains, cluster upgrades) take the replicas
# down one at a time; with the HPA's minReplicas 2 one always serves. Not
# for the StatefulSet's single pod: a budget there would block every drain.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: transeg
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: server
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: transeg
      app.kubernetes.io/component: server
      transeg/store: external
