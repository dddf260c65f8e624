# powerflex on Kubernetes, secured with DDS Security (deploy/security/README.md, "Deployments"):
#   deploy/k8s/make-secrets.sh ~/powerflex-pki | kubectl apply -f -     (once, at install time)
#   kubectl apply -k deploy/k8s
# (image powerflex:0.1.0 from deploy/docker/Dockerfile, pushed where the cluster can pull it).
# make-secrets.sh makes the PKI outside the repository and prints one Secret per role
# (powerflex-pki-<role>); each pod mounts only its role's Secret, read-only. Unsecured, for
# debugging only: kubectl apply -k deploy/k8s-insecure. Not applied to a cluster:
# tests/deploy checks the manifests against the Kubernetes 1.22 API schema (Debian's
# python3-kubernetes), a subset of the API server's rules, the options the binaries accept, the
# security wiring and their structure (k8s_manifests_test.py, deploy_files_test.py). See
# docs/user-guide.md.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - job-config.yaml
  - coordinator-service.yaml
  - coordinator-job.yaml
  - workers.yaml
  - controller.yaml
