# The bearer tokens file of --auth_config (docs/security.md), for
# statefulset-tls-patch.yaml. It holds SHA-256 hashes, never tokens, so a
# ConfigMap is enough. The entry below is a placeholder that no token
# matches (nobody knows a preimage of the all-zero digest): replace it with
# real entries, e.g. from `printf %s "$TOKEN" | sha256sum`, before applying.
# Roles: robot, annotator, ci, admin.
apiVersion: v1
kind: ConfigMap
metadata:
  name: transeg-auth
  labels:
    app.kubernetes.io/name: transeg
    app.kubernetes.io/component: server
data:
  tokens.json: |
    {
      "tokens": [
        {"name": "replace-me",
         "sha256": "0000000000000000000000000000000000000000000000000000000000000000",
         "roles": ["admin"]}
      ]
    }
