# powerflex on Kubernetes: `kubectl apply -k deploy/k8s` (image powerflex:0.1.0 from
# deploy/docker/Dockerfile, pushed where the cluster can pull it). Not applied to a cluster
# here; tests/deploy checks the manifests' structure. See docs/user-guide.md.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - job-config.yaml
  - discovery-server.yaml
  - coordinator-job.yaml
  - workers.yaml
  - controller.yaml
