# powerflex on Kubernetes: `kubectl apply -k deploy/k8s` (image powerflex:0.1.0 from
# deploy/docker/Dockerfile, pushed where the cluster can pull it). Not applied to a cluster:
# tests/deploy checks the manifests against the Kubernetes 1.22 API schema (Debian's
# python3-kubernetes), a subset of the API server's rules, the options the binaries accept and
# their structure (k8s_manifests_test.py, deploy_files_test.py). See docs/user-guide.md.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - job-config.yaml
  - discovery-server.yaml
  - coordinator-job.yaml
  - workers.yaml
  - controller.yaml
