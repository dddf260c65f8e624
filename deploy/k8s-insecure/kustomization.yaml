# deploy/k8s WITHOUT DDS Security, for debugging only: `kubectl apply -k deploy/k8s-insecure`.
# (Beside deploy/k8s, not in it: kustomize refuses an overlay inside its base.)
# The same objects; only the ConfigMap's `security` is "off", so every entrypoint runs its
# process with the unsecured profile (and mounts of the role Secrets, optional, may be absent).
# Anyone who can reach the pods' network can then read every topic and publish on it. For the
# training service (deploy/k8s/service), which reads the same ConfigMap:
#   kubectl patch configmap powerflex-job -p '{"data":{"security":"off"}}'
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../k8s
patches:
  - target:
      kind: ConfigMap
      name: powerflex-job
    patch: |-
      - op: replace
        path: /data/security
        value: "off"
